"""Visemes (FAP 1) and mouth FAPs from speech audio, one per video frame.

Method: rule-based acoustic-phonetic classification of short-time features (no trained model).
:func:`retarget.behaviours.audio.analyse` measures every 10 ms the RMS energy, zero-crossing
rate, spectral centroid and band levels, autocorrelation voicing/F0 and LPC formants F1-F3; then

1. **Voice activity** (:func:`~retarget.behaviours.audio.voice_activity`): frames above the
   noise floor + ``vad_margin_db``, in regions that hold voiced frames, so noise, clicks and
   hiss alone never move the mouth.
2. **Fricatives**: noisy frames (30 % of the energy above 2 kHz, or aperiodic with a high
   zero-crossing rate) without a voice bar (the 0-300 Hz band the strongest), and weak frames
   (:data:`WEAK_FRICATIVE_DB` below the loudest frame within 150 ms) unless voiced with a
   voice bar. Strong ones (mostly above 2 kHz, not weak) by the centroid:
   s z (7) above :data:`SIBILANT_S_HZ`, tS dZ S (6) below; weak ones T D (3): f v and T D have
   the same diffuse spectrum and differ only in formant transitions, so the class of the
   frequent English function words ("the", "this", "that") is used.
3. **Closures**: a dip of :data:`CLOSURE_DROP_DB` below the preceding 100 ms, at most 200 ms
   long and free of frication, ended by a burst (a rise of :data:`BURST_RISE_DB` within 30 ms).
   The burst's centroid above 500 Hz gives the place (after Stevens & Blumstein's templates):
   above 3.5 kHz t d (4), 2-3.5 kHz k g (5); a low burst is placed by the F2 locus of the next
   sound, below :data:`LABIAL_F2_HZ` p b m (1), else t d (4). After silence, an abrupt burst
   (:data:`INITIAL_BURST_RISE_DB` in 10 ms) into at most 150 ms of frication is a stop too, and
   the 60 ms before it show the closure.
4. **Voiced sonorants**: nasal murmur n l (8) when the 300-1000 Hz band falls below the 0-300 Hz
   band by more than is usual for this speaker's vowels; r (9) when F3 is below 1850 Hz
   (scaled); otherwise the vowel whose (F1, F2) prototype, RP English after Wells (1962) scaled
   by 1.17 for F0 above 165 Hz (an adult female voice), is nearest in log frequency: A: (10)
   for ɑː ʌ æ, e (11) for e ɜː ə, I (12) for iː ɪ, Q (13) for ɒ ɔː, U (14) for ʊ uː.

Labels are despeckled (one-frame islands removed) and pooled over each video frame's span
(centred on k / fps; a bilabial closure wins if it lasts 20 ms). FAP 1 per frame is
``viseme_select1`` = this frame's viseme, ``viseme_select2`` = the previous one, and
``viseme_blend`` ramping from 0 to 63 over ``transition_s`` after each change, so that
``mouth = v1 * blend/63 + v2 * (1 - blend/63)`` glides; ``viseme_def`` is 0 (the low-level
mouth FAPs travel with every frame, so a decoder need not learn the shapes).

The mouth FAPs are that blend of :data:`MOUTH_SHAPES` (below, [MNS] except stretch [MW]),
scaled by loudness: 0.4 at the speech threshold to 1 at the utterance's 90th-percentile level,
at most 1.3, falling no faster than the blend ramp (p b m not scaled: closed is closed). Inner
and outer lip FAPs carry the same value. On this project's avatar the lower lip rides the jaw,
so the lip values are motion beyond the jaw's.

====  =========  =====  ======  ======  =======  ======  ======  ======
 id   viseme      jaw   t_lip   b_lip   stretch  corner  push_t  push_b
====  =========  =====  ======  ======  =======  ======  ======  ======
 0    none          0      0       0        0       0       0       0
 1    p b m         0     40      60      -20       0      20      20
 2    f v          60    -30      80       20       0       0     -40
 3    T D         120    -20     -20       30       0       0       0
 4    t d         100      0       0       40       0       0       0
 5    k g         150      0       0       30       0       0       0
 6    tS dZ S      80    -60     -60      -80       0      80      80
 7    s z          50    -20       0       80      10       0       0
 8    n l         120      0       0       30       0       0       0
 9    r           100    -20     -20      -60       0      60      60
 10   A:          400    -40     -60       20       0       0       0
 11   e           250    -30     -30      100      20       0       0
 12   I           150    -20     -20      140      30       0       0
 13   Q           320    -30     -30     -100       0      60      60
 14   U           120    -20     -20     -160       0     120     120
====  =========  =====  ======  ======  =======  ======  ======  ======

jaw = open_jaw (3); t_lip = lower_t_midlip (4, 51), + down; b_lip = raise_b_midlip (5, 52),
+ up; stretch = both corners outward (6, 7, 53, 54); corner = raise_l/r_cornerlip (12, 13, 59,
60); push_t / push_b = push_t_lip (17) / push_b_lip (16), + forward (lip rounding).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from retarget.behaviours.audio import (
    VOICED,
    AcousticFrames,
    Audio,
    AudioError,
    analyse,
    audio_from_samples,
    burst_centroid_hz,
    frames_at,
    levels_at,
    read_wav,
    rms_db,
    runs,
    voice_activity,
)
from retarget.fba.io import FbaAnimation
from retarget.fba.tables import NUM_FAPS, VISEMES

logger = logging.getLogger(__name__)

SIBILANT_S_HZ = 4000.0
"""Centroid between s z (above) and tS dZ S (below) [Hz]."""
WEAK_FRICATIVE_DB = -15.0
"""A fricative this far below the loudest frame within 150 ms is weak (f v, T D) [dB]."""
CLOSURE_DROP_DB = 10.0
"""Energy fall that opens a closure [dB]."""
BURST_RISE_DB = 10.0
"""Energy rise within 30 ms that ends a closure with a release burst [dB]."""
ALVEOLAR_BURST_HZ = 3500.0
"""Burst centroid above which a stop is t d [Hz]."""
VELAR_BURST_HZ = 2000.0
"""Burst centroid above which (and up to :data:`ALVEOLAR_BURST_HZ`) a stop is k g [Hz]."""
LABIAL_F2_HZ = 1300.0
"""F2 at a release below which a weak burst is labial [Hz, adult male scale]."""
INITIAL_BURST_RISE_DB = 20.0
"""Rise within 10 ms that marks a release burst after silence [dB]."""
NASAL_MARGIN_DB = 5.0
"""Nasal murmur: 300-1000 Hz vs 0-300 Hz level this far below the speaker's vowels [dB]."""
HOLD_S = 0.08
"""A quiet gap inside speech up to this long (not a closure) keeps the mouth as it was [s]."""
LOUDNESS_MIN = 0.4
"""Mouth scale at the speech threshold (1 at the 90th-percentile speech level)."""
LOUDNESS_MAX = 1.3
"""Upper bound of the mouth scale."""

MOUTH_COLUMNS = ("open_jaw", "t_lip", "b_lip", "stretch", "corner", "push_t", "push_b")
"""Columns of :data:`MOUTH_SHAPES`."""
MOUTH_SHAPES = np.array(
    [
        [0, 0, 0, 0, 0, 0, 0],
        [0, 40, 60, -20, 0, 20, 20],
        [60, -30, 80, 20, 0, 0, -40],
        [120, -20, -20, 30, 0, 0, 0],
        [100, 0, 0, 40, 0, 0, 0],
        [150, 0, 0, 30, 0, 0, 0],
        [80, -60, -60, -80, 0, 80, 80],
        [50, -20, 0, 80, 10, 0, 0],
        [120, 0, 0, 30, 0, 0, 0],
        [100, -20, -20, -60, 0, 60, 60],
        [400, -40, -60, 20, 0, 0, 0],
        [250, -30, -30, 100, 20, 0, 0],
        [150, -20, -20, 140, 30, 0, 0],
        [320, -30, -30, -100, 0, 60, 60],
        [120, -20, -20, -160, 0, 120, 120],
    ],
    dtype=np.float64,
)
"""(15, 7) mouth shape per viseme at full loudness, columns :data:`MOUTH_COLUMNS` [FAPU]."""
MOUTH_SHAPES.setflags(write=False)

COLUMN_FAPS = ((3,), (4, 51), (5, 52), (6, 7, 53, 54), (12, 13, 59, 60), (17,), (16,))
MOUTH_FAP_IDS: tuple[int, ...] = tuple(sorted(i for ids in COLUMN_FAPS for i in ids))
"""The low-level FAPs a :class:`VisemeTrack` sets (besides FAP 1)."""

#: (F1, F2) [Hz] of RP English vowels, adult male (Wells 1962), and their viseme.
_VOWELS = (
    (285, 2373, 12),  # iː
    (356, 2098, 12),  # ɪ
    (569, 1965, 11),  # e
    (748, 1746, 10),  # æ
    (677, 1187, 10),  # ʌ
    (687, 1014, 10),  # ɑː
    (599, 891, 13),  # ɒ
    (449, 737, 13),  # ɔː
    (376, 950, 14),  # ʊ
    (309, 939, 14),  # uː
    (581, 1381, 11),  # ɜː
    (500, 1500, 11),  # ə
)
_FEMALE_F0_HZ = 165.0
_FEMALE_SCALE = 1.17
_R_F3_HZ = 1850.0


@dataclass(frozen=True)
class VisemeSettings:
    """Options of the viseme analysis.

    Attributes:
        vad_margin_db: speech lies this far above the noise floor [dB].
        silence_dbfs: nothing quieter than this is speech [dBFS].
        transition_s: blend ramp from the previous viseme to the next [s].
        intensity: factor on every mouth FAP (1 = the table's shapes).
    """

    vad_margin_db: float = 10.0
    silence_dbfs: float = -60.0
    transition_s: float = 0.06
    intensity: float = 1.0

    def __post_init__(self) -> None:
        checks = {
            "vad_margin_db": (0.0, 60.0),
            "silence_dbfs": (-120.0, 0.0),
            "transition_s": (0.0, 1.0),
            "intensity": (0.0, 3.0),
        }
        for name, (lo, hi) in checks.items():
            value = float(getattr(self, name))
            if not (math.isfinite(value) and lo <= value <= hi):
                raise AudioError(f"VisemeSettings.{name} must be in [{lo}, {hi}], got {value!r}")
            object.__setattr__(self, name, value)


@dataclass(frozen=True, eq=False)
class VisemeTrack:
    """Per video frame: FAP 1 and the mouth FAPs derived from speech.

    Attributes:
        fps: video frame rate [frames/s]; frame k is centred on k / fps.
        viseme: (n, 4) viseme_select1 (0-14), viseme_select2 (0-14), viseme_blend (0-63),
            viseme_def (0/1).
        faps: (n, 68) FAP values indexed by id - 1 [FAPU]; column 0 is 0 (FAP 1 is in ``viseme``).
        mask: (n, 68) True for FAP 1 and :data:`MOUTH_FAP_IDS`.
        energy_db: (n,) RMS level of each frame's window [dBFS].
        speech: (n,) True where the frame holds speech.
        noise_floor_db: estimated noise floor [dBFS].
        threshold_db: speech threshold used [dBFS].
    """

    fps: float
    viseme: npt.NDArray[np.int64]
    faps: npt.NDArray[np.int64]
    mask: npt.NDArray[np.bool_]
    energy_db: npt.NDArray[np.float64]
    speech: npt.NDArray[np.bool_]
    noise_floor_db: float = float("nan")
    threshold_db: float = float("nan")

    def __post_init__(self) -> None:
        fps = float(self.fps)
        if not (math.isfinite(fps) and fps > 0):
            raise AudioError(f"VisemeTrack.fps must be a positive frame rate, got {self.fps!r}")
        viseme = np.array(self.viseme, dtype=np.int64)
        n = viseme.shape[0] if viseme.ndim == 2 else -1
        shapes = {
            "viseme": (viseme, (n, 4)),
            "faps": (np.array(self.faps, dtype=np.int64), (n, NUM_FAPS)),
            "mask": (np.array(self.mask, dtype=bool), (n, NUM_FAPS)),
            "energy_db": (np.array(self.energy_db, dtype=np.float64), (n,)),
            "speech": (np.array(self.speech, dtype=bool), (n,)),
        }
        for name, (array, shape) in shapes.items():
            if array.shape != shape:
                raise AudioError(f"VisemeTrack.{name} must have shape {shape}, got {array.shape}")
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        if viseme.size and not (
            0 <= viseme[:, :2].min()
            and viseme[:, :2].max() < len(VISEMES)
            and 0 <= viseme[:, 2].min()
            and viseme[:, 2].max() <= 63
            and set(np.unique(viseme[:, 3])) <= {0, 1}
        ):
            raise AudioError("FAP 1 needs viseme_select 0-14, viseme_blend 0-63 and viseme_def 0/1")
        object.__setattr__(self, "fps", fps)

    @property
    def n_frames(self) -> int:
        """Number of video frames."""
        return int(self.viseme.shape[0])

    @property
    def times_s(self) -> npt.NDArray[np.float64]:
        """(n,) frame centres k / fps [s]."""
        return np.arange(self.n_frames) / self.fps

    @property
    def current(self) -> npt.NDArray[np.int64]:
        """(n,) the viseme each frame moves to (viseme_select1)."""
        return self.viseme[:, 0].copy()

    def to_fap_animation(self, *, name: str = "visemes") -> FbaAnimation:
        """The track as a FAP 2.1 animation: FAP 1 (4 values) and the mouth FAPs in every frame."""
        return FbaAnimation(
            kind="fap",
            version="2.1",
            name=name,
            fps=self.fps,
            values=self.faps,
            mask=self.mask,
            viseme=self.viseme,
            comments=("visemes and mouth FAPs from speech audio (retarget.behaviours.visemes)",),
        )


def visemes_from_wav(
    path: str | Path, *, fps: float, n_frames: int | None = None, settings: VisemeSettings | None = None
) -> VisemeTrack:
    """Visemes of a WAV file (see :func:`retarget.behaviours.audio.read_wav` for the formats).

    Args:
        path: the WAV file.
        fps: video frame rate [frames/s].
        n_frames: frames wanted (silence pads past the audio's end); default: every whole frame
            period of the audio, floor(duration * fps).
        settings: analysis options.

    Raises:
        AudioFormatError: the file is not a readable WAV file.
    """
    return visemes_from_audio(read_wav(path), fps=fps, n_frames=n_frames, settings=settings)


def visemes_from_samples(
    samples: npt.ArrayLike,
    sample_rate: float,
    *,
    fps: float,
    n_frames: int | None = None,
    settings: VisemeSettings | None = None,
) -> VisemeTrack:
    """Visemes of in-memory audio: (n,) or (n, channels) samples at ``sample_rate`` [Hz]."""
    audio = audio_from_samples(samples, sample_rate)
    return visemes_from_audio(audio, fps=fps, n_frames=n_frames, settings=settings)


def visemes_from_audio(
    audio: Audio, *, fps: float, n_frames: int | None = None, settings: VisemeSettings | None = None
) -> VisemeTrack:
    """Visemes of :class:`~retarget.behaviours.audio.Audio` (the arguments of :func:`visemes_from_wav`)."""
    settings = settings or VisemeSettings()
    fps = check_fps(fps)
    if audio.samples.size == 0:
        raise AudioError(f"audio {audio.source} holds no samples")
    if n_frames is None:
        n_frames = max(1, math.floor(audio.duration_s * fps + 1e-9))
    if not (isinstance(n_frames, (int, np.integer)) and n_frames >= 0):
        raise AudioError(f"n_frames must be a whole number >= 0, got {n_frames!r}")
    feats = analyse(audio)
    vad = voice_activity(feats, margin_db=settings.vad_margin_db, silence_dbfs=settings.silence_dbfs)
    speech, floor_db, threshold_db = vad.speech, vad.floor_db, vad.threshold_db
    labels = label_frames(feats, audio, speech, vad.active)
    times = np.arange(n_frames) / fps
    window_s = max(1.0 / fps, 0.025)
    energy = levels_at(audio, times, window_s)
    current = pool_labels(labels, feats.times_s, times, fps)
    frame_speech = current > 0
    mouth = MouthRamp(fps, settings.transition_s)
    viseme = np.array([mouth.fap1(int(c)) for c in current], dtype=np.int64).reshape(-1, 4)
    loud = feats.energy_db[speech]
    reference_db = float(np.percentile(loud, 90)) if loud.size else threshold_db + 20.0
    scale = np.array([mouth.release(s) for s in loudness_scale(energy, threshold_db, reference_db)])
    scale *= settings.intensity
    faps, mask = mouth_faps(viseme, scale, settings.intensity)
    logger.debug(
        "visemes of %s: noise floor %.1f dBFS, threshold %.1f dBFS, %d of %d frames speech",
        audio.source,
        floor_db,
        threshold_db,
        int(frame_speech.sum()),
        n_frames,
    )
    return VisemeTrack(
        fps=fps,
        viseme=viseme,
        faps=faps,
        mask=mask,
        energy_db=energy,
        speech=frame_speech,
        noise_floor_db=floor_db,
        threshold_db=threshold_db,
    )


def loudness_scale(
    energy_db: npt.ArrayLike, threshold_db: float, reference_db: float
) -> npt.NDArray[np.float64]:
    """Mouth opening factor of frames at ``energy_db`` [dBFS].

    0 at or below the speech threshold, LOUDNESS_MIN just above it, 1 at ``reference_db`` (the
    90th percentile of speech), at most LOUDNESS_MAX.
    """
    energy = np.asarray(energy_db, dtype=np.float64)
    level = np.maximum((energy - threshold_db) / max(reference_db - threshold_db, 1.0), 0.0)
    scale = np.where(energy > threshold_db, LOUDNESS_MIN + (1.0 - LOUDNESS_MIN) * level, 0.0)
    return np.minimum(scale, LOUDNESS_MAX)


def check_fps(fps: object) -> float:
    """``fps`` as a positive float [frames/s].

    Raises:
        AudioError: not a positive finite number.
    """
    try:
        value = float(fps)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise AudioError(f"fps must be a positive video frame rate [frames/s], got {fps!r}")
    return value


def _nan_median(x: npt.NDArray[np.float64], width: int) -> npt.NDArray[np.float64]:
    """Running median over ``width`` samples, ignoring NaN (NaN where a window holds none)."""
    pad = width // 2
    padded = np.pad(x, (pad, pad), constant_values=np.nan)
    windows = np.sort(np.lib.stride_tricks.sliding_window_view(padded, width), axis=1)  # NaN last
    finite = np.isfinite(windows).sum(axis=1)
    out = np.full(x.size, np.nan)
    has = finite > 0
    rows = np.flatnonzero(has)
    n = finite[has]
    out[has] = 0.5 * (windows[rows, (n - 1) // 2] + windows[rows, n // 2])
    return out


def label_frames(feats: AcousticFrames, audio: Audio, speech, active):
    """(n,) viseme per analysis frame (0 outside speech).

    ``speech`` marks the speech regions, ``active`` the frames above the speech threshold; the
    quiet gaps of a region are closures, held (up to :data:`HOLD_S`) or silence.
    """
    n = feats.n
    hop = feats.times_s[1] - feats.times_s[0] if n > 1 else 0.01
    labels = np.zeros(n, dtype=np.int64)
    if not speech.any():
        return labels
    e = feats.energy_db
    near = max(1, round(0.15 / hop))
    local_max = np.array([e[max(0, k - near) : k + near + 1].max() for k in range(n)])
    rel_db = e - local_max
    band = 10.0 ** (feats.band_db / 10.0)
    high_fraction = band[:, 3:].sum(axis=1) / np.maximum(band.sum(axis=1), 1e-30)
    voiced = feats.voicing >= VOICED
    weak = rel_db <= WEAK_FRICATIVE_DB
    voice_bar = feats.band_db[:, 0] >= feats.band_db[:, 1:].max(axis=1)
    noisy = (high_fraction >= 0.3) | (~voiced & (feats.zcr >= 0.12))
    fricative = speech & active & ((noisy & ~voice_bar) | (weak & ~(voice_bar & voiced)))
    strong = (high_fraction >= 0.5) & ~weak
    labels[fricative & strong] = np.where(feats.centroid_hz[fricative & strong] >= SIBILANT_S_HZ, 7, 6)
    labels[fricative & ~strong] = 3
    sonorant = speech & active & ~fricative
    f0 = feats.f0_hz[sonorant & voiced]
    scale = _FEMALE_SCALE if f0.size and np.median(f0) >= _FEMALE_F0_HZ else 1.0
    nasal_cue = feats.band_db[:, 1] - feats.band_db[:, 0]
    vowel_cue = nasal_cue[sonorant & voiced]
    nasal_limit = (np.percentile(vowel_cue, 75) if vowel_cue.size else 0.0) - NASAL_MARGIN_DB
    nasal = sonorant & (nasal_cue < nasal_limit) & (rel_db <= -2.0)
    labels[nasal] = 8
    f1, f2, f3 = (_nan_median(feats.formants_hz[:, i], 5) / scale for i in range(3))
    rest = sonorant & ~nasal
    rhotic = rest & (f3 < _R_F3_HZ) & (f1 < 550)
    labels[rhotic] = 9
    vowel = rest & ~rhotic
    ok = vowel & np.isfinite(f1) & np.isfinite(f2) & (f1 > 200) & (f1 < 1100) & (f2 > 500) & (f2 < 3000)
    proto = np.log(np.array([(v[0], v[1]) for v in _VOWELS], dtype=np.float64))
    proto_viseme = np.array([v[2] for v in _VOWELS])
    d2 = ((np.log(f1[ok])[:, None] - proto[None, :, 0]) ** 2) + (
        (np.log(f2[ok])[:, None] - proto[None, :, 1]) ** 2
    )
    labels[ok] = proto_viseme[np.argmin(d2, axis=1)]
    unknown = vowel & ~ok
    labels[unknown] = -1
    labels = _fill_unknown(labels)
    labels = _closures(labels, feats, audio, speech, ~fricative, f2)
    labels = _initial_bursts(labels, feats, audio, speech, high_fraction >= 0.3, f2)
    return _despeckle(_hold_gaps(labels, speech & ~active, max(1, round(HOLD_S / hop))))


def _fill_unknown(labels: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Vowel frames without usable formants take the nearest known vowel, else e (11)."""
    out = labels.copy()
    known = np.flatnonzero(labels >= 10)
    for k in np.flatnonzero(labels < 0):
        out[k] = labels[known[np.argmin(np.abs(known - k))]] if known.size else 11
    return out


def _closures(labels, feats: AcousticFrames, audio: Audio, speech, quiet_ok, f2_hz):
    """Mark stop closures (energy dip, then a release burst) with their place of articulation.

    ``quiet_ok`` marks the frames a closure may span (no frication); ``f2_hz`` is F2 on the
    adult male scale of the vowel prototypes.
    """
    out = labels.copy()
    e = feats.energy_db
    n = feats.n
    hop = feats.times_s[1] - feats.times_s[0] if n > 1 else 0.01
    back = max(1, round(0.10 / hop))
    rise = max(1, round(0.03 / hop))
    longest = max(1, round(0.20 / hop))
    k = 1
    while k < n - 1:
        before = e[max(0, k - back) : k]
        if not (speech[max(0, k - back) : k].any() and e[k] <= before.max() - CLOSURE_DROP_DB):
            k += 1
            continue
        stop = k
        while (
            stop < n and stop - k < longest and e[stop] <= before.max() - CLOSURE_DROP_DB and quiet_ok[stop]
        ):
            stop += 1
        if stop == k:
            k += 1
            continue
        minimum = e[k:stop].min()
        after = np.flatnonzero(e[stop : stop + rise] >= minimum + BURST_RISE_DB)
        if stop < n and after.size and stop - k < longest and speech[stop : stop + rise].any():
            release = stop + int(after[0])
            onset_f2 = f2_hz[release + 1 : release + 1 + rise]  # 10-40 ms after the release
            onset_f2 = float(np.nanmedian(onset_f2)) if np.isfinite(onset_f2).any() else math.nan
            search = (float(feats.times_s[stop - 1]), float(feats.times_s[release]) + 0.0125)
            place = _burst_place(audio, search, float(minimum), onset_f2)
            burst = release
            while burst < min(n, release + rise) and labels[burst] in (3, 6, 7):  # burst frication
                burst += 1
            out[k:burst] = place
            k = burst
        else:
            k = stop
    return out


def _initial_bursts(labels, feats: AcousticFrames, audio: Audio, speech, high, f2_hz):
    """A region that starts with an abrupt burst of frication starts with a stop closure.

    After silence the closure itself is inaudible; a rise of :data:`INITIAL_BURST_RISE_DB`
    within 10 ms into at most 150 ms of frication with some ``high`` (mostly above 2 kHz) frame
    (a release and its aspiration; fricatives rise more slowly, voiced onsets are not high)
    marks it, and the 60 ms before the burst take the stop's viseme.
    """
    out = labels.copy()
    hop = feats.times_s[1] - feats.times_s[0] if feats.n > 1 else 0.01
    frication = np.isin(labels, (3, 6, 7))
    for start, _ in runs(speech):
        if start == 0 or not frication[start]:
            continue
        run = start
        while run < feats.n and frication[run]:
            run += 1
        if (run - start) * hop > 0.15 or not high[start:run].any():
            continue
        t = float(feats.times_s[start])
        steps = np.arange(t - 0.03, t + 0.015, 0.001)
        level = rms_db(frames_at(audio.samples, audio.sample_rate, steps, 0.005))
        if np.max(level[10:] - level[:-10]) < INITIAL_BURST_RISE_DB:
            continue
        onset_f2 = f2_hz[run : run + 3]
        onset_f2 = float(np.nanmedian(onset_f2)) if np.isfinite(onset_f2).any() else math.nan
        place = _burst_place(audio, (float(steps[0]), float(steps[-1])), float(level.min()), onset_f2)
        out[max(0, start - round(0.06 / hop)) : run] = place
    return out


def _burst_place(audio: Audio, search_s: tuple[float, float], closure_db: float, onset_f2_hz: float) -> int:
    """The stop viseme, p b m (1), t d (4) or k g (5), from a release burst and its F2 locus.

    The burst's centroid (:func:`~retarget.behaviours.audio.burst_centroid_hz`) decides a
    strong burst: above :data:`ALVEOLAR_BURST_HZ` (diffuse-rising) t d, above
    :data:`VELAR_BURST_HZ` (compact) k g. A low burst (voiced or nasal release) is placed by the
    F2 at the onset of the next sound (male-scaled): below :data:`LABIAL_F2_HZ` p b m (the
    labial locus is low), else t d.
    """
    centroid = burst_centroid_hz(audio, search_s, closure_db + BURST_RISE_DB)
    if centroid > ALVEOLAR_BURST_HZ:
        return 4
    if centroid >= VELAR_BURST_HZ:
        return 5
    return 1 if not onset_f2_hz >= LABIAL_F2_HZ else 4


def _hold_gaps(labels, gap, longest: int) -> npt.NDArray[np.int64]:
    """Quiet gaps inside speech that are not closures keep the label before them, up to ``longest``."""
    out = labels.copy()
    for start, stop in runs(gap & (labels == 0)):
        if start > 0 and stop - start <= longest:
            out[start:stop] = out[start - 1]
    return out


def _despeckle(labels: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Remove one-frame islands (a frame unlike both neighbours that agree)."""
    out = labels.copy()
    island = (labels[1:-1] != labels[:-2]) & (labels[:-2] == labels[2:])
    out[1:-1][island] = labels[:-2][island]
    return out


def pool_labels(labels, analysis_times, times, fps: float) -> npt.NDArray[np.int64]:
    """The viseme of each video frame: the commonest label in its span, a 20 ms closure first."""
    hop = analysis_times[1] - analysis_times[0] if analysis_times.size > 1 else 0.01
    out = np.zeros(times.size, dtype=np.int64)
    half = 0.5 / fps + 1e-9
    lo = np.searchsorted(analysis_times, times - half, side="left")
    hi = np.searchsorted(analysis_times, times + half, side="right")
    for i, t in enumerate(times):
        if hi[i] <= lo[i]:  # frame shorter than the hop: the nearest analysis frame
            nearest = int(np.clip(np.rint(t / hop), 0, analysis_times.size - 1))
            if abs(analysis_times[nearest] - t) <= hop:
                out[i] = labels[nearest]
            continue
        span = labels[lo[i] : hi[i]]
        if (span == 1).sum() * hop >= 0.02:
            out[i] = 1
            continue
        counts = np.bincount(span, minlength=len(VISEMES))
        best = np.flatnonzero(counts == counts.max())
        centre = span[int(np.argmin(np.abs(analysis_times[lo[i] : hi[i]] - t)))]
        out[i] = centre if centre in best else best[0]
    return out


class MouthRamp:
    """FAP 1's viseme blend and the loudness release, one video frame at a time.

    The offline track (:func:`visemes_from_audio`) and live input
    (:class:`~retarget.behaviours.live_visemes.LiveVisemes`) step the same rules: a new viseme
    blends in over ``transition_s`` (FAP 1: select1 = current, select2 = previous, blend ramping
    to 63), and the loudness scale never falls faster than that blend (no snap at speech end).

    Args:
        fps: video frame rate [frames/s].
        transition_s: the blend's duration [s].
    """

    def __init__(self, fps: float, transition_s: float) -> None:
        self.ramp = self.frames(fps, transition_s)
        self.current: int | None = None  # the first frame's viseme is shown at once
        self.previous = 0
        self.since = self.ramp
        self.scale = 0.0

    @staticmethod
    def frames(fps: float, transition_s: float) -> int:
        """The blend's length in video frames (``ramp``), at least 1 [-]."""
        return max(1, round(transition_s * fps))

    def fap1(self, current: int) -> tuple[int, int, int, int]:
        """FAP 1 of the next frame, whose pooled viseme is ``current``."""
        if self.current is not None and current != self.current:
            self.previous, self.since = self.current, 0
        self.current = current
        self.since += 1
        return (current, self.previous, round(63 * min(1.0, self.since / self.ramp)), 0)

    def release(self, scale: float) -> float:
        """The loudness scale of the next frame: ``scale``, or the last one ramping down."""
        self.scale = max(scale, self.scale - 1.0 / self.ramp)
        return self.scale


def mouth_faps(viseme: npt.NDArray[np.int64], scale: npt.NDArray[np.float64], intensity: float):
    """(n, 68) mouth FAPs [FAPU] and the mask, from FAP 1 and the loudness scale.

    p b m takes ``intensity`` instead of the loudness scale: a closure is silent.
    """
    n = viseme.shape[0]
    weight = viseme[:, 2:3] / 63.0
    closed = viseme[:, :2] == 1
    s1 = np.where(closed[:, 0], intensity, scale)[:, None]
    s2 = np.where(closed[:, 1], intensity, scale)[:, None]
    shape = MOUTH_SHAPES[viseme[:, 0]] * s1 * weight + MOUTH_SHAPES[viseme[:, 1]] * s2 * (1.0 - weight)
    faps = np.zeros((n, NUM_FAPS), dtype=np.int64)
    for column, ids in enumerate(COLUMN_FAPS):
        for fap_id in ids:
            faps[:, fap_id - 1] = np.rint(shape[:, column]).astype(np.int64)
    mask = np.zeros((n, NUM_FAPS), dtype=bool)
    mask[:, 0] = True
    mask[:, [i - 1 for i in MOUTH_FAP_IDS]] = True
    return faps, mask
