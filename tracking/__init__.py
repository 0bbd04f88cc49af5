"""tracking: the vision front end (frames in, plain data out).

Sections 3 to 5 of Schreer et al., "Real-Time Avatar Animation Steered by Live Body Motion":
a face detector and this person's skin colour learned from their face (the paper's fixed U,V
skin-colour thresholds as the ``fixed`` mode), a running background that keeps static skin colours
from becoming hands, blob recognition on a sub-sampled image, region growing inside
bounding boxes, automatic initialisation, the hand-touching-face rule, the hand's own centre at the
end of a bare arm, Harris features tracked with a dissimilarity check, and head turn (equations 1
and 2) and nick (the features' foreshortening seen from a camera above; equation 1 for a frontal
camera, ``HeadMotionConfig().for_camera(tilt_deg)``) with a drift pull-back.

Typical use::

    from tracking import track_video, write_tracks_csv
    observations = track_video("clip.mp4")
    write_tracks_csv("tracks.csv", observations)

or frame by frame with :class:`Tracker` (``process(frame_bgr, timestamp_s) -> Observation``).
This package depends on OpenCV and numpy only; it never imports MuJoCo.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

# The names below are imported from their modules on first use (PEP 562), so that a light import,
# e.g. ``from tracking.observation import TargetState`` on the retargeting side, does not load
# OpenCV through this package's top level.
_EXPORTS = {
    "Blob": "tracking.blobs",
    "BlobConfig": "tracking.config",
    "BlobMap": "tracking.blobs",
    "Box": "tracking.box",
    "CameraSource": "tracking.sources",
    "ConfigError": "tracking.exceptions",
    "SideError": "tracking.exceptions",
    "draw_overlay": "tracking.overlay",
    "EMPTY_BOX": "tracking.box",
    "FaceConfig": "tracking.face_detector",
    "FaceDetection": "tracking.face_detector",
    "FaceDetector": "tracking.face_detector",
    "FaceFeatureTracker": "tracking.features",
    "FaceStatus": "tracking.observation",
    "FeatureConfig": "tracking.features",
    "FeatureStep": "tracking.features",
    "Frame": "tracking.sources",
    "FrameDebug": "tracking.tracker",
    "FrameError": "tracking.exceptions",
    "grow_region": "tracking.blobs",
    "HandObservation": "tracking.observation",
    "HeadMotion": "tracking.head_motion",
    "HeadMotionConfig": "tracking.head_motion",
    "HeadMotionEstimator": "tracking.head_motion",
    "HeadObservation": "tracking.observation",
    "ImageFolderSource": "tracking.sources",
    "InitConfig": "tracking.initialisation",
    "LearnedSkin": "tracking.skin_model",
    "MotionConfig": "tracking.targets",
    "MotionModelConfig": "tracking.scene_motion",
    "Observation": "tracking.observation",
    "open_source": "tracking.sources",
    "read_tracks_csv": "tracking.tracks_csv",
    "recognise_blobs": "tracking.blobs",
    "Region": "tracking.blobs",
    "skin_mask": "tracking.skin",
    "SKIN_MODES": "tracking.skin",
    "SkinConfig": "tracking.skin",
    "SkinModelConfig": "tracking.skin_model",
    "TargetState": "tracking.observation",
    "track_video": "tracking.track_video",
    "Tracker": "tracking.tracker",
    "TrackerConfig": "tracking.config",
    "TrackerStatus": "tracking.observation",
    "TrackingError": "tracking.exceptions",
    "TrackRow": "tracking.tracks_csv",
    "TRACKS_HEADER": "tracking.tracks_csv",
    "TracksFormatError": "tracking.exceptions",
    "VideoFileSource": "tracking.sources",
    "VideoSource": "tracking.sources",
    "VideoSourceError": "tracking.exceptions",
    "write_tracks_csv": "tracking.tracks_csv",
}

if TYPE_CHECKING:
    from tracking.blobs import Blob, BlobMap, Region, grow_region, recognise_blobs
    from tracking.box import EMPTY_BOX, Box
    from tracking.config import BlobConfig, TrackerConfig
    from tracking.exceptions import (
        ConfigError,
        FrameError,
        SideError,
        TrackingError,
        TracksFormatError,
        VideoSourceError,
    )
    from tracking.face_detector import FaceConfig, FaceDetection, FaceDetector
    from tracking.features import FaceFeatureTracker, FeatureConfig, FeatureStep
    from tracking.head_motion import HeadMotion, HeadMotionConfig, HeadMotionEstimator
    from tracking.initialisation import InitConfig
    from tracking.observation import (
        FaceStatus,
        HandObservation,
        HeadObservation,
        Observation,
        TargetState,
        TrackerStatus,
    )
    from tracking.overlay import draw_overlay
    from tracking.scene_motion import MotionModelConfig
    from tracking.skin import SKIN_MODES, SkinConfig, skin_mask
    from tracking.skin_model import LearnedSkin, SkinModelConfig
    from tracking.sources import (
        CameraSource,
        Frame,
        ImageFolderSource,
        VideoFileSource,
        VideoSource,
        open_source,
    )
    from tracking.targets import MotionConfig
    from tracking.track_video import track_video
    from tracking.tracker import FrameDebug, Tracker
    from tracking.tracks_csv import TRACKS_HEADER, TrackRow, read_tracks_csv, write_tracks_csv


__all__ = [
    "EMPTY_BOX",
    "SKIN_MODES",
    "TRACKS_HEADER",
    "Blob",
    "BlobConfig",
    "BlobMap",
    "Box",
    "CameraSource",
    "ConfigError",
    "FaceConfig",
    "FaceDetection",
    "FaceDetector",
    "FaceFeatureTracker",
    "FaceStatus",
    "FeatureConfig",
    "FeatureStep",
    "Frame",
    "FrameDebug",
    "FrameError",
    "HandObservation",
    "HeadMotion",
    "HeadMotionConfig",
    "HeadMotionEstimator",
    "HeadObservation",
    "ImageFolderSource",
    "InitConfig",
    "LearnedSkin",
    "MotionConfig",
    "MotionModelConfig",
    "Observation",
    "Region",
    "SkinConfig",
    "SideError",
    "SkinModelConfig",
    "TargetState",
    "TrackRow",
    "Tracker",
    "TrackerConfig",
    "TrackerStatus",
    "TrackingError",
    "TracksFormatError",
    "VideoFileSource",
    "VideoSource",
    "VideoSourceError",
    "draw_overlay",
    "grow_region",
    "open_source",
    "read_tracks_csv",
    "recognise_blobs",
    "skin_mask",
    "track_video",
    "write_tracks_csv",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'tracking' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
