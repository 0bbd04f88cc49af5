"""All tracker settings in one frozen record, loadable from a TOML file.

A TOML file holds one table per section; every key is optional and unknown keys are errors::

    [skin]
    mode = "fixed"
    cr_min = 135

    [head_motion]
    pullback = 0.95
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tracking.exceptions import ConfigError
from tracking.face_detector import FaceConfig
from tracking.features import FeatureConfig
from tracking.head_motion import HeadMotionConfig
from tracking.initialisation import InitConfig
from tracking.scene_motion import MotionModelConfig
from tracking.skin import SkinConfig
from tracking.skin_model import SkinModelConfig
from tracking.targets import MotionConfig

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["BlobConfig", "TrackerConfig"]


@dataclass(frozen=True)
class BlobConfig:
    """Blob recognition on the sub-sampled image.

    Attributes:
        small_long_side_px: the frame is sub-sampled by an integer factor so that its longer side
            is about this long [small px].
        min_area_frac: blobs smaller than this fraction of the frame area are ignored [-].
    """

    small_long_side_px: int = 160
    min_area_frac: float = 0.0005

    def __post_init__(self) -> None:
        if self.small_long_side_px < 16:
            raise ConfigError(f"blobs.small_long_side_px must be >= 16, got {self.small_long_side_px}")
        if not 0 <= self.min_area_frac < 1:
            raise ConfigError(f"blobs.min_area_frac must be in [0, 1), got {self.min_area_frac}")


@dataclass(frozen=True)
class TrackerConfig:
    """Every setting of :class:`tracking.Tracker`.

    By default the person is found by their face and their skin is learned from it
    (``skin.mode = "auto"``); ``skin.mode = "fixed"`` is the paper's fixed cloud and colour-only
    initialisation. The nick comes from the features' foreshortening (:mod:`tracking.head_motion`),
    which suits the paper's camera 30 degrees above the face. ``head_motion.nick_cue =
    "relative_motion"`` is the paper's equation 1 for it, the better cue for a frontal camera;
    ``HeadMotionConfig().for_camera(tilt_deg)`` picks one from the camera's tilt.

    Attributes:
        skin: the skin mode and the fixed U,V thresholds.
        blobs: sub-sampling and blob size.
        init: automatic initialisation rules.
        motion: prediction, loss and hand-point rules.
        features: facial corner detection and LK tracking.
        head_motion: turn/nick scale factors, nick cue and drift pull-back.
        face: the face detector and when it runs (adaptive and auto modes).
        skin_model: how the skin colour is learned from the face (adaptive and auto modes).
        scene_motion: the running background that tells moving hands from static skin colours.
    """

    skin: SkinConfig = field(default_factory=SkinConfig)
    blobs: BlobConfig = field(default_factory=BlobConfig)
    init: InitConfig = field(default_factory=InitConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    features: FeatureConfig = field(default_factory=FeatureConfig)
    head_motion: HeadMotionConfig = field(default_factory=HeadMotionConfig)
    face: FaceConfig = field(default_factory=FaceConfig)
    skin_model: SkinModelConfig = field(default_factory=SkinModelConfig)
    scene_motion: MotionModelConfig = field(default_factory=MotionModelConfig)

    @classmethod
    def paper(cls) -> TrackerConfig:
        """The paper's mode: the fixed U,V cloud and colour-only initialisation (no face detector)."""
        return cls(skin=SkinConfig(mode="fixed"))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> TrackerConfig:
        """Build from nested mappings (e.g. a parsed TOML document)."""
        sections = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - set(sections))
        if unknown:
            raise ConfigError(f"unknown tracker config sections {unknown}; valid: {sorted(sections)}")
        kwargs: dict[str, Any] = {}
        for name, value in values.items():
            default = cls.__dataclass_fields__[name].default_factory  # type: ignore[misc]
            if not isinstance(value, Mapping):
                raise ConfigError(f"[{name}] must be a table of settings, got {value!r}")
            kwargs[name] = _section(default, name, value)  # type: ignore[arg-type]
        return cls(**kwargs)

    @classmethod
    def from_toml(cls, path: str | Path) -> TrackerConfig:
        """Load from a TOML file (see the module docstring for the layout)."""
        path = Path(path)
        try:
            with path.open("rb") as fh:
                data = tomllib.load(fh)
        except OSError as err:
            raise ConfigError(f"{path}: cannot read tracker config: {err}") from err
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"{path}: not valid TOML: {err}") from err
        try:
            return cls.from_mapping(data)
        except ConfigError as err:
            raise ConfigError(f"{path}: {err}") from err


def _section(section_cls: type, name: str, values: Mapping[str, Any]) -> Any:
    known = {f.name for f in dataclasses.fields(section_cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f"unknown [{name}] settings {unknown}; valid keys: {sorted(known)}")
    try:
        return section_cls(**dict(values))
    except TypeError as err:
        raise ConfigError(f"[{name}]: {err}") from err
