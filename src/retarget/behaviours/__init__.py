"""Animation layered on live motion (paper section 2): gestures, idle, expressions, visemes.

- :mod:`~retarget.behaviours.gestures`: the gesture library (shipped ``.bap`` files, user files).
- :mod:`~retarget.behaviours.idle`: blinks and slight head motion when tracking is off.
- :mod:`~retarget.behaviours.expressions`: the six MPEG-4 expressions as low-level FAPs.
- :mod:`~retarget.behaviours.visemes`: visemes and mouth FAPs from speech audio.
- :mod:`~retarget.behaviours.microphone` and :mod:`~retarget.behaviours.live_visemes`: live
  speech from a microphone (through ffmpeg), visemes frame by frame as it arrives.
- :mod:`~retarget.behaviours.mixer`: the layering: live > gesture > idle; the face adds up.
"""

from __future__ import annotations

from retarget.behaviours.audio import Audio, AudioError, AudioFormatError, audio_from_samples, read_wav
from retarget.behaviours.expressions import EXPRESSION_FAPS, expression_faps, parse_expression
from retarget.behaviours.gestures import Gesture, GestureError, builtin_gestures, load_gesture
from retarget.behaviours.idle import IdleBehaviour, IdleSettings
from retarget.behaviours.live_visemes import LiveViseme, LiveVisemes, MicrophoneVisemes, replay_live
from retarget.behaviours.microphone import Microphone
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
    "LiveViseme",
    "LiveVisemes",
    "Microphone",
    "MicrophoneVisemes",
    "VisemeSettings",
    "VisemeTrack",
    "audio_from_samples",
    "builtin_gestures",
    "expression_faps",
    "load_gesture",
    "parse_expression",
    "read_wav",
    "replay_live",
    "visemes_from_audio",
    "visemes_from_samples",
    "visemes_from_wav",
]
