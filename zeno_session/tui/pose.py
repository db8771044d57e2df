"""The pose view (SPEC §11): a stick figure of the body, front and side, in braille cells.

`PoseView` plays a take's figures through time (space plays/pauses, ←/→ step a frame, while
it has the focus; screens with a text field add an F-key) or shows a live figure the replay
screen updates (the robot's arms from the commanded and present angles). The geometry is in
`pose_draw` (pure, tested cell by cell); `take_pose` finds what a take can be drawn from.
"""

from __future__ import annotations

import contextlib
import time
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from rich.text import Text
from textual.binding import Binding, BindingType
from textual.widget import Widget

from zeno_session.session.records import SKELETON_FILE, TrainerTake, typed_take
from zeno_session.tui.pose_draw import (
    ROBOT_BODY,
    Body,
    Pose,
    angles_pose,
    dot_size,
    extent,
    fit_bounds,
    pose_grid,
    skeleton_pose,
)

if TYPE_CHECKING:
    from zeno_session.session.trial import Trial

PLAY_INTERVAL = 0.1  # s between animation frames (10 a second is smooth enough in braille)
_CAPTIONS = {"front": "front (facing)", "side": "side (→ forward)"}


def take_pose(trial: Trial, step: str) -> tuple[Pose, str] | None:
    """The figure of `trial`'s take in use of `step` ("trainer" or "subject") and what it
    was drawn from: the take's skeleton, the library gesture's skeleton (a bundled trainer),
    the first trial's (a reused trainer), else — none, or a damaged one — its angles through
    forward kinematics."""
    from zeno_session.capture.readers import read_skeleton_file
    from zeno_session.errors import InputError

    take = typed_take(trial.used_take(step))
    if take is None:
        return None
    candidates = [take.skeleton_file]
    lib = take.library_gesture() if isinstance(take, TrainerTake) else None
    if lib is not None:
        from zeno_session.session.library import find_gesture

        with contextlib.suppress(InputError):  # the gesture is gone: draw from the angles
            candidates.append(find_gesture(lib[0], version=lib[1]).folder / SKELETON_FILE)
    src = take.reused_from if isinstance(take, TrainerTake) else None
    if src is not None:
        other = trial.session.trial(src[0])
        found = [t for t in other.typed_takes(step) if t.number == src[1]]
        if found:
            candidates.append(found[0].skeleton_file)
    for path in candidates:
        if path.is_file():
            try:
                return skeleton_pose(read_skeleton_file(path, "generic")), "skeleton"
            except InputError:  # a damaged skeleton: the angles still show the movement
                continue
    angles = trial.trainer_angles() if step == "trainer" else trial.subject_angles()
    return angles_pose(angles, Body()), "angles (forward kinematics)"


def live_frame(values: dict[str, float], body: Body = ROBOT_BODY) -> dict[str, np.ndarray]:
    """One figure from the latest angle of each joint (degrees, `<arm>_<joint>` keys)."""
    from zeno_session.trajectory import AngleTrajectory

    cols = tuple(sorted(values))
    traj = AngleTrajectory(np.array([0.0]), cols, np.array([[values[c] for c in cols]], float))
    return angles_pose(traj, body).frame(0)


def robot_layers(command: Any, feedback: Any) -> list[tuple[Pose, str, str]]:
    """A played robot take's arms by forward kinematics: commanded and present, to replay."""
    return [(angles_pose(traj, ROBOT_BODY), label, colour)
            for traj, label, colour in ((command, "commanded", "cyan"),
                                        (feedback, "present", "yellow"))
            if traj is not None and len(traj)]


def robot_live(columns: tuple[str, ...], commanded: list[float], present: list[float]
               ) -> list[tuple[dict[str, np.ndarray], str, str]]:
    """The robot's arms now, from the latest commanded and present angle of each joint (a
    joint not read yet is NaN, so its segment is left out rather than drawn at zero)."""
    return [(live_frame(dict(zip(columns, row, strict=True))), label, colour)
            for row, label, colour in ((commanded, "commanded", "cyan"),
                                       (present, "present", "yellow"))]


def reach_pose(body: Body = ROBOT_BODY) -> Pose:
    """Points spanning everywhere `body`'s arms can reach (a fixed frame for live figures)."""
    r = body.upper_arm + body.forearm
    w, h = body.shoulder_half_width, body.trunk
    box = np.array([[-w - r, h - r, -r], [w + r, h + r, r], [0.0, 0.0, 0.0]])
    return Pose(np.zeros(3), {"reach": box})


def _append_row(out: Text, mask: np.ndarray, owner: np.ndarray, colours: list[str]) -> None:
    """One row of braille cells, appended as runs of one colour (few spans, cheap redraws)."""
    run: list[str] = []
    style: str | None = None
    for v, k in zip(mask.tolist(), owner.tolist(), strict=True):
        cell_style = colours[k] if v else None
        if cell_style != style and run:
            out.append("".join(run), style=style)
            run = []
        style = cell_style
        run.append(chr(0x2800 + v) if v else " ")
    if run:
        out.append("".join(run), style=style)


class PoseView(Widget, can_focus=True):
    """Front and side stick figures; one colour per figure, a caption and a time line."""

    DEFAULT_CSS = """
    PoseView { width: 1fr; height: 1fr; min-height: 8; }
    PoseView:focus { background: $boost; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("space", "toggle", "Play/pause pose", tooltip="Play or pause the stick figure"),
        Binding("left", "step(-1)", "Pose ◀", tooltip="One frame back (pauses)"),
        Binding("right", "step(1)", "Pose ▶", tooltip="One frame on (pauses)"),
    ]

    def __init__(self, title: str = "pose", *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.title = title
        self._layers: list[tuple[Pose, str, str]] = []
        self._live: list[tuple[dict[str, np.ndarray], str, str]] = []
        self._frame_of: list[Pose] = []
        self._boxes: dict[str, tuple[float, float, float, float] | None] = {}
        self.t = 0.0
        self.playing = False
        self._last = 0.0
        self.note = ""

    def on_mount(self) -> None:
        self.set_interval(PLAY_INTERVAL, self._tick)

    # -- what is drawn -----------------------------------------------------------------
    def show_take(self, layers: list[tuple[Pose, str, str]], note: str = "") -> None:
        """Figures (pose, label, colour) that play together through time, from the start."""
        self._layers = [x for x in layers if len(x[0])]
        self._live = []
        self._frame_of = [p for p, _, _ in self._layers]
        self._boxes = {}
        self.t, self.playing, self.note = 0.0, False, note
        self.refresh()

    def show_live(self, layers: list[tuple[dict[str, np.ndarray], str, str]],
                  frame: Pose | None = None, note: str = "") -> None:
        """Figures of one moment (e.g. the robot now); `frame` fixes the picture's bounds."""
        self._layers = []
        self._live = layers
        if frame is not None or "live" not in self._boxes:  # a fixed frame, kept while live
            self._frame_of = [frame or reach_pose()]
            self._boxes = {"live": None}
        self.note = note
        self.refresh()

    @property
    def duration(self) -> float:
        ts = [float(p.time_s[-1] - p.time_s[0]) for p, _, _ in self._layers if len(p) > 1]
        return max(ts, default=0.0)

    def frame_index(self, k: int = 0) -> int:
        """The frame of layer `k` shown now."""
        return self._layers[k][0].index_at(self.t) if self._layers else 0

    # -- actions -----------------------------------------------------------------------
    def action_toggle(self) -> None:
        if not self._layers:
            return
        if not self.playing and self.t >= self.duration:
            self.t = 0.0  # at the end: play again from the start
        self.playing = not self.playing
        self._last = time.monotonic()
        self.refresh()

    def action_step(self, frames: int) -> None:
        if not self._layers:
            return
        self.playing = False
        pose = self._layers[0][0]
        i = min(max(pose.index_at(self.t) + int(frames), 0), len(pose) - 1)
        self.t = float(pose.time_s[i] - pose.time_s[0])
        self.refresh()

    def _tick(self) -> None:
        if not self.playing:
            return
        now = time.monotonic()
        self.t += now - self._last
        self._last = now
        if self.t >= self.duration:
            self.t, self.playing = self.duration, False
        self.refresh()

    # -- drawing -----------------------------------------------------------------------
    def _frames(self) -> list[tuple[dict[str, np.ndarray], str, str]]:
        if self._live:
            return self._live
        return [(p.frame(p.index_at(self.t)), label, colour) for p, label, colour in self._layers]

    def render(self) -> Text:
        w, h = self.size.width, self.size.height
        out = Text(no_wrap=True, overflow="crop")
        head = Text(self.title, style="bold")
        figures = self._frames()
        for _, label, colour in figures:
            head.append("  ━ ", style=colour)
            head.append(label)
        out.append_text(head)
        if not figures:
            out.append("\n  (nothing to draw yet)")
            return out
        vw, vh = max((w - 1) // 2, 1), max(h - 3, 1)
        for view in ("front", "side"):  # fixed for a take: computed once, not every frame
            if view not in self._boxes:
                self._boxes[view] = extent(self._frame_of, view)
        boxes = [self._boxes[view] for view in ("front", "side")]
        # one scale for both views: the same arm is as long in front as from the side
        scale = max((dot_size(b, vw, vh) for b in boxes if b is not None), default=0.0)
        grids = []
        for view, box in zip(("front", "side"), boxes, strict=True):
            grids.append(None if box is None else pose_grid(
                [f for f, _, _ in figures], view, vw, vh, fit_bounds(box, vw, vh, scale)))
        out.append("\n" + _CAPTIONS["front"].ljust(vw + 1)[:vw + 1] + _CAPTIONS["side"][:vw],
                   style="dim")
        colours = [c for _, _, c in figures]
        for r in range(vh):
            out.append("\n")
            for g, grid in enumerate(grids):
                if g:
                    out.append("│", style="dim")
                if grid is None:
                    out.append(" " * vw)
                    continue
                mask, owner = grid
                _append_row(out, mask[r], owner[r], colours)
        if self._layers:
            pose = self._layers[0][0]
            i = pose.index_at(self.t)
            state = "playing" if self.playing else "paused"
            line = (f"\n{self.t:4.1f}/{self.duration:.1f} s · frame {i + 1}/{len(pose)} · "
                    f"{state} · space ▶/❚❚ · ←/→ step" + (f" · {self.note}" if self.note else ""))
        else:
            line = "\n" + self.note
        out.append(line, style="dim")
        return out
