"""Animation layered on live motion (paper section 2): gestures, idle, expressions, visemes.

- :mod:`~retarget.behaviours.gestures`: the gesture library (shipped ``.bap`` files, user files).
- :mod:`~retarget.behaviours.idle`: blinks and slight head motion when tracking is off.
- :mod:`~retarget.behaviours.expressions`: the six MPEG-4 expressions as low-level FAPs.
- :mod:`~retarget.behaviours.visemes`: visemes and mouth FAPs from speech audio.
- :mod:`~retarget.behaviours.mixer`: the layering: live > gesture > idle; the face adds up.
"""

from __future__ import annotations

from retarget.behaviours.audio import Audio, AudioError, AudioFormatError, audio_from_samples, read_wav
from retarget.behaviours.expressions import EXPRESSION_FAPS, expression_faps, parse_expression
from retarget.behaviours.gestures import Gesture, GestureError, builtin_gestures, load_gesture
from retarget.behaviours.idle import IdleBehaviour, IdleSettings
from retarget.behaviours.mixer import PARTS, BehaviourMixer
from retarget.behaviours.visemes import (
    MOUTH_FAP_IDS,
    MOUTH_SHAPES,
    VisemeSettings,
    VisemeTrack,
    visemes_from_audio,
    visemes_from_samples,
    visemes_from_wav,
)

__all__ = [
    "EXPRESSION_FAPS",
    "MOUTH_FAP_IDS",
    "MOUTH_SHAPES",
    "PARTS",
    "Audio",
    "AudioError",
    "AudioFormatError",
    "BehaviourMixer",
    "Gesture",
    "GestureError",
    "IdleBehaviour",
    "IdleSettings",
    "VisemeSettings",
    "VisemeTrack",
    "audio_from_samples",
    "builtin_gestures",
    "expression_faps",
    "load_gesture",
    "parse_expression",
    "read_wav",
    "visemes_from_audio",
    "visemes_from_samples",
    "visemes_from_wav",
]
