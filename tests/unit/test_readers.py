"""Skeleton readers: every real recording loads, with the frame counts, durations, joint
positions and quirks stated in ../shared/data/README.md; detection from content; bad input."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from zeno_session.capture import load_skeleton
from zeno_session.capture.readers import (
    GENERIC_HEADER,
    KINECT1_JOINTS,
    KINECT2_JOINTS,
    MSR3D_JOINTS,
    detect_format,
    read_generic,
    write_skeleton_csv,
)
from zeno_session.capture.skeleton import REQUIRED_JOINTS, Skeleton
from zeno_session.errors import InputError

# -- figures copied from the data README ------------------------------------------------------
LABAN = {  # file: (bytes, frames, duration s, median step ms, largest step ms)
    "Ges01_wavehand.csv": (114790, 154, 5.17, 33.0, 67.0),
    "Ges03_drawlines.csv": (159831, 213, 7.23, 33.0, 67.1),
    "Ges04_comehere.csv": (128961, 172, 5.87, 33.0, 67.1),
    "Ges06_chickenwing.csv": (118619, 160, 5.33, 33.0, 65.9),
}
MSR_TABLE = {  # action: one "rep:frames" cell per subject s01..s06 ("—" = no file)
    "a01": ("01:54 02:43 03:43", "01:55 02:31 03:45", "01:45 02:33 03:38",
            "—", "01:38 02:38 03:38", "01:57 02:38 03:52"),
    "a02": ("01:34 02:39 03:37", "01:44 02:41 03:46", "01:38 02:41 03:40",
            "—", "01:46 02:31 03:29", "01:42 02:41 03:55"),
    "a05": ("01:44 02:76 03:33", "01:44 02:37 03:46", "01:34 02:37 03:31",
            "—", "01:26 02:34 03:31", "01:60 02:63"),
    "a09": ("01:38 02:42 03:49", "01:51 02:37 03:39", "01:53 02:47 03:40",
            "01:43 02:39 03:48", "01:32 02:24 03:31", "01:40 02:51 03:58"),
    "a10": ("01:36 02:29 03:38", "01:29 02:25 03:42", "01:37 02:35 03:35",
            "01:33 02:28 03:27", "01:30 02:21 03:20", "01:49 02:49 03:47"),
    "a11": ("01:44 02:43 03:40", "01:40 02:36 03:34", "01:41 02:44 03:39",
            "01:35 02:37 03:38", "01:21 02:15 03:20", "01:42 02:53 03:54"),
}
UTK = {  # file: (bytes, rows, first frame number, last frame number)
    "joints_s01_e01.txt": (355103, 560, 190, 2290), "joints_s01_e02.txt": (404678, 644, 56, 3482),
    "joints_s02_e01.txt": (376253, 597, 174, 3490), "joints_s02_e02.txt": (474205, 756, 34, 2908),
    "joints_s03_e01.txt": (478966, 763, 342, 4312), "joints_s03_e02.txt": (546556, 875, 36, 2598),
    "joints_s04_e01.txt": (339891, 544, 300, 3278), "joints_s04_e02.txt": (862795, 1360, 378, 4586),
    "joints_s05_e01.txt": (521241, 830, 566, 4774), "joints_s05_e02.txt": (334744, 534, 114, 3038),
    "joints_s06_e01.txt": (415050, 661, 516, 3460), "joints_s06_e02.txt": (449481, 718, 154, 3224),
}
UTK_WAVE = {  # waveHands start-end frame numbers (README label table)
    "s01_e01": (1834, 2064), "s01_e02": (2984, 3204), "s02_e01": (2668, 2830),
    "s02_e02": (2408, 2630), "s03_e01": (3806, 3960), "s03_e02": (2054, 2208),
    "s04_e01": (2790, 2968), "s04_e02": (3070, 3260), "s05_e01": (3946, 4352),
    "s05_e02": (2504, 2784), "s06_e01": (3046, 3216), "s06_e02": (2952, 3060),
}
MSRC = {  # file: (bytes, rows, first timestamp, span s, median step µs, largest step µs, reps)
    "P1_1_1_p06.csv": (754069, 1027, 642926216, 37.1, 33165, 2033564, 10),
    "P1_1_1_p19.csv": (972804, 1320, 303293455, 45.9, 33134, 76587, 14),
}


def msr_frames() -> dict[str, int]:
    out = {}
    for action, subjects in MSR_TABLE.items():
        for s, cell in enumerate(subjects, start=1):
            for item in cell.split():
                if item == "—":
                    continue
                rep, n = item.split(":")
                out[f"{action}_s{s:02d}_e{rep}_skeleton3D.txt"] = int(n)
    return out


# -- independent oracles: plain Python parsing, no numpy --------------------------------------
def oracle_rows(path: Path, sep: str | None) -> list[list[float]]:
    rows = []
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        fields = line.split(sep) if sep else line.split()
        rows.append([float(f) for f in fields if f.strip() != ""])
    return rows


def median_frame(sk: Skeleton, name: str) -> np.ndarray:
    return np.nanmedian(sk.joint(name), axis=0)


# -- Kinect v2 (Labanotation) -----------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(LABAN))
def test_labanotation_figures_and_positions(shared_data, name):
    size, frames, duration, med_ms, max_ms = LABAN[name]
    path = shared_data / "labanotation-kinect-v2" / name
    assert path.stat().st_size == size
    assert detect_format(path) == "kinect2"
    sk = load_skeleton(path)
    assert sk.joints == KINECT2_JOINTS and len(sk) == frames
    assert sk.duration == pytest.approx(duration, abs=0.006)
    steps = np.diff(sk.time_s) * 1000
    assert np.median(steps) == pytest.approx(med_ms, abs=0.06)
    assert steps.max() == pytest.approx(max_ms, abs=0.06)
    rows = oracle_rows(path, ",")
    assert all(len(r) == 101 for r in rows)
    for k, joint in enumerate(KINECT2_JOINTS):  # every joint, every frame, at columns 1+4k..
        want = np.array([r[1 + 4 * k: 4 + 4 * k] for r in rows])
        state = np.array([r[4 + 4 * k] for r in rows])
        got = sk.joint(joint)
        np.testing.assert_array_equal(got[state > 0], want[state > 0])
        assert np.isnan(got[state == 0]).all()
        np.testing.assert_array_equal(sk.confidence[:, k], np.select([state == 2, state == 1],
                                                                     [1.0, 0.5], 0.0))
    assert sk.time_s[1] == pytest.approx((rows[1][0] - rows[0][0]) * 1e-7)
    # README: the subject's right shoulder has the larger x; in the first frame (arms down)
    # the head is the highest joint
    assert (sk.joint("right_shoulder")[:, 0] > sk.joint("left_shoulder")[:, 0]).all()
    heights = {j: sk.joint(j)[0, 1] for j in sk.joints}
    assert max(heights, key=heights.get) == "head"


def test_labanotation_quirks(shared_data):
    d = shared_data / "labanotation-kinect-v2"
    chicken = load_skeleton(d / "Ges06_chickenwing.csv")  # last line has no final newline
    assert len(chicken) == 160
    assert int((chicken.confidence == 0.5).sum()) == 305  # README: 305 inferred samples
    wave = load_skeleton(d / "Ges01_wavehand.csv")
    assert not np.isnan(wave.positions).any()  # "these files contain only 1 and 2"
    rise = wave.joint("right_hand")[:, 1] - wave.joint("head")[:, 1]
    assert np.max(rise) == pytest.approx(0.35, abs=0.01)  # "up to 0.35 m above the head"


def test_kinect2_state_zero_becomes_nan(tmp_path, shared_data):
    src = (shared_data / "labanotation-kinect-v2" / "Ges01_wavehand.csv").read_text()
    lines = src.splitlines()
    fields = lines[3].split(",")
    k = KINECT2_JOINTS.index("right_wrist")
    fields[4 + 4 * k] = "0"
    lines[3] = ",".join(fields)
    p = tmp_path / "state0.csv"
    p.write_text("\n".join(lines) + "\n")
    sk = load_skeleton(p)
    assert np.isnan(sk.joint("right_wrist")[3]).all() and sk.confidence[3, k] == 0.0
    assert not np.isnan(sk.joint("right_wrist")[2]).any()


# -- MSR Action3D -----------------------------------------------------------------------------
def test_msr_every_file_loads_with_readme_frame_counts(shared_data):
    table = msr_frames()
    files = sorted((shared_data / "msr-action3d").glob("*_skeleton3D.txt"))
    assert len(files) == 98 == len(table)
    for path in files:
        assert detect_format(path) == "msr3d", path.name
        sk = load_skeleton(path)
        assert len(sk) == table[path.name], path.name
        assert sk.joints == MSR3D_JOINTS
        assert sk.meta["assumed_rate_hz"] == 15.0
        assert sk.duration == pytest.approx((len(sk) - 1) / 15.0)


def test_msr_joint_order_and_positions(shared_data):
    path = shared_data / "msr-action3d" / "a01_s01_e01_skeleton3D.txt"
    rows = oracle_rows(path, " ")
    sk = load_skeleton(path)
    assert len(rows) == 20 * len(sk)
    for k, joint in enumerate(MSR3D_JOINTS):
        want = np.array([rows[20 * f + k][:3] for f in range(len(sk))])
        np.testing.assert_array_equal(sk.joint(joint), want)
        np.testing.assert_array_equal(sk.confidence[:, k], [rows[20 * f + k][3]
                                                            for f in range(len(sk))])
    # the bones of drawskt.m connect what the names say: hip centre near the hips (MSR puts
    # it ~0.1 m off their midpoint, hence SPEC's midpoints), knees below the hips, feet lowest,
    # head above the shoulder centre
    mid_hip = 0.5 * (median_frame(sk, "left_hip") + median_frame(sk, "right_hip"))
    assert np.linalg.norm(median_frame(sk, "hip_center") - mid_hip) < 0.2
    assert median_frame(sk, "left_knee")[1] < median_frame(sk, "left_hip")[1]
    assert median_frame(sk, "right_foot")[1] < median_frame(sk, "right_knee")[1]
    assert median_frame(sk, "head")[1] > median_frame(sk, "shoulder_center")[1]
    assert median_frame(sk, "right_shoulder")[0] > median_frame(sk, "left_shoulder")[0]


# -- UTKinect ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(UTK))
def test_utkinect_figures(shared_data, name):
    size, rows, first, last = UTK[name]
    path = shared_data / "utkinect-action3d" / name
    assert path.stat().st_size == size
    assert detect_format(path) == "utkinect"
    sk = load_skeleton(path)
    assert sk.meta["rows"] == rows
    fn = np.array(sk.meta["frame_numbers"])
    assert (fn[0], fn[-1]) == (first, last)
    # README: "the same frame number appears on two rows in about 3 % of rows" -> first kept
    assert len(sk) == rows - sk.meta["duplicate_rows_dropped"]
    assert 0.0 < sk.meta["duplicate_rows_dropped"] / rows < 0.08
    assert sk.duration == pytest.approx((last - first) / 30.0)
    np.testing.assert_allclose(sk.time_s, (fn - first) / 30.0)
    assert (np.diff(fn) % 2 == 0).all() and np.median(np.diff(fn)) in (2, 4, 6)
    # positions: each frame is the first row with that frame number (not a mean of rows)
    table = oracle_rows(path, None)
    assert all(len(r) == 61 for r in table)
    by_frame: dict[int, list[list[float]]] = {}
    for r in table:
        by_frame.setdefault(int(r[0]), []).append(r[1:])
    assert any(len(v) > 1 and v[0] != v[1] for v in by_frame.values())  # the rows differ
    want = np.array([by_frame[int(f)][0] for f in fn]).reshape(-1, 20, 3)
    np.testing.assert_allclose(sk.positions, want, rtol=0, atol=1e-12)
    assert sk.joints == KINECT1_JOINTS
    assert np.median(sk.joint("right_shoulder")[:, 0] - sk.joint("left_shoulder")[:, 0]) > 0


def test_utkinect_wave_hands_segment_matches_readme(shared_data):
    # README: in the labelled wave-hands frames both hands are above the head in 13-68 % of
    # rows and at least one hand in 21-88 % (across these takes)
    for take, (a, b) in UTK_WAVE.items():
        sk = load_skeleton(shared_data / "utkinect-action3d" / f"joints_{take}.txt")
        fn = np.array(sk.meta["frame_numbers"])
        seg = (fn >= a) & (fn <= b)
        head = sk.joint("head")[seg, 1]
        up_r = sk.joint("right_hand")[seg, 1] > head
        up_l = sk.joint("left_hand")[seg, 1] > head
        assert 0.11 <= np.mean(up_r & up_l) <= 0.70, take
        assert 0.19 <= np.mean(up_r | up_l) <= 0.90, take


# -- MSRC-12 ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(MSRC))
def test_msrc12_figures(shared_data, name):
    size, rows, first, span, med, largest, reps = MSRC[name]
    path = shared_data / "msrc-12" / name
    assert path.stat().st_size == size
    assert detect_format(path) == "msrc12"
    sk = load_skeleton(path)
    assert len(sk) == rows and sk.meta["first_timestamp"] == first
    assert sk.duration == pytest.approx(span, abs=0.06)
    steps = np.round(np.diff(sk.time_s) * 1e6)
    assert np.median(steps) == med and steps.max() == largest
    # first 20 rows are all zeros: no skeleton yet -> NaN with confidence 0, never zeros
    assert sk.meta["empty_frames"] == 20
    assert np.isnan(sk.positions[:20]).all() and (sk.confidence[:20] == 0).all()
    assert not np.isnan(sk.positions[20:]).any()
    table = oracle_rows(path, None)
    want = np.array([r[1:] for r in table]).reshape(-1, 20, 4)[20:, :, :3]
    np.testing.assert_array_equal(sk.positions[20:], want)
    # README "reps (both hands above head)"
    head = sk.joint("head")[:, 1]
    both = (sk.joint("right_hand")[:, 1] > head) & (sk.joint("left_hand")[:, 1] > head)
    assert int(np.sum(np.diff(both.astype(int)) == 1)) == reps


# -- detection from content, generic CSV ------------------------------------------------------
DETECTION_SAMPLES = {
    "kinect2": "labanotation-kinect-v2/Ges01_wavehand.csv",
    "msrc12": "msrc-12/P1_1_1_p06.csv",
    "msr3d": "msr-action3d/a01_s01_e01_skeleton3D.txt",
    "utkinect": "utkinect-action3d/joints_s01_e01.txt",
    "video": "kard-rgb-video/a02_s01_e01.mp4",
}


@pytest.mark.parametrize("fmt", list(DETECTION_SAMPLES))
def test_detection_ignores_the_file_name(tmp_path, shared_data, fmt):
    for name in (f"misleading_{fmt}_skeleton3D.csv", f"misleading_{fmt}.mp4", f"{fmt}"):
        dst = tmp_path / name
        shutil.copy(shared_data / DETECTION_SAMPLES[fmt], dst)
        assert detect_format(dst) == fmt, name


def test_a_kinect_file_under_a_video_name_is_read_as_kinect(tmp_path, shared_data):
    dst = tmp_path / "misleading_kinect2.mp4"
    shutil.copy(shared_data / DETECTION_SAMPLES["kinect2"], dst)
    sk = load_skeleton(dst)
    assert sk.meta["format"] == "kinect2" and len(sk) == 154


def make_skeleton(T: int = 12) -> Skeleton:
    rng = np.random.default_rng(3)
    joints = (*REQUIRED_JOINTS, "head")
    pos = rng.normal(size=(T, len(joints), 3)).round(6)
    conf = rng.uniform(size=(T, len(joints))).round(4)
    pos[4, 2] = np.nan
    conf[4, 2] = 0.0
    return Skeleton(np.arange(T) / 30.0, joints, pos, conf, {"source": "synthetic"})


def test_generic_csv_round_trip(tmp_path):
    sk = make_skeleton()
    p = tmp_path / "skel.csv"
    write_skeleton_csv(sk, p)
    text = p.read_text()
    assert text.splitlines()[0] == ",".join(GENERIC_HEADER)
    assert len(text.splitlines()) == 1 + len(sk) * len(sk.joints)
    assert detect_format(p) == "generic"
    back = load_skeleton(p)
    assert back.joints == sk.joints
    np.testing.assert_allclose(back.time_s, sk.time_s, atol=1e-6)
    np.testing.assert_allclose(back.positions, sk.positions, atol=1e-6)  # NaN == NaN here
    np.testing.assert_allclose(back.confidence, sk.confidence, atol=1e-4)
    assert back.meta["recorded_from"]["source"] == "synthetic"


def test_generic_csv_hand_written_with_missing_joint_rows(tmp_path):
    p = tmp_path / "hand.csv"
    rows = ["time_s,joint,x,y,z,confidence"]
    for t in (0.0, 0.5):
        for j in REQUIRED_JOINTS:
            if t == 0.5 and j == "left_wrist":
                continue  # not written at all in the second frame
            rows.append(f"{t},{j},1.5,{2 if j.startswith('left') else 3},-1,0.9")
    rows.append("0.5,nose,,,,")
    p.write_text("\n".join(rows) + "\n")
    sk = read_generic(p)
    assert len(sk) == 2 and sk.joints[-1] == "nose"
    assert np.isnan(sk.joint("left_wrist")[1]).all() and sk.confidence[1, 4] == 0.0
    np.testing.assert_array_equal(sk.joint("right_hip")[1], [1.5, 3, -1])
    assert sk.confidence[0, 0] == 0.9
    assert np.isnan(sk.joint("nose")).all()


_HEAD = "time_s,joint,x,y,z,confidence\n"
_GOOD = "".join(f"0,{j},1,2,3,1\n" for j in REQUIRED_JOINTS)


GENERIC_BAD = {  # file name: (content, what the error says)
    "bad_conf.csv": (_HEAD + _GOOD + "0.1,left_hip,1,2,3,1.5\n", r"outside \[0, 1\]"),
    "dup.csv": (_HEAD + _GOOD + "0,left_hip,1,2,3,1\n", "twice"),
    "nan_time.csv": (_HEAD + _GOOD + "x,left_hip,1,2,3,1\n", "time_s"),
    "backwards.csv": (_HEAD + "1," + _GOOD[2:] + "0,left_hip,1,2,3,1\n", "backwards"),
    "name.csv": (_HEAD + _GOOD + "0,Left Hip,1,2,3,1\n", "joint name"),
    "fields.csv": (_HEAD + _GOOD + "0.2,left_hip,1,2\n", "line"),
    "missing_joint.csv": (_HEAD + _GOOD.replace("0,right_hip,1,2,3,1\n", ""), "right_hip"),
    "header_only.csv": (_HEAD, "no data rows"),
}


@pytest.mark.parametrize("name", list(GENERIC_BAD))
def test_generic_csv_rejects_bad_content(tmp_path, name):
    text, what = GENERIC_BAD[name]
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(InputError, match=what):
        load_skeleton(p)


# -- bad input of every kind ----------------------------------------------------------------
# each bad file from a real one (laban, msr, utk: the bytes of a Kinect v2, an MSR Action3D
# and a UTKinect recording) or from nothing
BAD_FILES = {
    "empty.csv": lambda laban, msr, utk: b"",
    "blank.csv": lambda laban, msr, utk: b"\n \n",
    "binary.bin": lambda laban, msr, utk: bytes(range(256)) * 8,
    "latin1.txt": lambda laban, msr, utk: "x\xe9y".encode("latin-1") * 20,
    "truncated_kinect2.csv": lambda laban, msr, utk: laban[: len(laban) // 2 + 17],
    "truncated_msr.txt": lambda laban, msr, utk: b"\n".join(msr.splitlines()[:-3]) + b"\n",
    "truncated_utk.txt": lambda laban, msr, utk: utk[:5000],
    "words.txt": lambda laban, msr, utk: b"hello world\nthis is not a skeleton\n",
    "json.json": lambda laban, msr, utk: b'{"time_s": [0, 1]}\n',
    "nan_kinect2.csv": lambda laban, msr, utk: laban.replace(b"0.0111604", b"nan", 1),
}


@pytest.mark.parametrize("name", list(BAD_FILES))
def test_bad_inputs_raise_input_error_naming_the_file(tmp_path, shared_data, name):
    laban = (shared_data / "labanotation-kinect-v2" / "Ges01_wavehand.csv").read_bytes()
    msr = (shared_data / "msr-action3d" / "a01_s01_e01_skeleton3D.txt").read_bytes()
    utk = (shared_data / "utkinect-action3d" / "joints_s01_e01.txt").read_bytes()
    p = tmp_path / name
    p.write_bytes(BAD_FILES[name](laban, msr, utk))
    with pytest.raises(InputError) as info:
        load_skeleton(p)
    assert info.value.source == str(p), name


def test_a_folder_a_missing_file_and_an_unknown_format_are_input_errors(tmp_path, shared_data):
    with pytest.raises(InputError, match="directory"):
        load_skeleton(tmp_path)
    with pytest.raises(InputError, match="no such file"):
        load_skeleton(tmp_path / "missing.csv")
    with pytest.raises(InputError, match="unknown format"):
        load_skeleton(shared_data / "msrc-12" / "P1_1_1_p06.csv", "kinect9")


@pytest.mark.parametrize("fmt", ["kinect2", "msr3d", "utkinect", "generic"])
def test_wrong_explicit_format_is_input_error(shared_data, fmt):
    with pytest.raises(InputError):
        load_skeleton(shared_data / "msrc-12" / "P1_1_1_p06.csv", fmt)


def test_msrc_as_msr3d_is_rejected(shared_data):
    with pytest.raises(InputError, match="4"):
        load_skeleton(shared_data / "msrc-12" / "P1_1_1_p06.csv", "msr3d")


def test_all_skeleton_files_have_finite_times_and_required_joints(shared_data):
    n = 0
    for path in sorted(shared_data.glob("*/*")):
        if path.suffix == ".mp4" or path.name == "README.md":
            continue
        sk = load_skeleton(path)
        n += 1
        assert all(sk.has(j) for j in REQUIRED_JOINTS)
        assert np.isfinite(sk.time_s).all() and sk.time_s[0] == 0.0
        assert ((sk.confidence >= 0) & (sk.confidence <= 1)).all()
        tracked = ~np.isnan(sk.positions).any(axis=2)
        assert (sk.confidence[~tracked] == 0).all()
        assert not math.isnan(np.nanmedian(sk.joint("right_wrist")[:, 2]))
    assert n == 4 + 98 + 12 + 2


def test_bundled_recordings_load_and_are_the_documented_copies(assets):
    import hashlib

    readme = (assets / "README.md").read_text()
    rec = assets / "recordings"
    files = sorted(p for p in rec.rglob("*") if p.is_file())
    assert len(files) == 6
    for p in files:
        digest = hashlib.sha1(p.read_bytes()).hexdigest()
        assert f"`{p.name}`" in readme and digest in readme, p.name
        fmt = detect_format(p)
        assert fmt == ("video" if p.suffix == ".mp4" else
                       "msr3d" if "skeleton3D" in p.name else "kinect2")
        if fmt != "video":
            assert len(load_skeleton(p)) > 50


def test_tabs_and_crlf_variants_read_the_same(tmp_path, shared_data):
    msr = shared_data / "msr-action3d" / "a01_s01_e01_skeleton3D.txt"
    tabbed = tmp_path / "tabs.txt"
    tabbed.write_text(msr.read_text().replace(" ", "\t"))
    np.testing.assert_array_equal(load_skeleton(tabbed).positions, load_skeleton(msr).positions)
    laban = shared_data / "labanotation-kinect-v2" / "Ges01_wavehand.csv"
    crlf = tmp_path / "crlf.csv"
    crlf.write_bytes(laban.read_bytes().replace(b"\n", b"\r\n"))
    a, b = load_skeleton(crlf), load_skeleton(laban)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.time_s, b.time_s)


def test_video_and_camera_sources_dispatch_to_the_video_module(monkeypatch, shared_data):
    video = pytest.importorskip("zeno_session.capture.video")
    calls = []
    fake = make_skeleton()

    def extract(source, *, progress=None, cancel=None, stop=None):
        calls.append((source, progress, cancel, stop))
        return fake

    monkeypatch.setattr(video, "extract_skeleton", extract)
    progress, cancel = (lambda done, total: None), object()
    mp4 = shared_data / "kard-rgb-video" / "a02_s01_e01.mp4"
    assert load_skeleton(mp4, progress=progress, cancel=cancel) is fake
    assert load_skeleton("camera:2") is fake and load_skeleton(0) is fake
    assert load_skeleton(3, "camera") is fake and load_skeleton("4", "camera") is fake
    assert [c[0] for c in calls] == [mp4, 2, 0, 3, 4]
    assert calls[0][1] is progress and calls[0][2] is cancel
    stop = object()
    assert load_skeleton("camera:1", stop=stop) is fake
    assert calls[-1][3] is stop
    with pytest.raises(InputError, match="camera"):
        load_skeleton(mp4, "camera")


def test_an_angle_csv_is_named_as_such_not_read_as_a_skeleton(tmp_path):
    p = tmp_path / "angles.csv"
    p.write_text("time_s,right_alpha,right_beta,right_gamma,right_theta\n0,1,2,3,4\n")
    with pytest.raises(InputError, match="arm-angle CSV"):
        load_skeleton(p)


def test_explicit_format_reader_refuses_binary_and_non_utf8_like_every_reader(tmp_path,
                                                                               shared_data):
    """The sensor readers share `inputfile.check_input_text` with the angle CSV reader."""
    msr = (shared_data / "msr-action3d" / "a01_s01_e01_skeleton3D.txt").read_bytes()
    binary, latin1, bom = tmp_path / "b.txt", tmp_path / "l.txt", tmp_path / "bom.txt"
    binary.write_bytes(msr[:100] + b"\x00" + msr[100:])
    latin1.write_bytes(msr[:100] + "\xe9".encode("latin-1") + msr[100:])
    bom.write_bytes(b"\xef\xbb\xbf" + msr)
    with pytest.raises(InputError) as info:
        load_skeleton(binary, "msr3d")
    assert info.value.message == "binary data, not a MSR Action3D skeleton3D file"
    with pytest.raises(InputError) as info:
        load_skeleton(latin1, "msr3d")
    assert info.value.message == "not text (not UTF-8), not a MSR Action3D skeleton3D file"
    plain = load_skeleton(shared_data / "msr-action3d" / "a01_s01_e01_skeleton3D.txt", "msr3d")
    np.testing.assert_array_equal(load_skeleton(bom, "msr3d").positions, plain.positions)


def test_check_input_text_probe_boundary(tmp_path):
    """A multi-byte character cut by the 64 KiB probe is fine when the file goes on; a
    bad byte inside the probe, or a file that ends in half a character, is not UTF-8."""
    from zeno_session.inputfile import BINARY_PROBE, check_input_text

    p = tmp_path / "f.txt"
    cut = b"1" * (BINARY_PROBE - 1) + "é".encode() + b"2\n"  # é spans the probe's end
    assert check_input_text(p, cut, "a file") is cut
    with pytest.raises(InputError, match="not UTF-8"):
        check_input_text(p, b"1" * (BINARY_PROBE - 1) + b"\xc3", "a file")  # ends mid-char
    with pytest.raises(InputError, match="not UTF-8"):
        check_input_text(p, b"12\xe9" + cut, "a file")
    assert check_input_text(p, b"\xef\xbb\xbf1 2\n", "a file") == b"1 2\n"


@pytest.mark.parametrize("name", ["angles.csv", "angles.txt"])
def test_angle_csv_written_by_trajectory_is_recognised_and_sidecars_agree(tmp_path, name):
    """An angle CSV written by `trajectory` (all 8 columns) is named as such, and the
    skeleton CSV's sidecar rule finds the `.meta.json` the angle writer made."""
    from zeno_session.capture.readers import meta_path
    from zeno_session.trajectory import COLUMNS, AngleTrajectory, write_angles_csv

    p = tmp_path / name
    traj = AngleTrajectory(np.array([0.0, 0.1]), COLUMNS, np.zeros((2, len(COLUMNS))),
                           {"note": "x"})
    write_angles_csv(traj, p)
    assert meta_path(p).is_file()
    assert sorted(f.name for f in tmp_path.iterdir()) == sorted([name, meta_path(p).name])
    with pytest.raises(InputError, match="arm-angle CSV"):
        load_skeleton(p)
