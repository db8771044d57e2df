"""The BlazePose model for MediaPipe's PoseLandmarker: the shipped `.task` bundle and its builder.

Why a shipped file: no mediapipe 1.x wheel (nor any PyPI package) contains a pose model and the
machine may have no network, so `assets/models/pose_landmarker_full.task` is part of the repo,
checked against its SHA-256 whenever it is loaded. It was built once by
`scripts/build_pose_model.py` from the two `.tflite` files of the mediapipe 0.10.21 wheel (the
BlazePose GHUM 3D *full* models, Apache-2.0, see NOTICE): a `.task` is a zip holding
`pose_detector.tflite` and `pose_landmarks_detector.tflite`; the landmark model lacks the
TFLite metadata the Tasks graph needs (input normalisation), so `add_landmark_metadata` adds it
with the pure-Python flatbuffer schemas mediapipe ships. A user's own official
`pose_landmarker_*.task` (lite, heavy) is accepted as is.
"""

from __future__ import annotations

import hashlib
import io
import os
import zipfile
from pathlib import Path

from zeno_session.errors import InputError

MODEL_NAME = "pose_landmarker_full.task"
#: SHA-256 of assets/models/pose_landmarker_full.task (checked at every load)
MODEL_SHA256 = "fc859ac42e590294f0bdd9c695c949c4f83890a003ac0882116cb6ffed51af64"
#: the release whose wheel holds the source `.tflite` files (any platform: same files)
SOURCE_RELEASE = "mediapipe==0.10.21"
DETECTOR_MEMBER = "pose_detector.tflite"
LANDMARKS_MEMBER = "pose_landmarks_detector.tflite"
# Paths of the BlazePose GHUM 3D models inside the mediapipe 0.10.21 wheel, and their SHA-256.
DETECTOR_FILE = "mediapipe/modules/pose_detection/pose_detection.tflite"
LANDMARKS_FILE = "mediapipe/modules/pose_landmark/pose_landmark_full.tflite"
DETECTOR_SHA256 = "9ba9dd3d42efaaba86b4ff0122b06f29c4122e756b329d89dca1e297fd8f866c"
LANDMARKS_SHA256 = "e9a5c5cb17f736fafd4c2ec1da3b3d331d6edbe8a0d32395855aeb2cdfd64b9f"
#: `weights_digest` of that landmark model: the shipped one, metadata stripped, must match it
LANDMARKS_WEIGHTS_SHA256 = "35364657bf5f32e069ab5f4ec7fb9260c28a4a91e5433c4f5d30b08836c1703b"
_METADATA_NAME = b"TFLITE_METADATA"
_FIXED_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # reproducible bundle bytes
# The 5 outputs of pose_landmark_full.tflite, in tensor order (39 landmarks = 33 + 6 auxiliary).
_LANDMARK_OUTPUTS = (
    ("landmarks", "39 x (x, y, z, visibility, presence) in 256x256 input pixels"),
    ("pose_flag", "probability that a pose is present in the region of interest"),
    ("segmentation", "256x256 person segmentation logits"),
    ("heatmap", "64x64x39 landmark heatmaps used to refine the landmarks"),
    ("world_landmarks", "39 x (x, y, z) in metres, origin at the hip midpoint"),
)


def shipped_model_path() -> Path:
    """`assets/models/pose_landmarker_full.task` ($ZENO_ASSETS or the repo's assets folder)."""
    from zeno_session.paths import assets_dir

    return assets_dir() / "models" / MODEL_NAME


def sha256(data: bytes) -> str:
    """Hex SHA-256 of `data`."""
    return hashlib.sha256(data).hexdigest()


def load_model(model_path: str | os.PathLike[str] | None = None) -> bytes:
    """Model bytes for the landmarker: a user's `.task` (checked as a bundle), else the shipped one
    (checked against MODEL_SHA256). Raises InputError naming the file when either check fails."""
    if model_path is not None:
        return _read_task(Path(model_path))
    path = shipped_model_path()
    if not path.is_file():
        raise InputError(path, "the shipped pose model is missing (set ZENO_ASSETS to the "
                         "project's assets/ folder, or pass a pose_landmarker .task file)")
    data = path.read_bytes()
    got = sha256(data)
    if got != MODEL_SHA256:
        raise InputError(path, f"SHA-256 {got[:16]}… does not match the shipped pose model's "
                         f"{MODEL_SHA256[:16]}… (file changed or damaged; restore it with "
                         "git or rebuild it with scripts/build_pose_model.py)")
    return data


def describe(model_path: str | os.PathLike[str] | None) -> str:
    """How session metadata names the model: the user's file, or the shipped one by name + hash."""
    if model_path is not None:
        return str(model_path)
    return f"assets/models/{MODEL_NAME} (sha256 {MODEL_SHA256})"


def _read_task(path: Path) -> bytes:
    if not path.is_file():
        raise InputError(path, "model file not found" if not path.exists() else "not a file")
    data = path.read_bytes()
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            names = set(zf.namelist())
    except zipfile.BadZipFile:
        raise InputError(path, "not a MediaPipe .task model bundle (not a zip file)") from None
    missing = {DETECTOR_MEMBER, LANDMARKS_MEMBER} - names
    if missing:
        raise InputError(path, "not a pose landmarker .task bundle (missing "
                         + ", ".join(sorted(missing)) + ")")
    return data


# --- the builder (scripts/build_pose_model.py; tests) ----------------------------------------

def read_wheel_models(wheel: str | os.PathLike[str]) -> tuple[bytes, bytes]:
    """(detector, landmark) `.tflite` bytes from a mediapipe 0.10.21 wheel, hashes checked."""
    path = Path(wheel)
    try:
        with zipfile.ZipFile(path) as zf:
            detector, landmarks = zf.read(DETECTOR_FILE), zf.read(LANDMARKS_FILE)
    except (OSError, zipfile.BadZipFile, KeyError) as exc:
        raise InputError(path, f"not a mediapipe wheel with the BlazePose models ({exc})") from None
    for name, data, want in ((DETECTOR_FILE, detector, DETECTOR_SHA256),
                             (LANDMARKS_FILE, landmarks, LANDMARKS_SHA256)):
        if sha256(data) != want:
            raise InputError(path, f"{name} has SHA-256 {sha256(data)[:16]}…, not the "
                             f"{SOURCE_RELEASE} file's {want[:16]}…")
    return detector, landmarks


def _landmark_metadata() -> bytes:
    """TFLite `ModelMetadata` for the landmark model: an RGB image normalised to [0, 1]."""
    import flatbuffers
    from mediapipe.tasks.metadata import metadata_schema_py_generated as md

    norm = md.NormalizationOptionsT()
    norm.mean, norm.std = [0.0], [255.0]  # pixel / 255: the legacy graph's float range {0, 1}
    unit = md.ProcessUnitT()
    unit.optionsType, unit.options = md.ProcessUnitOptions.NormalizationOptions, norm
    image = md.ImagePropertiesT()
    image.colorSpace = md.ColorSpaceType.RGB
    stats = md.StatsT()
    stats.min, stats.max = [0.0], [1.0]
    tin = md.TensorMetadataT()
    tin.name, tin.description = "image", "256x256 RGB crop of the person, values in [0, 1]"
    tin.content = md.ContentT()
    tin.content.contentPropertiesType = md.ContentProperties.ImageProperties
    tin.content.contentProperties = image
    tin.processUnits, tin.stats = [unit], stats
    outs = []
    for name, text in _LANDMARK_OUTPUTS:
        t = md.TensorMetadataT()
        t.name, t.description = name, text
        t.content = md.ContentT()
        t.content.contentPropertiesType = md.ContentProperties.FeatureProperties
        t.content.contentProperties = md.FeaturePropertiesT()
        t.stats = md.StatsT()
        outs.append(t)
    sub = md.SubGraphMetadataT()
    sub.inputTensorMetadata, sub.outputTensorMetadata = [tin], outs
    meta = md.ModelMetadataT()
    meta.name = "BlazePose GHUM 3D pose landmarks (full)"
    meta.description = ("MediaPipe Pose landmark model from the mediapipe wheel; metadata added "
                        "by zeno_session for the Tasks PoseLandmarker")
    meta.author = "Google LLC (MediaPipe)"
    meta.license = "Apache License 2.0"
    meta.minParserVersion = "1.0.0"
    meta.subgraphMetadata = [sub]
    b = flatbuffers.Builder(0)
    b.Finish(meta.Pack(b), file_identifier=b"M001")
    return bytes(b.Output())


def _repack(model: bytes, keep_ours: bool) -> bytes:
    """The `.tflite` flatbuffer with our TFLITE_METADATA entry added (or, if not keep_ours,
    removed together with the buffer it points to, which is the last one)."""
    import flatbuffers
    import numpy as np
    from mediapipe.tasks.metadata import schema_py_generated as sf

    m = sf.ModelT.InitFromObj(sf.Model.GetRootAsModel(model, 0))
    ours = [e for e in (m.metadata or []) if e.name == _METADATA_NAME]
    m.metadata = [e for e in (m.metadata or []) if e.name != _METADATA_NAME]
    if keep_ours:
        buf = sf.BufferT()
        buf.data = np.frombuffer(_landmark_metadata(), dtype=np.uint8)
        entry = sf.MetadataT()
        entry.name = _METADATA_NAME
        entry.buffer = len(m.buffers)
        m.buffers.append(buf)
        m.metadata.append(entry)
    else:
        for e in ours:
            if e.buffer != len(m.buffers) - 1:
                raise ValueError("TFLITE_METADATA does not use the last buffer: not ours")
            m.buffers.pop()
        m.metadata = m.metadata or None
    b = flatbuffers.Builder(len(model) + 65536)
    b.Finish(m.Pack(b), file_identifier=b"TFL3")
    return bytes(b.Output())


def add_landmark_metadata(model: bytes) -> bytes:
    """Return the `.tflite` flatbuffer `model` with our TFLITE_METADATA entry set (replaced)."""
    return _repack(model, keep_ours=True)


def strip_landmark_metadata(model: bytes) -> bytes:
    """Undo `add_landmark_metadata` (used to check the shipped bundle against its source)."""
    return _repack(model, keep_ours=False)


def weights_digest(model: bytes) -> str:
    """SHA-256 over the `.tflite` model's buffers (weights and constants) in order: equal for
    two files that differ only in flatbuffer layout."""
    from mediapipe.tasks.metadata import schema_py_generated as sf

    m = sf.Model.GetRootAsModel(model, 0)
    h = hashlib.sha256()
    for i in range(m.BuffersLength()):
        buf = m.Buffers(i)
        h.update(buf.DataAsNumpy().tobytes() if buf.DataLength() else b"")
        h.update(b"|")
    return h.hexdigest()


def build_bundle(detector: bytes, landmarks: bytes) -> bytes:
    """The `pose_landmarker_full.task` zip from the two source `.tflite` files (reproducible)."""
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as zf:
        for name, data in ((DETECTOR_MEMBER, detector),
                           (LANDMARKS_MEMBER, add_landmark_metadata(landmarks))):
            zf.writestr(zipfile.ZipInfo(name, date_time=_FIXED_ZIP_TIME), data)
    return out.getvalue()
