"""The BlazePose model for MediaPipe's PoseLandmarker, built offline from the installed package.

Why the Tasks API and not the legacy `mp.solutions.pose`: the Tasks `PoseLandmarker` is the
maintained API (the legacy one is gone from mediapipe >= 0.10.30), the same extractor code runs
on 0.10.21 and 1.2.x, and it takes an official `pose_landmarker_*.task` file as is, so a user's
own model drops in. No PyPI package ships a `.task` and the machine may have no network, so
`build_bundle()` assembles one from the two `.tflite` files inside the installed mediapipe
wheel (0.10.21 ships the *full* model only). A `.task` is a zip holding `pose_detector.tflite`
and `pose_landmarks_detector.tflite`; the landmark model lacks the TFLite metadata the Tasks
graph needs (input normalisation), so we add it here with the pure-Python flatbuffer schemas
that mediapipe itself ships (its metadata writer needs a native module that 1.2.x lacks).
"""

from __future__ import annotations

import functools
import hashlib
import io
import os
import zipfile
from pathlib import Path

from zeno_session.errors import InputError

DETECTOR_MEMBER = "pose_detector.tflite"
LANDMARKS_MEMBER = "pose_landmarks_detector.tflite"
# Paths inside the mediapipe 0.10.x package (the BlazePose GHUM 3D models, Apache-2.0).
DETECTOR_FILE = "modules/pose_detection/pose_detection.tflite"
LANDMARKS_FILE = "modules/pose_landmark/pose_landmark_full.tflite"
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


def package_model_dir() -> Path:
    """The installed mediapipe package folder that holds `modules/pose_*/*.tflite`."""
    import mediapipe

    return Path(mediapipe.__file__).resolve().parent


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


def add_landmark_metadata(model: bytes) -> bytes:
    """Return the `.tflite` flatbuffer `model` with our TFLITE_METADATA entry set (replaced)."""
    import flatbuffers
    import numpy as np
    from mediapipe.tasks.metadata import schema_py_generated as sf

    m = sf.ModelT.InitFromObj(sf.Model.GetRootAsModel(model, 0))
    buf = sf.BufferT()
    buf.data = np.frombuffer(_landmark_metadata(), dtype=np.uint8)
    m.metadata = [e for e in (m.metadata or []) if e.name != _METADATA_NAME]
    entry = sf.MetadataT()
    entry.name = _METADATA_NAME
    entry.buffer = len(m.buffers)
    m.buffers.append(buf)
    m.metadata.append(entry)
    b = flatbuffers.Builder(len(model) + 65536)
    b.Finish(m.Pack(b), file_identifier=b"TFL3")
    return bytes(b.Output())


@functools.lru_cache(maxsize=1)
def build_bundle() -> bytes:
    """The `pose_landmarker_full.task` zip, built in memory from the installed package's models."""
    base = package_model_dir()
    try:
        detector = (base / DETECTOR_FILE).read_bytes()
        landmarks = (base / LANDMARKS_FILE).read_bytes()
    except FileNotFoundError as exc:
        raise RuntimeError(
            f"the installed mediapipe has no bundled pose model ({exc.filename}); install "
            "mediapipe==0.10.21 or pass an official pose_landmarker .task file as model_path"
        ) from None
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as zf:
        for name, data in ((DETECTOR_MEMBER, detector),
                           (LANDMARKS_MEMBER, add_landmark_metadata(landmarks))):
            zf.writestr(zipfile.ZipInfo(name, date_time=_FIXED_ZIP_TIME), data)
    return out.getvalue()


def write_bundle(path: str | os.PathLike[str]) -> str:
    """Write the built bundle to `path` atomically (for inspection or other tools); its sha256."""
    from zeno_session.atomic import atomic_write_bytes

    data = build_bundle()
    atomic_write_bytes(path, data)
    return hashlib.sha256(data).hexdigest()


def load_model(model_path: str | os.PathLike[str] | None = None) -> bytes:
    """Model bytes for the landmarker: a user's `.task` file (checked), else the built bundle."""
    if model_path is None:
        return build_bundle()
    path = Path(model_path)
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
