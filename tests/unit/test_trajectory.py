"""AngleTrajectory and the SPEC §3 CSV: round trips, resampling, and clear errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from zeno_session.errors import InputError
from zeno_session.trajectory import (
    COLUMNS,
    AngleTrajectory,
    arm_columns,
    read_angles_csv,
    unwrap_degrees,
    write_angles_csv,
)


def _traj(n: int = 11, cols=COLUMNS) -> AngleTrajectory:
    t = np.linspace(0, 1, n)
    vals = np.stack([np.sin(t * (k + 1)) * 10 * (k + 1) for k in range(len(cols))], axis=1)
    return AngleTrajectory(t, tuple(cols), vals, {"source": "unit"})


def test_csv_round_trip_keeps_values_nan_and_meta(tmp_path):
    tr = _traj()
    tr.values[3, 2] = np.nan
    p = tmp_path / "a.csv"
    write_angles_csv(tr, p)
    assert p.read_text().splitlines()[0] == "time_s," + ",".join(COLUMNS)
    back = read_angles_csv(p)
    assert back.columns == COLUMNS
    np.testing.assert_allclose(back.time_s, tr.time_s, atol=1e-6)
    np.testing.assert_allclose(back.values, tr.values, atol=1e-6, equal_nan=True)
    assert math.isnan(back.values[3, 2])
    assert back.meta == {"source": "unit"}


def test_one_arm_file_and_arm_slicing(tmp_path):
    tr = _traj(cols=arm_columns("left"))
    p = tmp_path / "left.csv"
    write_angles_csv(tr, p)
    back = read_angles_csv(p)
    assert back.arms == ("left",)
    with pytest.raises(KeyError):
        back.arm("right")
    assert back.arm("left").columns == arm_columns("left")


def test_resample_is_linear_and_does_not_bridge_nan():
    t = np.array([0.0, 0.1, 0.2, 0.3])
    v = np.array([[0.0], [10.0], [np.nan], [30.0]])
    tr = AngleTrajectory(t, ("right_alpha",), v)
    r = tr.resample(20.0)  # 0, .05, ..., .30
    assert len(r) == 7
    np.testing.assert_allclose(r.values[:3, 0], [0.0, 5.0, 10.0])
    assert np.isnan(r.values[3:6, 0]).all()  # 0.15, 0.2, 0.25 touch the NaN sample
    assert r.values[6, 0] == 30.0
    assert r.meta["rate_hz"] == 20.0


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ("", "empty file"),
        ("a,b\n1,2\n", "header must start with 'time_s'"),
        (",,,\n , ,\n", "no header and no data"),
        ("time_s,right_alpha\n0,1\n", "right arm is incomplete"),
        ("time_s,right_alpha,right_beta,right_gamma,right_theta\n0,1,2,3,x\n", "not a number"),
        ("time_s,right_alpha,right_beta,right_gamma,right_theta\n0,1,2,3\n",
         "4 fields, expected 5"),
        ("time_s,right_alpha,right_beta,right_gamma,right_theta\n0,1,2,3,4\n1,1,2,1e300,4\n",
         "row 3, column right_gamma: 1e+300 is not an angle in degrees"),
        ("time_s,right_alpha,right_beta,right_gamma,right_theta\n1,1,2,3,4\n0,1,2,3,4\n",
         "not strictly increasing"),
        ("time_s,elbow\n0,1\n", "unknown column"),
    ],
)
def test_bad_csv_gives_input_error_naming_the_file(tmp_path, content, needle):
    p = tmp_path / "bad.csv"
    p.write_text(content)
    with pytest.raises(InputError) as err:
        read_angles_csv(p)
    assert needle in str(err.value)
    assert str(err.value).startswith(str(p))


def test_binary_and_directory_inputs(tmp_path):
    b = tmp_path / "bin.csv"
    b.write_bytes(b"\x00\x01\x02garbage")
    with pytest.raises(InputError, match="binary"):
        read_angles_csv(b)
    with pytest.raises(InputError, match="directory"):
        read_angles_csv(tmp_path)
    with pytest.raises(InputError, match="no such file"):
        read_angles_csv(tmp_path / "nope.csv")


def test_sub_microsecond_steps_are_written_exactly(tmp_path):
    """Six decimals would collapse 1e-8 s steps to equal times: the writer falls back to
    exact float text, and the file reads back to the same times."""
    t = np.arange(5) * 1e-8
    traj = AngleTrajectory(t, arm_columns("right"), np.ones((5, 4)))
    write_angles_csv(traj, tmp_path / "f.csv")
    assert np.array_equal(read_angles_csv(tmp_path / "f.csv").time_s, t)
    write_angles_csv(AngleTrajectory(np.arange(3) * 0.5, ("left_alpha", "left_beta",
                                     "left_gamma", "left_theta"), np.zeros((3, 4))),
                     tmp_path / "g.csv")
    assert (tmp_path / "g.csv").read_text().splitlines()[2].startswith("0.500000,")


def test_unwrap_degrees_removes_wraps_between_tracked_samples():
    """Hand-worked: 170 -> -170 is a 20° step over the ±180° wrap, not -340°; a NaN between
    two tracked samples does not stop the unwrap; the input is left as it was."""
    x = np.array([170.0, -170.0, -150.0, np.nan, 170.0])
    y, jumps = unwrap_degrees(x)
    np.testing.assert_array_equal(y, [170.0, 190.0, 210.0, np.nan, 170.0])
    assert jumps == 2
    assert x[1] == -170.0
    assert unwrap_degrees(np.array([10.0, 100.0, 179.0]))[1] == 0
    assert unwrap_degrees(np.array([np.nan, 5.0]))[1] == 0
