"""The gesture library (SPEC §8): accepted trainer demonstrations, reused across sessions.

A gesture is a folder `<library>/<name>/v<NNN>/` holding `gesture.json` (name, version,
hand, description, fit and capture parameters, provenance: where the demonstration came
from, its SHA-256, which session/trial), `angles.csv` (the demonstration, SPEC §3),
`model.json` (the learnt DMP) and, when known, `skeleton.csv`. Saving never overwrites:
each save is a new version, written in a hidden folder and renamed into place whole.
Two libraries are searched: the user's (`$ZENO_GESTURES`, else `<sessions root>/../gestures`)
and the bundled one (`assets/gestures/`, built from `assets/recordings/` by
`build_bundled_gestures`; a test checks that the shipped files match what it builds).
"""

from __future__ import annotations

import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from zeno_session import __version__
from zeno_session.atomic import atomic_write_json
from zeno_session.errors import InputError
from zeno_session.session.store import (  # a gesture keeps a take's files, same names
    ANGLES_FILE,
    MODEL_FILE,
    SKELETON_FILE,
    file_sha256,
    now_iso,
    read_json,
)
from zeno_session.trajectory import AngleTrajectory, read_angles_csv, write_angles_csv

GESTURE_FILE = "gesture.json"
NAME_PATTERN = re.compile(r"[a-z0-9][a-z0-9_-]{0,47}")
_VERSION_RE = re.compile(r"v(\d{3,})")


@dataclass(frozen=True)
class BundledSource:
    """One bundled gesture: the recording it is learnt from and the arm that performs it."""

    name: str
    recording: str  # file name, searched for under the recordings folder
    hand: str
    description: str
    dataset: str
    license: str


#: the gestures shipped in assets/gestures, learnt from recordings in assets/recordings
BUNDLED: tuple[BundledSource, ...] = (
    BundledSource("wave", "Ges01_wavehand.csv", "right",
                  "Right arm up above the head, waves side to side, comes down.",
                  "Microsoft Labanotation Suite, Kinect v2 (KinectReader)", "MIT"),
    BundledSource("come_here", "Ges04_comehere.csv", "left",
                  "Right arm held out sideways, the left forearm beckons "
                  "(learnt from the left arm).",
                  "Microsoft Labanotation Suite, Kinect v2 (KinectReader)", "MIT"),
    BundledSource("draw_lines", "Ges03_drawlines.csv", "right",
                  "The right arm draws straight strokes in several directions.",
                  "Microsoft Labanotation Suite, Kinect v2 (KinectReader)", "MIT"),
    BundledSource("chicken_wing", "Ges06_chickenwing.csv", "right",
                  "Both arms flap with the elbows out (learnt from the right arm).",
                  "Microsoft Labanotation Suite, Kinect v2 (KinectReader)", "MIT"),
)


@dataclass(frozen=True)
class GestureInfo:
    """One stored gesture version."""

    name: str
    version: int
    folder: Path
    hand: str
    description: str = ""
    bundled: bool = False
    fit_params: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    created: str = ""


def user_library_dir() -> Path:
    """The user's gesture library: $ZENO_GESTURES, else `<sessions root>/../gestures`."""
    from zeno_session.paths import sessions_dir

    env = os.environ.get("ZENO_GESTURES")
    return Path(env) if env else sessions_dir().parent / "gestures"


def bundled_library_dir() -> Path:
    """The gestures shipped with the app (`assets/gestures`)."""
    from zeno_session.paths import assets_dir

    return assets_dir() / "gestures"


def validate_gesture_name(name: str) -> str:
    """A library name: 1–48 of `a–z 0–9 _ -`, starting with a letter or digit."""
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        raise InputError("gesture name", f"{str(name)[:60]!r}: use 1-48 lower-case letters, "
                                         "digits, '_' or '-' (e.g. wave, fist_bump)")
    return name


def _info(folder: Path, bundled: bool) -> GestureInfo:
    d = read_json(folder / GESTURE_FILE)
    return GestureInfo(name=str(d["name"]), version=int(d["version"]), folder=folder,
                       hand=str(d.get("hand", "right")),
                       description=str(d.get("description", "")), bundled=bundled,
                       fit_params=dict(d.get("fit_params") or {}),
                       provenance=dict(d.get("provenance") or {}),
                       created=str(d.get("created", "")))


def _versions(library: Path, name: str, bundled: bool) -> list[GestureInfo]:
    gdir = library / name
    if not gdir.is_dir():
        return []
    out = []
    for child in gdir.iterdir():
        if _VERSION_RE.fullmatch(child.name) and (child / GESTURE_FILE).is_file():
            try:
                out.append(_info(child, bundled))
            except (InputError, KeyError, ValueError):
                continue
    return sorted(out, key=lambda g: g.version)


def _libraries(library: str | os.PathLike[str] | None) -> list[tuple[Path, bool]]:
    if library is not None:
        lib = Path(library)
        return [(lib, lib.resolve() == bundled_library_dir().resolve())]
    return [(user_library_dir(), False), (bundled_library_dir(), True)]


def list_gestures(library: str | os.PathLike[str] | None = None, *,
                  all_versions: bool = False) -> list[GestureInfo]:
    """Gestures in `library` (default: user then bundled); newest version of each by default.

    A user gesture hides a bundled one of the same name.
    """
    seen: dict[str, list[GestureInfo]] = {}
    for lib, bundled in _libraries(library):
        if not lib.is_dir():
            continue
        for child in sorted(lib.iterdir()):
            if child.is_dir() and NAME_PATTERN.fullmatch(child.name) and child.name not in seen:
                versions = _versions(lib, child.name, bundled)
                if versions:
                    seen[child.name] = versions
    out: list[GestureInfo] = []
    for versions in seen.values():
        out.extend(versions if all_versions else versions[-1:])
    return out


def find_gesture(name: str, *, version: int | None = None,
                 library: str | os.PathLike[str] | None = None) -> GestureInfo:
    """One gesture version (`version` None = newest), or `InputError` listing what exists."""
    validate_gesture_name(name)
    for lib, bundled in _libraries(library):
        versions = _versions(lib, name, bundled)
        if not versions:
            continue
        if version is None:
            return versions[-1]
        for g in versions:
            if g.version == version:
                return g
        raise InputError(f"gesture {name}", f"no version {version} (have "
                                            f"{', '.join(str(g.version) for g in versions)})")
    known = ", ".join(g.name for g in list_gestures(library)) or "none"
    raise InputError(f"gesture {name}", f"not in the gesture library (known: {known})")


def save_gesture(name: str, angles: AngleTrajectory, model: Any, *, hand: str,
                 provenance: dict[str, Any], fit_params: dict[str, Any] | None = None,
                 capture: dict[str, Any] | None = None, skeleton: Any = None,
                 skeleton_file: Path | None = None, description: str = "",
                 library: str | os.PathLike[str] | None = None,
                 created: str | None = None) -> GestureInfo:
    """Save a new version of gesture `name` (never overwriting) and return it."""
    validate_gesture_name(name)
    if hand not in ("right", "left"):
        raise InputError("hand", f"must be right or left, not {hand!r}")
    lib = Path(library) if library is not None else user_library_dir()
    gdir = lib / name
    gdir.mkdir(parents=True, exist_ok=True)
    tmp = gdir / f".partial-{os.getpid()}-{id(angles)}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        write_angles_csv(angles, tmp / ANGLES_FILE)
        model.save(tmp / MODEL_FILE)
        if skeleton is not None:
            from zeno_session.capture import write_skeleton_csv

            write_skeleton_csv(skeleton, tmp / SKELETON_FILE, write_meta=False)
        elif skeleton_file is not None and Path(skeleton_file).is_file():
            shutil.copyfile(skeleton_file, tmp / SKELETON_FILE)
        while True:
            existing = [int(m.group(1)) for c in gdir.iterdir()
                        if (m := _VERSION_RE.fullmatch(c.name))]
            version = max(existing, default=0) + 1
            doc = {"name": name, "version": version, "hand": hand, "description": description,
                   "created": created or now_iso(), "app_version": __version__,
                   "fit_params": dict(fit_params or getattr(model, "params", {}) or {}),
                   "capture": dict(capture or {}), "provenance": provenance,
                   "columns": list(angles.columns), "duration_s": angles.duration,
                   "files": [*sorted(p.name for p in tmp.iterdir()
                                     if not p.name.startswith(".")), GESTURE_FILE]}
            atomic_write_json(tmp / GESTURE_FILE, doc)
            try:
                os.rename(tmp, gdir / f"v{version:03d}")
                break
            except OSError:
                if not (gdir / f"v{version:03d}").exists():
                    raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return _info(gdir / f"v{version:03d}", False)


def save_gesture_from_trial(trial: Any, name: str, *,
                            library: str | os.PathLike[str] | None = None,
                            description: str = "") -> GestureInfo:
    """A trial's trainer take (in use) and DMP (in use) as a new library gesture version."""
    trainer, dmp_take = trial.trainer_take(), trial.dmp_take()
    if trainer is None or dmp_take is None:
        raise InputError(f"trial {trial.number}", "needs a trainer take and a DMP before it "
                                                  "can be saved as a gesture")
    angles = read_angles_csv(trainer.angles_file)
    provenance = {"kind": "session", "session_id": trial.session.session_id,
                  "subject_code": trial.session.subject_code,
                  "operator": trial.session.info.get("operator", ""), "trial": trial.number,
                  "trainer_take": trainer.number, "dmp_take": dmp_take.number,
                  "source_name": trainer.source_name, "sha256": trainer.sha256,
                  "source_format": trainer.format, "from_library": trainer.library}
    return save_gesture(name, angles, trial.model(), hand=trial.hand, provenance=provenance,
                        fit_params=dmp_take.params, capture=trainer.settings,
                        skeleton_file=trainer.skeleton_file, description=description,
                        library=library)


def _find_recording(recordings: Path, filename: str) -> Path:
    hits = sorted(recordings.rglob(filename))
    if not hits:
        raise InputError(recordings, f"bundled recording {filename} not found")
    return hits[0]


def build_bundled_gestures(recordings: str | os.PathLike[str] | None = None,
                           out: str | os.PathLike[str] | None = None, *,
                           sources: tuple[BundledSource, ...] = BUNDLED,
                           created: str = "bundled") -> list[GestureInfo]:
    """Learn every `BUNDLED` gesture from its recording (default capture and fit settings).

    `recordings` defaults to `assets/recordings`, `out` to `assets/gestures`; each gesture
    is written as a new version (so rebuild into an empty folder to replace the shipped set).
    """
    from zeno_session.capture import CaptureSettings, angles_from_source
    from zeno_session.dmp import DMP, FitParams
    from zeno_session.paths import assets_dir

    rec = Path(recordings) if recordings is not None else assets_dir() / "recordings"
    dest = Path(out) if out is not None else bundled_library_dir()
    settings = CaptureSettings()
    fit = FitParams()
    built = []
    for src in sources:
        path = _find_recording(rec, src.recording)
        sk, angles = angles_from_source(path, settings.format, side=settings.side,
                                        rate_hz=settings.rate_hz, smooth=settings.smooth,
                                        max_gap_s=settings.max_gap_s)
        arm = angles.arm(src.hand)
        arm = AngleTrajectory(arm.time_s, arm.columns, arm.values,
                              {"source": src.recording, "arm": src.hand})
        model = DMP.fit(arm, **fit.to_dict())
        provenance = {"kind": "recording", "recording": path.relative_to(rec).as_posix(),
                      "sha256": file_sha256(path), "dataset": src.dataset,
                      "license": src.license, "format": sk.meta.get("format")}
        built.append(save_gesture(src.name, arm, model, hand=src.hand, provenance=provenance,
                                  fit_params=dict(model.params), capture=settings.to_dict(),
                                  skeleton=sk, description=src.description, library=dest,
                                  created=created))
    return built
