"""The pose view's drawing (tui/pose_draw.py): a hand-built skeleton in a known FK pose.

The skeleton stands in a Kinect-like world frame (facing −z, turned and shifted): shoulders 2 units
either side of the trunk, 4 above the hip centre (hips ±1); its right arm points forward
(alpha 90°) with the forearm straight up (theta 90°, gamma 0), its left arm straight out
sideways (beta 90°, elbow straight); upper arms 3 long, forearms 2. With bounds chosen so
one braille dot is one unit, every lit dot is listed by hand below, and the glyphs follow
from the Unicode braille dot numbering — not from the code under test.
"""

from __future__ import annotations

import asyncio
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers.session import scored_trial
from helpers.tui import (  # the app's Pilot helpers
    BUNDLED,
    make_app,
    press,
    reopen_first,
    settle,
    status_text,
)
from textual.widgets import Input

from zeno_session.capture.skeleton import Skeleton
from zeno_session.kinematics import arm_angles
from zeno_session.trajectory import AngleTrajectory
from zeno_session.tui.demo import DemoScreen
from zeno_session.tui.imitation import ImitationScreen
from zeno_session.tui.pose import PoseView
from zeno_session.tui.pose_draw import (
    ROBOT_BODY,
    Body,
    angles_pose,
    extent,
    fit_bounds,
    grid_text,
    pose_grid,
    skeleton_pose,
)

#: Unicode braille: dots 1-2-3 (left column, top down), 4-5-6 (right column), 7 and 8 below
_DOT = {(0, 0): 0x01, (1, 0): 0x02, (2, 0): 0x04, (0, 1): 0x08, (1, 1): 0x10, (2, 1): 0x20,
        (3, 0): 0x40, (3, 1): 0x80}


def glyphs(dots: set[tuple[int, int]], width: int, height: int) -> list[str]:
    """Rows of braille glyphs with the (x, y) dots lit (y counted down from the top)."""
    cells = np.zeros((height, width), dtype=int)
    for x, y in dots:
        cells[y // 4, x // 2] |= _DOT[(y % 4, x % 2)]
    return ["".join(chr(0x2800 + int(v)) if v else " " for v in row) for row in cells]


def hand_built() -> Skeleton:
    """One frame in a Kinect-like world: the person faces −z with their right along +x
    (SPEC §3: Z = Y × X is then −z), then turned 30° about the vertical and moved."""
    body = {"right_hip": (1, 0, 0), "left_hip": (-1, 0, 0),
            "right_shoulder": (2, 4, 0), "left_shoulder": (-2, 4, 0),
            "right_elbow": (2, 4, 3), "right_wrist": (2, 6, 3),  # forward, then up
            "left_elbow": (-5, 4, 0), "left_wrist": (-7, 4, 0)}  # straight out to the left
    names = tuple(body)
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    turn = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]) @ np.diag([1.0, 1.0, -1.0])
    pos = np.array([turn @ np.array(body[n], float) + (1.0, 0.5, 2.0) for n in names])
    return Skeleton(np.array([0.0]), names, pos[None], np.ones((1, len(names))))


def test_the_skeleton_is_the_pose_it_was_built_as() -> None:
    a = arm_angles(hand_built(), "both")
    row = dict(zip(a.columns, a.values[0], strict=True))
    assert row["right_alpha"] == pytest.approx(90) and row["right_theta"] == pytest.approx(90)
    assert row["right_beta"] == pytest.approx(0, abs=1e-9)
    assert row["right_gamma"] == pytest.approx(0, abs=1e-9)
    assert row["left_beta"] == pytest.approx(90)
    assert row["left_theta"] == pytest.approx(0, abs=1e-6)


# front view (facing the person: their right on the left): one dot per unit with x from -3
# to 8 and y from -1 to 6 on 6 x 2 cells, i.e. dot (x + 3, 6 - y)
FRONT_DOTS = ({(3, 6 - y) for y in range(5)}            # trunk x = 0, y 0..4
              | {(x + 3, 6) for x in (-1, 0, 1)}       # hips, y = 0
              | {(x + 3, 2) for x in range(-2, 3)}     # shoulders, y = 4
              | {(1, 6 - y) for y in (4, 5, 6)}        # right forearm up at x = -2
              | {(x + 3, 2) for x in range(2, 8)})     # left arm out: x 2..7
# side view (from their left: forward right): x from -1 to 4 on 3 x 2 cells, dot (x+1, 6-y)
SIDE_DOTS = ({(1, 6 - y) for y in range(5)}             # trunk, hips and shoulders on it
             | {(x + 1, 2) for x in range(4)}          # right upper arm forward 0..3
             | {(4, 6 - y) for y in (4, 5, 6)})        # right forearm up at z = 3


@pytest.mark.parametrize("view, width, bounds, dots", [
    ("front", 6, (-3.0, 8.0, -1.0, 6.0), FRONT_DOTS),
    ("side", 3, (-1.0, 4.0, -1.0, 6.0), SIDE_DOTS),
])
def test_a_known_pose_draws_the_cells_worked_out_by_hand(view: str, width: int,
                                                         bounds: tuple, dots: set) -> None:
    expected = glyphs(dots, width, 2)
    pose = skeleton_pose(hand_built())
    mask, owner = pose_grid([pose.frame(0)], view, width, 2, bounds)
    assert grid_text(mask) == expected
    assert set(owner[mask > 0].tolist()) == {0}
    # the same angles drawn by forward kinematics on a body of the same lengths: same cells
    a = arm_angles(hand_built(), "both")
    fk = angles_pose(a, Body(shoulder_half_width=2, hip_half_width=1, trunk=4, upper_arm=3,
                             forearm=2))
    mask_fk, _ = pose_grid([fk.frame(0)], view, width, 2, bounds)
    assert grid_text(mask_fk) == expected


def test_front_view_of_the_pattern_looks_like_the_pose() -> None:
    # a readable picture of the same expectation: the raised forearm, the arm held out
    lit = ["".join("#" if c != " " else "." for c in row) for row in glyphs(FRONT_DOTS, 6, 2)]
    assert lit == ["######", ".##..."]


def test_fit_bounds_makes_a_dot_the_same_length_across_and_up() -> None:
    x0, x1, y0, y1 = fit_bounds((0.0, 1.0, 0.0, 1.0), 20, 5)
    assert (x1 - x0) / (2 * 20 - 1) == pytest.approx((y1 - y0) / (4 * 5 - 1))
    assert x0 <= 0 and x1 >= 1 and y0 <= 0 and y1 >= 1
    assert 0.5 * (x0 + x1) == pytest.approx(0.5) and 0.5 * (y0 + y1) == pytest.approx(0.5)


def test_untracked_points_break_the_figure_instead_of_drawing_to_zero() -> None:
    sk = hand_built()
    pos = sk.positions.copy()
    pos[0, sk.joints.index("left_wrist")] = np.nan
    sk = Skeleton(sk.time_s, sk.joints, pos, sk.confidence)
    mask, _ = pose_grid([skeleton_pose(sk).frame(0)], "front", 6, 2, (-3.0, 8.0, -1.0, 6.0))
    # the left forearm (x 5..7) is gone, the upper arm up to the elbow at x = 5 stays
    expected = FRONT_DOTS - {(x + 3, 2) for x in (6, 7)}
    assert grid_text(mask) == glyphs(expected, 6, 2)


def test_a_trajectory_with_one_arm_draws_no_other_arm() -> None:
    t = np.array([0.0, 1.0])
    one = AngleTrajectory(t, ("right_alpha", "right_beta", "right_gamma", "right_theta"),
                          np.array([[0.0, 0.0, 0.0, 0.0], [90.0, 0.0, 0.0, 90.0]]))
    pose = angles_pose(one)
    assert np.isnan(pose.points["left_wrist"]).all()
    assert np.isfinite(pose.points["right_wrist"]).all()
    assert pose.index_at(0.5) == 0 and pose.index_at(1.0) == 1 and pose.index_at(9) == 1
    box = extent([pose], "side")
    assert box is not None and box[1] > ROBOT_BODY.upper_arm  # the forward reach is in the frame


# -- the app: Pilot drives the keys --------------------------------------------------------
@pytest.fixture(scope="module")
def scored(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A scored trial as the app makes it (bundled wave, simulated robot, a bundled subject
    recording), built with the engine directly: quicker than driving a whole trial."""
    from zeno_session.session import Session

    root = tmp_path_factory.mktemp("scored") / "sessions"
    s = Session.create(root, "DEMO01")
    t = scored_trial(s, None, BUNDLED / "recordings" / "msr-action3d"
                     / "a01_s01_e01_high_arm_wave_skeleton3D.txt",
                     gesture="wave", weight_lb=0.0, library_gesture="wave")
    t.propose()
    return s.folder


def copied(folder: Path, tmp_path: Path) -> Path:
    """A copy of `folder` as the one session under this test's sessions root."""
    return Path(shutil.copytree(folder, tmp_path / "sessions" / folder.name))


def _view_text(view: object) -> str:
    return str(view.render())  # type: ignore[attr-defined]


def test_trainer_screen_steps_and_plays_the_stick_figure(tmp_path, assets) -> None:
    async def go() -> None:
        app = make_app(tmp_path, assets)
        async with app.run_test(size=(140, 45)) as pilot:
            await settle(pilot, app)
            await press(pilot, app, "f5")
            assert isinstance(app.screen, DemoScreen), app.errors_shown
            view = app.screen.query_one(PoseView)
            assert app.focused is view  # its keys work at once
            assert view.frame_index() == 0 and not view.playing
            first = _view_text(view)
            assert "front (facing)" in first and "side (→ forward)" in first
            assert "frame 1/" in first and "from the skeleton" in first
            await press(pilot, app, *["right"] * 30)
            assert view.frame_index() == 30
            moved = _view_text(view)
            assert "frame 31/" in moved
            braille = {c for c in first + moved if 0x2800 < ord(c) <= 0x28FF}
            assert braille  # a figure is drawn, in braille cells
            body = lambda text: text.splitlines()[2:-1]  # noqa: E731 - the two views' rows
            assert body(first) != body(moved)  # the arm moved between frame 1 and 31
            await press(pilot, app, "left")
            assert view.frame_index() == 29
            await press(pilot, app, "space")
            assert view.playing
            t0 = view.t
            await pilot.pause(0.35)
            assert view.t > t0 + 0.1  # the animation runs on its own
            await press(pilot, app, "space")
            assert not view.playing
            await press(pilot, app, "right")
            assert not view.playing  # stepping pauses

    asyncio.run(go())


def test_subject_screen_f7_plays_the_subject_figure_while_typing(tmp_path, scored) -> None:
    copied(scored, tmp_path)

    async def go() -> None:
        app = make_app(tmp_path, BUNDLED)
        async with app.run_test(size=(140, 45)) as pilot:
            await reopen_first(pilot, app)
            await press(pilot, app, "s")
            assert isinstance(app.screen, ImitationScreen)
            view = app.screen.query_one(PoseView)
            assert isinstance(app.focused, Input)
            assert view.duration > 1.0 and "subject" in _view_text(view)
            await press(pilot, app, "f7")
            assert view.playing
            await press(pilot, app, "f7")
            assert not view.playing
            assert "Play pose" in {c.title for c in app.get_system_commands(app.screen)}

    asyncio.run(go())


def test_score_screen_d_writes_the_report_and_o_writes_both(tmp_path, scored) -> None:
    folder = copied(scored, tmp_path)
    assert not (folder / "session.xlsx").exists() and not (folder / "report.pdf").exists()

    async def go() -> tuple[str, str]:
        app = make_app(tmp_path, BUNDLED)
        async with app.run_test(size=(140, 45)) as pilot:
            await reopen_first(pilot, app)
            await press(pilot, app, "d")
            after_d = status_text(app)
            assert (folder / "report.pdf").is_file() and not (folder / "session.xlsx").exists()
            (folder / "report.pdf").unlink()
            await press(pilot, app, "o")
            return after_d, status_text(app)

    after_d, after_o = asyncio.run(go())
    assert "report.pdf" in after_d
    assert "session.xlsx" in after_o and "report.pdf" in after_o
    assert (folder / "report.pdf").is_file() and (folder / "session.xlsx").is_file()
    assert len(_pdf_pages(folder / "report.pdf")) == 2  # summary + the one trial
    events = (folder / "events.jsonl").read_text()
    assert events.count('"report_written"') == 2  # d, then o


def _pdf_pages(path) -> list[str]:
    from pypdf import PdfReader

    return [p.extract_text() for p in PdfReader(path).pages]


def test_replay_screen_draws_the_robot_arms_live_then_the_take(tmp_path, assets) -> None:
    from zeno_session.tui.replay import ReplayScreen

    async def go() -> None:
        app = make_app(tmp_path, assets, realtime=True)
        async with app.run_test(size=(140, 45)) as pilot:
            await settle(pilot, app)
            await press(pilot, app, "f5", "a")
            await press(pilot, app, "f5")
            assert isinstance(app.screen, ReplayScreen), status_text(app)
            view = app.screen.query_one(PoseView)
            await pilot.press("p")
            for _ in range(200):  # the approach to the start pose comes first, then samples
                await pilot.pause(0.1)
                if view._live:
                    break
            assert app.robot_moving, (status_text(app), app.errors_shown)
            live = view._live  # the arms drawn from the latest samples the player reported
            assert [label for _, label, _ in live] == ["commanded", "present"]
            hand = app.trial.hand
            wrist = live[0][0][f"{hand}_wrist"]
            assert np.isfinite(wrist).all()  # the active arm is drawn ...
            assert np.isnan(live[0][0][f"{'left' if hand == 'right' else 'right'}_wrist"]).all()
            text = _view_text(view)
            assert "live ·" in text and any(0x2800 < ord(c) <= 0x28FF for c in text)
            await press(pilot, app, "s")  # soft stop; the take is kept
            await settle(pilot, app)
            assert not app.robot_moving, status_text(app)
            # afterwards: the played take, commanded and present, to step through
            assert [label for _, label, _ in view._layers] == ["commanded", "present"], (
                status_text(app), app.errors_shown)
            await press(pilot, app, "right", "right")
            assert view.frame_index() == 2

    asyncio.run(go())


def test_a_take_without_a_readable_skeleton_is_drawn_from_its_angles(tmp_path, scored) -> None:
    from zeno_session.session import Session
    from zeno_session.tui.pose import take_pose

    folder = copied(scored, tmp_path)
    trial = Session.open(folder).trial(1)
    pose, what = take_pose(trial, "subject")
    assert what == "skeleton" and len(pose) == len(trial.subject_angles())
    trial.used_take("subject").file("skeleton.csv").write_text("time_s,joint\n1,2,3\n")
    pose, what = take_pose(trial, "subject")
    assert what == "angles (forward kinematics)" and len(pose) == len(trial.subject_angles())
    _, what = take_pose(trial, "trainer")  # the bundled gesture's own skeleton
    assert what == "skeleton"
