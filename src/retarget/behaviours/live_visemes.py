"""Visemes of live speech, frame by frame as it arrives (from a microphone, say).

:class:`LiveVisemes` computes, once per video frame, the viseme (FAP 1) and mouth FAPs of
"now minus ``delay_s``" with the analysis of :mod:`retarget.behaviours.visemes`, incrementally:

- the acoustic features of :func:`retarget.behaviours.audio.analyse` are measured only for the
  10 ms analysis frames that are new since the last call, at the same absolute times as the
  offline analysis of the whole stream (:func:`~retarget.behaviours.audio.analyse_at`), and kept
  for ``window_s``;
- the noise floor is a running estimate, the lowest 50 ms level seen, rising at most
  :data:`FLOOR_RISE_DB_PER_S` (so a window inside a long vowel is not taken for the floor);
- voice activity and the viseme rules run over the kept features, and the label of the video
  frame's span is pooled as offline; FAP 1 ramps over ``transition_s`` as offline, the
  loudness scale is relative to the 90th percentile of the speech heard so far, and every
  mouth FAP moves at most its full range per ``transition_s`` (the mouth never jumps).

:class:`MicrophoneVisemes` joins a capture and the analysis for a live run loop:
:meth:`MicrophoneVisemes.frame_now` once per video frame.
"""

from __future__ import annotations

import collections
import logging
import math
from typing import Literal, NamedTuple

import numpy as np
import numpy.typing as npt

from retarget.behaviours.audio import (
    HOP_S,
    LPC_RATE_HZ,
    PITCH_WINDOW_S,
    SILENCE_DB,
    AcousticFrames,
    Audio,
    AudioError,
    analyse_at,
    levels_at,
    voice_activity,
)
from retarget.behaviours.microphone import Microphone
from retarget.behaviours.visemes import (
    COLUMN_FAPS,
    LOUDNESS_MAX,
    MOUTH_SHAPES,
    MouthRamp,
    VisemeSettings,
    check_fps,
    label_frames,
    loudness_scale,
    mouth_faps,
    pool_labels,
)
from retarget.fba.tables import NUM_FAPS

logger = logging.getLogger(__name__)

FLOOR_RISE_DB_PER_S = 1.0
"""Fastest rise of the running noise floor [dB/s] (it falls at once to a quieter level)."""
REFERENCE_MEMORY_S = 30.0
"""The loudness reference is the 90th percentile of the speech frames of this long [s]."""
REFERENCE_MIN_S = 0.2
"""Speech heard before the running loudness reference replaces threshold + 20 dB [s]."""
_EDGE_MARGIN_S = 0.01  # audio after the last analysis window: clear of the chunk's resampling edge [s]
_PREROLL_S = 0.05  # audio before the first analysis window of a chunk, for the same [s]
_REACH_S = PITCH_WINDOW_S / 2 + _EDGE_MARGIN_S  # audio needed after an analysis frame's time [s]


def _full_range() -> npt.NDArray[np.float64]:
    """(68,) the largest magnitude of each mouth FAP over the viseme shapes, at full loudness [FAPU]."""
    out = np.zeros(NUM_FAPS)
    for column, ids in enumerate(COLUMN_FAPS):
        out[[i - 1 for i in ids]] = np.abs(MOUTH_SHAPES[:, column]).max() * LOUDNESS_MAX
    return out


_FULL_RANGE = _full_range()

Status = Literal["waiting", "silence", "speech", "ended"]
"""What a :class:`LiveViseme` shows."""


class LiveViseme(NamedTuple):
    """The mouth of one video frame, from live audio.

    Attributes:
        status: ``waiting`` (not enough audio yet: neutral), ``silence``, ``speech``, or
            ``ended`` (the audio stopped: relaxing to neutral).
        time_s: stream time the frame shows (the audio's end minus the delay) [s].
        viseme: (4,) FAP 1: viseme_select1, viseme_select2, viseme_blend (0-63), viseme_def.
        faps: (68,) mouth FAPs indexed by id - 1 [FAPU]; column 0 is 0.
        mask: (68,) True for FAP 1 and the mouth FAPs.
    """

    status: Status
    time_s: float
    viseme: npt.NDArray[np.int64]
    faps: npt.NDArray[np.float64]
    mask: npt.NDArray[np.bool_]


_FIELDS = {
    "energy_db": (),
    "zcr": (),
    "centroid_hz": (),
    "band_db": (5,),
    "voicing": (),
    "f0_hz": (),
    "formants_hz": (4,),
}
"""The per-frame fields of :class:`~retarget.behaviours.audio.AcousticFrames` and their trailing shapes."""


class LiveVisemes:
    """Visemes and mouth FAPs of live audio, one video frame per :meth:`update`.

    Args:
        fps: video frame rate [frames/s]; :meth:`update` is called once per frame.
        window_s: audio given to each update, the context of the viseme rules [s].
        delay_s: the frame shown lags the audio's end by this [s]: its span and the analysis
            windows need audio after it; default 0.5 / fps + 40 ms (60 ms at 25 fps).
        settings: analysis options (those of the offline path).
        floor_db: a known noise floor to start from [dBFS]; default: the first window's.

    Raises:
        AudioError: a bad frame rate, delay or window.
    """

    def __init__(
        self,
        fps: float,
        *,
        window_s: float = 0.4,
        delay_s: float | None = None,
        settings: VisemeSettings | None = None,
        floor_db: float | None = None,
    ) -> None:
        self.fps = check_fps(fps)
        self.settings = settings or VisemeSettings()
        min_delay = 0.5 / self.fps + _REACH_S
        delay = min_delay + HOP_S if delay_s is None else float(delay_s)
        if not (math.isfinite(delay) and min_delay <= delay <= 1.0):
            raise AudioError(
                f"delay_s must be in [{min_delay:.3f}, 1] s at {self.fps:g} fps, got {delay_s!r}"
            )
        self.delay_s = delay
        min_window = delay + 0.5 / self.fps + 0.1
        if not (isinstance(window_s, (int, float)) and math.isfinite(window_s) and window_s >= min_window):
            raise AudioError(
                f"window_s must be at least {min_window:.3f} s (delay + 100 ms), got {window_s!r}"
            )
        self.window_s = float(window_s)
        self._initial_floor = None if floor_db is None else float(floor_db)
        ramp = MouthRamp.frames(self.fps, self.settings.transition_s)
        self._step_limit = _FULL_RANGE * self.settings.intensity / ramp
        self.reset()

    def reset(self) -> None:
        """Forget the audio heard (a new stream)."""
        self._rate: float | None = None
        self._last_end = -1  # stream sample at the end of the last window analysed
        self._last: tuple[Status, float, int, float] | None = None  # and what it showed
        self._next_j = 0  # first analysis frame (absolute index, time j * HOP_S) not yet measured
        self._forget_features()
        self._floor_db = self._initial_floor
        self._floor_j = 0
        self._speech_db: collections.deque[float] = collections.deque(
            maxlen=round(REFERENCE_MEMORY_S / HOP_S)
        )
        self._counted_j = -1  # analysis frames up to here are in _speech_db (those of speech)
        self._mouth = MouthRamp(self.fps, self.settings.transition_s)
        self._threshold_db = self.settings.silence_dbfs  # that of voice_activity, from a known floor
        if self._floor_db is not None:
            self._threshold_db = max(self._floor_db + self.settings.vad_margin_db, self._threshold_db)
        self._reference_db: float | None = None  # the loud speech level, once enough is heard
        self._faps = np.zeros(NUM_FAPS)
        self._mask = mouth_faps(np.zeros((1, 4), dtype=np.int64), np.zeros(1), 1.0)[1][0]

    def _forget_features(self) -> None:
        self._feats = {name: np.zeros((0, *tail)) for name, tail in _FIELDS.items()}
        self._frame_j = np.zeros(0, dtype=np.int64)

    @property
    def features(self) -> AcousticFrames:
        """The analysis frames kept (the last ``window_s``), ``times_s`` in stream time [s].

        They equal :func:`~retarget.behaviours.audio.analyse` of the whole stream at those
        frames, up to the resampling of a chunk instead of the whole stream (1e-4 of full
        scale), to which only the LPC formants are sensitive.
        """
        return AcousticFrames(
            times_s=(self._frame_j * HOP_S).astype(np.float64),
            sample_rate=self._rate or math.nan,
            **{name: values.copy() for name, values in self._feats.items()},
        )

    @property
    def noise_floor_db(self) -> float:
        """Running noise floor [dBFS] (NaN before any audio)."""
        return math.nan if self._floor_db is None else self._floor_db

    @property
    def threshold_db(self) -> float:
        """Speech threshold [dBFS]: noise floor + vad_margin_db, at least silence_dbfs."""
        return self._threshold_db

    def update(self, window: Audio, end_s: float) -> LiveViseme:
        """The mouth at ``end_s - delay_s``.

        Args:
            window: the last audio received: ``window_s`` long once the stream is (shorter at
                its start).
            end_s: stream time of the window's end [s]; the window starts at
                ``end_s - window.duration_s``.

        Raises:
            AudioError: the window would start before the stream (``end_s`` too small).
        """
        rate = window.sample_rate
        if self._rate is not None and rate != self._rate:
            logger.info("live visemes: sample rate changed %g -> %g Hz, starting afresh", self._rate, rate)
            self.reset()
        self._rate = rate
        end = round(end_s * rate)
        start = end - window.samples.size
        if start < 0:
            raise AudioError(
                f"a live audio window of {window.duration_s:.3f} s cannot end at {end_s:.3f} s of the stream"
            )
        if end == self._last_end and self._last is not None:  # no new audio: the same frame, one step on
            return self._step(*self._last)
        self._last_end = end
        self._measure(window.samples, start, end, rate)
        target_s = end / rate - self.delay_s
        keep = self._frame_j >= math.ceil(start / rate / HOP_S - 1e-9)
        if target_s < 0 or keep.sum() < 2:
            return self._step("waiting", target_s, 0, SILENCE_DB)
        offset_s = start / rate
        feats = AcousticFrames(
            times_s=(self._frame_j[keep] * HOP_S - offset_s).astype(np.float64),
            sample_rate=rate,
            **{name: values[keep] for name, values in self._feats.items()},
        )
        speech, active = self._voice_activity(feats)
        labels = label_frames(feats, window, speech, active)
        t_rel = np.array([target_s - offset_s])
        current = int(pool_labels(labels, feats.times_s, t_rel, self.fps)[0])
        energy = float(levels_at(window, t_rel, max(1.0 / self.fps, 0.025))[0])
        frame_j = self._frame_j[keep]
        counted = (frame_j > self._counted_j) & (feats.times_s <= t_rel[0]) & speech
        if counted.any():
            self._speech_db.extend(feats.energy_db[counted].tolist())
            if len(self._speech_db) * HOP_S >= REFERENCE_MIN_S:
                self._reference_db = float(np.percentile(np.fromiter(self._speech_db, float), 90))
        self._counted_j = max(self._counted_j, int(frame_j[feats.times_s <= t_rel[0]].max(initial=-1)))
        shown: tuple[Status, float, int, float] = (
            "speech" if current else "silence",
            target_s,
            current,
            energy,
        )
        self._last = shown
        return self._step(*shown)

    def silence(self, time_s: float = math.nan, *, status: Status = "ended") -> LiveViseme:
        """One frame without audio (none yet, or the stream ended): the mouth relaxes to neutral."""
        return self._step(status, time_s, 0, SILENCE_DB)

    def _measure(self, x: npt.NDArray[np.float64], start: int, end: int, rate: float) -> None:
        """Measure the analysis frames the window covers that are not yet measured.

        The chunk analysed starts on a sample that is also a whole sample at the LPC rate, so
        that its resampled signal lines up with that of the whole stream (the offline analysis).
        """
        step = 1
        if rate > LPC_RATE_HZ and float(rate).is_integer():
            step = int(rate) // math.gcd(int(rate), int(LPC_RATE_HZ))
        aligned = -(-start // step) * step
        lowest = 0 if aligned == 0 else math.ceil((aligned / rate + _PREROLL_S) / HOP_S - 1e-9)
        first = max(self._next_j, lowest)
        last = math.floor((end / rate - _REACH_S) / HOP_S + 1e-9)
        if first > self._next_j and self._frame_j.size:
            logger.debug("live visemes: %d analysis frames missed (late update)", first - self._next_j)
            self._forget_features()
        if last < first:
            return
        chunk = max(aligned, math.floor((first * HOP_S - _PREROLL_S) * rate / step) * step)
        times = (np.arange(first, last + 1) * HOP_S).astype(np.float64)
        measured = analyse_at(x[chunk - start :], rate, times, first_sample=chunk)
        keep_n = math.ceil(self.window_s / HOP_S) + 1
        for name in _FIELDS:
            self._feats[name] = np.concatenate([self._feats[name], getattr(measured, name)])[-keep_n:]
        self._frame_j = np.concatenate([self._frame_j, np.arange(first, last + 1)])[-keep_n:]
        self._next_j = last + 1

    def _voice_activity(self, feats: AcousticFrames):  # noqa: ANN202
        """Speech and active flags of ``feats``, against the running noise floor (updated)."""
        j = int(self._frame_j[-1])
        floor_db = None
        if self._floor_db is not None:
            floor_db = self._floor_db + FLOOR_RISE_DB_PER_S * (j - self._floor_j) * HOP_S
        vad = voice_activity(
            feats,
            margin_db=self.settings.vad_margin_db,
            silence_dbfs=self.settings.silence_dbfs,
            floor_db=floor_db,
        )
        self._floor_db, self._floor_j, self._threshold_db = vad.floor_db, j, vad.threshold_db
        return vad.speech, vad.active

    def _step(self, status: Status, time_s: float, current: int, energy_db: float) -> LiveViseme:
        """FAP 1, the loudness scale and the mouth FAPs of one more frame."""
        viseme = np.array(self._mouth.fap1(current), dtype=np.int64)
        threshold = self._threshold_db
        reference = threshold + 20.0 if self._reference_db is None else self._reference_db
        scale = self._mouth.release(float(loudness_scale(energy_db, threshold, reference)))
        intensity = self.settings.intensity
        faps, _ = mouth_faps(viseme[None], np.array([scale * intensity]), intensity)
        step = np.clip(faps[0] - self._faps, -self._step_limit, self._step_limit)
        self._faps = self._faps + step
        return LiveViseme(status, float(time_s), viseme, self._faps.copy(), self._mask.copy())


class MicrophoneVisemes:
    """Per video frame, the mouth for the audio a :class:`Microphone` has captured.

    Args:
        microphone: the capture (its owner closes it).
        fps: video frame rate [frames/s]; call :meth:`frame_now` once per frame.
        window_s: see :class:`LiveVisemes`.
        delay_s: see :class:`LiveVisemes`.
        settings: analysis options.
    """

    def __init__(
        self,
        microphone: Microphone,
        fps: float,
        *,
        window_s: float = 0.4,
        delay_s: float | None = None,
        settings: VisemeSettings | None = None,
    ) -> None:
        self.microphone = microphone
        self.live = LiveVisemes(fps, window_s=window_s, delay_s=delay_s, settings=settings)

    def frame_now(self) -> LiveViseme:
        """The mouth for the audio received so far (neutral until enough has arrived)."""
        mic = self.microphone
        if not mic.running:
            return self.live.silence(mic.time_s - self.live.delay_s)
        window, end_s = mic.snapshot(self.live.window_s)
        if window.samples.size == 0:
            return self.live.silence(end_s - self.live.delay_s, status="waiting")
        return self.live.update(window, end_s)

    def faps_now(self) -> npt.NDArray[np.float64]:
        """(68,) mouth FAPs of :meth:`frame_now` [FAPU] (FAP 1's codes are in its ``viseme``)."""
        return self.frame_now().faps


def replay_live(live: LiveVisemes, audio: Audio) -> list[LiveViseme]:
    """Feed a recording to ``live`` one video frame at a time, as the live run loop does.

    Update k sees the audio up to k / fps + delay, so that its frame shows k / fps (frame k of
    :func:`~retarget.behaviours.visemes.visemes_from_audio` on the same audio); past the end of the
    recording the window holds silence. For comparing the live path with the offline one.
    """
    rate, samples = audio.sample_rate, audio.samples
    width = round(live.window_s * rate)
    out = []
    for k in range(math.floor(audio.duration_s * live.fps + 1e-9)):
        end = round((k / live.fps + live.delay_s) * rate)
        window = np.zeros(min(end, width))
        have = samples[end - window.size : min(end, samples.size)]
        window[: have.size] = have
        out.append(live.update(Audio(window, rate), end / rate))
    return out
