"""Speech audio in: WAV reading, mono mix-down, per-frame acoustic features, voice activity.

:func:`read_wav` reads WAV files with :func:`scipy.io.wavfile.read`: PCM of 1 to 64 bits (8-bit
and lower unsigned), IEEE float 32/64-bit, ``WAVE_FORMAT_EXTENSIBLE``; a file cut short is read
up to its last whole frame, with a warning in the log. Channels are averaged to mono; samples are
scaled to [-1, 1]. :func:`audio_from_samples` takes an in-memory array (for live microphone input).

:func:`analyse` measures, on a regular grid of analysis frames (10 ms hop), the features the
viseme classifier uses:

- RMS energy [dBFS] of a 25 ms window;
- zero-crossing rate, spectral centroid and the levels of five bands (0-0.3, 0.3-1, 1-2, 2-4,
  4-8 kHz) of a Hann-windowed 25 ms spectrum;
- voicing strength and F0 by the normalised autocorrelation of a 40 ms window divided by the
  window's own autocorrelation (Boersma 1993, the method of Praat's ``To Pitch (ac)``),
  searched over 60-400 Hz;
- formants (the four lowest resonances) by LPC: the signal resampled to 11025 Hz (FFT
  resampling), pre-emphasised from 50 Hz, Hamming-windowed 25 ms, order-10
  autocorrelation-method LPC (the Toeplitz normal equations, by ``scipy.linalg.solve_toeplitz``'s
  Levinson recursion), the roots of the predictor polynomial
  (``numpy.roots``) with bandwidth < 500 Hz taken as formants (like Praat's ``To Formant``
  with 5 formants up to 5.5 kHz, but autocorrelation instead of Burg).

:func:`voice_activity` finds the speech regions (energy above the noise floor, with voicing) and
:func:`burst_centroid_hz` measures the spectrum of a stop's release burst.
"""

from __future__ import annotations

import io
import logging
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import scipy.io.wavfile
import scipy.linalg

from retarget.exceptions import FileFormatError, RetargetError

logger = logging.getLogger(__name__)

HOP_S = 0.010
"""Analysis frame hop [s]."""
SPECTRUM_WINDOW_S = 0.025
"""Window of the energy, spectrum and LPC analysis [s]."""
PITCH_WINDOW_S = 0.040
"""Window of the autocorrelation pitch analysis (two periods of 50 Hz) [s]."""
PITCH_RANGE_HZ = (60.0, 400.0)
"""F0 search range [Hz]."""
LPC_RATE_HZ = 11025.0
"""Sample rate of the formant analysis: formants up to half of it (5.5 kHz) [Hz]."""
LPC_ORDER = 10
"""LPC order at :data:`LPC_RATE_HZ`: two coefficients per formant, five formants."""
LPC_NOISE_FLOOR = 1e-6
"""White-noise correction of the LPC autocorrelation (r0 *= 1 + this: a -60 dB floor), which
keeps the predictor well conditioned for spectra of large dynamic range."""
FORMANT_MAX_BANDWIDTH_HZ = 500.0
"""Roots with a wider bandwidth are not formants [Hz]."""
BAND_EDGES_HZ = (0.0, 300.0, 1000.0, 2000.0, 4000.0, 8000.0)
"""Edges of the five energy bands; spectra are read up to 8 kHz whatever the sample rate [Hz]."""
OCTAVE_COST = 0.02
"""Autocorrelation penalty per octave of lag, which favours the shortest period (Praat's 0.01)."""
VOICING_MIN_DB = -70.0
"""Windows quieter than this are unvoiced whatever their periodicity [dBFS]."""
VOICED = 0.5
"""Voicing strength (normalised autocorrelation) above which a frame is voiced."""
MAX_GAP_S = 0.15
"""Active runs closer than this belong to one speech region [s]."""
MIN_VOICED_S = 0.04
"""A speech region holds at least this much voiced time [s]."""
SILENCE_DB = -120.0
"""Energy given to an all-zero window [dBFS]."""
_CHUNK = 500  # analysis frames per batch: bounded memory for long recordings
_MAX_PARTIAL_FRAME_BYTES = 64  # a cut-off last frame of up to this many bytes is dropped


class AudioError(RetargetError):
    """Audio samples or settings cannot be used (empty, wrong shape, bad sample rate)."""


class AudioFormatError(FileFormatError, AudioError):
    """An audio file is not a WAV file this package reads, or is broken."""


@dataclass(frozen=True, eq=False)
class Audio:
    """Mono audio.

    Attributes:
        samples: (n,) samples in [-1, 1] (read-only).
        sample_rate: [Hz].
        source: the file read, or ``"<samples>"`` for an in-memory array.
    """

    samples: npt.NDArray[np.float64]
    sample_rate: float
    source: str = "<samples>"

    def __post_init__(self) -> None:
        rate = _check_rate(self.sample_rate)
        samples = np.array(self.samples, dtype=np.float64)
        if samples.ndim != 1:
            raise AudioError(f"Audio.samples must be mono (n,), got shape {samples.shape}")
        if not np.all(np.isfinite(samples)):
            raise AudioError(f"audio {self.source} holds NaN or infinite samples")
        samples.setflags(write=False)
        object.__setattr__(self, "samples", samples)
        object.__setattr__(self, "sample_rate", rate)

    @property
    def duration_s(self) -> float:
        """Length [s]."""
        return self.samples.size / self.sample_rate


def _check_rate(sample_rate: object) -> float:
    try:
        rate = float(sample_rate)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        rate = math.nan
    if not (math.isfinite(rate) and rate >= 4000.0):
        raise AudioError(f"sample_rate must be a rate of at least 4000 Hz, got {sample_rate!r}")
    return rate


def audio_from_samples(samples: npt.ArrayLike, sample_rate: float) -> Audio:
    """Mono audio from an in-memory array.

    Args:
        samples: (n,) or (n, channels) samples: floats in [-1, 1], or integers (scaled by the
            dtype's range; unsigned 8-bit is centred on 128). Channels are averaged.
        sample_rate: [Hz].

    Raises:
        AudioError: wrong shape, no samples, or a bad sample rate.
    """
    array = np.asarray(samples)
    if array.ndim not in (1, 2):
        raise AudioError(f"samples must be (n,) or (n, channels), got shape {array.shape}")
    if array.dtype == np.uint8:
        x = (array.astype(np.float64) - 128.0) / 128.0
    elif np.issubdtype(array.dtype, np.integer):
        x = array.astype(np.float64) / float(-np.iinfo(array.dtype).min)
    elif np.issubdtype(array.dtype, np.floating):
        x = array.astype(np.float64)
    else:
        raise AudioError(f"samples must be integers or floats, got dtype {array.dtype}")
    if x.ndim == 2:
        x = x.mean(axis=1)
    return Audio(samples=x, sample_rate=sample_rate)


def read_wav(path: str | Path) -> Audio:
    """Read a WAV file as mono audio in [-1, 1].

    Raises:
        AudioFormatError: the file cannot be opened, is not RIFF/WAVE, is broken or truncated
            before its samples, holds no samples, NaN or infinite ones, or a sample format
            other than PCM or IEEE float 32/64-bit.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise AudioFormatError(path, None, f"cannot read the audio file: {err.strerror}") from err
    if len(data) < 12 or data[:4] != b"RIFF" or data[8:12] != b"WAVE":
        raise AudioFormatError(
            path, None, f"not a WAV file: expected a RIFF/WAVE header, found {data[:12]!r}"
        )
    rate, samples = _wavfile_read(path, data)
    if samples.size == 0:
        raise AudioFormatError(path, None, "the WAV file holds no audio samples (truncated?)")
    if samples.dtype == np.uint8:
        x = (samples.astype(np.float64) - 128.0) / 128.0
    elif np.issubdtype(samples.dtype, np.signedinteger):
        # scipy returns integer samples left-justified in their container (24-bit in int32)
        x = samples.astype(np.float64) / 2.0 ** (8 * samples.dtype.itemsize - 1)
    else:
        x = samples.astype(np.float64)
    if not np.all(np.isfinite(x)):
        raise AudioFormatError(path, None, "the WAV file holds NaN or infinite float samples")
    try:
        return Audio(samples=x.reshape(x.shape[0], -1).mean(axis=1), sample_rate=rate, source=str(path))
    except AudioError as err:
        raise AudioFormatError(path, None, str(err)) from err


class _PartialFrame(Exception):
    """scipy refused data that ends inside a frame."""


def _wavfile_read(path: Path, data: bytes) -> tuple[int, npt.NDArray[np.generic]]:
    """``scipy.io.wavfile.read`` of ``data``; its failures as :class:`AudioFormatError`.

    A file cut inside its last frame is read without that frame (scipy refuses it whole): the
    cut-off bytes are dropped one at a time, up to a frame of :data:`_MAX_PARTIAL_FRAME_BYTES`.
    """
    for cut in range(min(_MAX_PARTIAL_FRAME_BYTES, len(data))):
        try:
            return _wavfile_read_once(path, data[: len(data) - cut])
        except _PartialFrame:
            continue
    raise AudioFormatError(
        path,
        None,
        f"truncated WAV file: it ends inside a frame of more than {_MAX_PARTIAL_FRAME_BYTES} bytes",
    )


def _wavfile_read_once(path: Path, data: bytes) -> tuple[int, npt.NDArray[np.generic]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", scipy.io.wavfile.WavFileWarning)
        try:
            rate, samples = scipy.io.wavfile.read(io.BytesIO(data))
        except ValueError as err:
            text = str(err)
            if "multiple of element size" in text or "cannot reshape" in text:
                raise _PartialFrame from err
            if "format" in text.lower() or "bit depth" in text.lower():
                raise AudioFormatError(
                    path, None, f"unsupported sample format ({err}); expected PCM or IEEE float 32/64-bit"
                ) from err
            raise AudioFormatError(path, None, f"broken or truncated WAV file: {err}") from err
        except Exception as err:  # noqa: BLE001 - the parser's other failures on a corrupt file:
            # struct.error, EOFError, and in scipy 1.17 UnboundLocalError when no chunk is 'fmt '
            raise AudioFormatError(
                path, None, f"broken or truncated WAV file ({type(err).__name__}: {err})"
            ) from err
    for warning in caught:
        message = str(warning.message)
        if "EOF prematurely" in message:
            logger.warning("%s: truncated WAV data (%s); reading what is there", path, message)
        else:
            logger.warning("%s: %s", path, message)
    return int(rate), samples


def resample(x: npt.ArrayLike, rate_in: float, rate_out: float) -> npt.NDArray[np.float64]:
    """Band-limited resampling by the FFT (truncating or zero-padding the spectrum).

    Args:
        x: (n,) samples.
        rate_in: sample rate of ``x`` [Hz].
        rate_out: sample rate wanted [Hz].

    Returns:
        (round(n * rate_out / rate_in),) samples.
    """
    x = np.asarray(x, dtype=np.float64)
    n_out = max(1, round(x.size * rate_out / rate_in))
    if n_out == x.size:
        return x.copy()
    n_fft, n_fft_out = x.size, n_out
    if float(rate_in).is_integer() and float(rate_out).is_integer():
        # Zero-pad to q * 2^k samples (q = rate_in / gcd): a fast FFT size that maps exactly.
        q = int(rate_in) // math.gcd(int(rate_in), int(rate_out))
        n_fft = q << max(0, math.ceil(math.log2(math.ceil(x.size / q))))
        n_fft_out = n_fft * int(rate_out) // int(rate_in)
    spectrum = np.fft.rfft(x, n_fft)
    keep = min(spectrum.size, n_fft_out // 2 + 1)
    return np.fft.irfft(spectrum[:keep], n_fft_out)[:n_out] * (n_fft_out / n_fft)


def frames_at(
    x: npt.NDArray[np.float64], rate: float, times_s: npt.ArrayLike, window_s: float
) -> npt.NDArray[np.float64]:
    """(n, w) windows of ``x`` centred on ``times_s`` [s], zero beyond the signal's ends."""
    width = max(2, round(window_s * rate))
    starts = np.rint(np.asarray(times_s, dtype=np.float64) * rate).astype(np.int64) - width // 2
    index = starts[:, None] + np.arange(width)[None, :]
    inside = (index >= 0) & (index < x.size)
    if x.size == 0:
        return np.zeros(index.shape)
    return np.where(inside, x[np.clip(index, 0, x.size - 1)], 0.0)


def levels_at(audio: Audio, times_s: npt.ArrayLike, window_s: float) -> npt.NDArray[np.float64]:
    """(n,) RMS level [dBFS] of windows of ``window_s`` [s] centred on ``times_s`` [s]."""
    times = np.asarray(times_s, dtype=np.float64)
    x, rate = audio.samples, audio.sample_rate
    parts = [
        rms_db(frames_at(x, rate, times[i : i + _CHUNK], window_s)) for i in range(0, times.size, _CHUNK)
    ]
    return np.concatenate(parts) if parts else np.zeros(0)


def rms_db(windows: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """(n,) RMS level of each window [dBFS] (full-scale sine = -3 dBFS)."""
    power = np.mean(windows**2, axis=1)
    return np.where(power > 0, 10.0 * np.log10(np.maximum(power, 1e-30)), SILENCE_DB)


@dataclass(frozen=True, eq=False)
class AcousticFrames:
    """Acoustic features on a regular grid of analysis frames.

    Attributes:
        times_s: (n,) frame centres [s].
        energy_db: (n,) RMS level [dBFS].
        zcr: (n,) zero crossings per sample (0-1).
        centroid_hz: (n,) spectral centroid below 8 kHz [Hz].
        band_db: (n, 5) levels of the bands of :data:`BAND_EDGES_HZ` [dBFS]; empty bands (above
            the Nyquist frequency) are at :data:`SILENCE_DB`.
        voicing: (n,) normalised autocorrelation peak in the F0 range (0-1).
        f0_hz: (n,) F0 at that peak [Hz].
        formants_hz: (n, 4) the four lowest LPC resonances [Hz], NaN where LPC found fewer
            (the first may be the voice source's first harmonic: see the viseme classifier).
        sample_rate: of the audio analysed [Hz].
    """

    times_s: npt.NDArray[np.float64]
    energy_db: npt.NDArray[np.float64]
    zcr: npt.NDArray[np.float64]
    centroid_hz: npt.NDArray[np.float64]
    band_db: npt.NDArray[np.float64]
    voicing: npt.NDArray[np.float64]
    f0_hz: npt.NDArray[np.float64]
    formants_hz: npt.NDArray[np.float64]
    sample_rate: float

    @property
    def n(self) -> int:
        """Number of analysis frames."""
        return int(self.times_s.size)


def analyse(audio: Audio, *, hop_s: float = HOP_S) -> AcousticFrames:
    """Measure the features of :class:`AcousticFrames` every ``hop_s`` [s] from t = 0."""
    x, rate = audio.samples, audio.sample_rate
    times = np.arange(0.0, audio.duration_s + 1e-9, hop_s)
    low_rate, y, emphasised = _lpc_signals(x, rate)
    parts = [
        _features(x, rate, y, emphasised, low_rate, times[k : k + _CHUNK], times[k : k + _CHUNK])
        for k in range(0, times.size, _CHUNK)
    ]
    return _frames(times, rate, parts)


def analyse_at(
    x: npt.NDArray[np.float64], rate: float, times_s: npt.ArrayLike, *, first_sample: int = 0
) -> AcousticFrames:
    """The features :func:`analyse` measures for a whole stream, at some of its frames only.

    For live audio: ``x`` is a chunk of a longer stream that starts at the stream's sample
    ``first_sample`` (a whole sample at the LPC rate too, so that its resampling lines up with the
    whole stream's); ``times_s`` are stream times [s]. Each window starts on the sample it starts
    on in the analysis of the whole stream: the times given to the window functions are a quarter
    sample past that sample, clear of ``rint``'s ties (at the LPC rate, 10 ms is 110.25 samples).
    """
    times = np.asarray(times_s, dtype=np.float64)
    low_rate, y, emphasised = _lpc_signals(x, rate)
    at_x = (np.rint(times * rate) - first_sample + 0.25) / rate
    at_low = (np.rint(times * low_rate) - round(first_sample * low_rate / rate) + 0.25) / low_rate
    return _frames(times, rate, [_features(x, rate, y, emphasised, low_rate, at_x, at_low)])


def _lpc_signals(x: npt.NDArray[np.float64], rate: float):  # noqa: ANN202
    """The LPC rate, the signal at that rate and its pre-emphasised copy."""
    low_rate = min(rate, LPC_RATE_HZ)
    y = resample(x, rate, low_rate) if rate > LPC_RATE_HZ else x
    emphasised = np.append(y[:1], y[1:] - math.exp(-2 * math.pi * 50.0 / low_rate) * y[:-1])
    return low_rate, y, emphasised


def _features(x, rate, y, emphasised, low_rate, at_x, at_low):  # noqa: ANN001, ANN202
    """Every feature at the window times ``at_x`` (of ``x``) and ``at_low`` (of ``y``)."""
    energy, zcr, centroid, band_db = _spectral(x, rate, at_x)
    voicing, f0 = _pitch(y, low_rate, at_low)
    voicing[energy < VOICING_MIN_DB] = 0.0
    return energy, zcr, centroid, band_db, voicing, f0, _formants(emphasised, low_rate, at_low)


def _frames(times: npt.NDArray[np.float64], rate: float, parts: list) -> AcousticFrames:  # type: ignore[type-arg]
    energy, zcr, centroid, band_db, voicing, f0, formants = (
        np.concatenate(c) for c in zip(*parts, strict=True)
    )
    return AcousticFrames(
        times_s=times,
        energy_db=energy,
        zcr=zcr,
        centroid_hz=centroid,
        band_db=band_db,
        voicing=voicing,
        f0_hz=f0,
        formants_hz=formants,
        sample_rate=rate,
    )


def _spectral(x: npt.NDArray[np.float64], rate: float, times: npt.NDArray[np.float64]):
    """Energy [dBFS], zero-crossing rate, centroid [Hz] and band levels [dBFS] at ``times``."""
    win = frames_at(x, rate, times, SPECTRUM_WINDOW_S)
    energy = rms_db(win)
    signs = np.signbit(win - win.mean(axis=1, keepdims=True))
    zcr = np.mean(signs[:, 1:] != signs[:, :-1], axis=1)
    hann = np.hanning(win.shape[1])
    n_fft = 1 << math.ceil(math.log2(win.shape[1]))
    power = np.abs(np.fft.rfft(win * hann, n_fft, axis=1)) ** 2
    freqs = np.fft.rfftfreq(n_fft, 1.0 / rate)
    below = freqs < BAND_EDGES_HZ[-1]
    total = power[:, below].sum(axis=1)
    centroid = (power[:, below] * freqs[below]).sum(axis=1) / np.maximum(total, 1e-30)
    # Parseval: the band powers sum to the window's mean square (for the Hann-windowed frame).
    scale = 2.0 / (n_fft * np.sum(hann**2))
    edges = BAND_EDGES_HZ
    band_power = np.stack(
        [
            power[:, (freqs >= lo) & (freqs < hi)].sum(axis=1) * scale
            for lo, hi in zip(edges[:-1], edges[1:], strict=True)
        ],
        axis=1,
    )
    band_db = np.where(band_power > 1e-12, 10.0 * np.log10(np.maximum(band_power, 1e-30)), SILENCE_DB)
    return energy, zcr, centroid, band_db


def _pitch(y: npt.NDArray[np.float64], rate: float, times: npt.NDArray[np.float64]):
    win = frames_at(y, rate, times, PITCH_WINDOW_S)
    win = win - win.mean(axis=1, keepdims=True)
    width = win.shape[1]
    hann = np.hanning(width)
    n_fft = 1 << math.ceil(math.log2(2 * width))
    r = np.fft.irfft(np.abs(np.fft.rfft(win * hann, n_fft, axis=1)) ** 2, n_fft, axis=1)[:, :width]
    r_window = np.fft.irfft(np.abs(np.fft.rfft(hann, n_fft)) ** 2, n_fft)[:width]
    lo = max(2, math.floor(rate / PITCH_RANGE_HZ[1]))
    hi = min(width // 2, math.ceil(rate / PITCH_RANGE_HZ[0]))
    lags = np.arange(lo, hi)
    norm = r[:, lo:hi] / np.maximum(r[:, :1], 1e-30) / (r_window[lo:hi] / r_window[0])
    best = np.argmax(norm - OCTAVE_COST * np.log2(lags / lo), axis=1)
    strength = np.clip(norm[np.arange(norm.shape[0]), best], 0.0, 1.0)
    return strength, rate / lags[best]


def _lpc(r: npt.NDArray[np.float64], order: int) -> npt.NDArray[np.float64] | None:
    """Predictor polynomial [1, a1, ..., ap] from autocorrelation r (None if singular).

    The autocorrelation-method normal equations ``toeplitz(r[:p]) a = -r[1:p+1]``, solved by
    scipy's Levinson recursion; ``None`` where they are singular or the prediction error
    ``r0 + a . r[1:]`` is not positive (not a valid autocorrelation).
    """
    try:
        a = scipy.linalg.solve_toeplitz(r[:order], -r[1 : order + 1], check_finite=False)
    except np.linalg.LinAlgError:
        return None
    if not (np.all(np.isfinite(a)) and r[0] + np.dot(a, r[1 : order + 1]) > 0):
        return None
    return np.concatenate([[1.0], a])


def _formants(emphasised: npt.NDArray[np.float64], rate: float, times: npt.NDArray[np.float64]):
    """(n, 4) LPC resonances [Hz] of the pre-emphasised signal at ``times``."""
    win = frames_at(emphasised, rate, times, SPECTRUM_WINDOW_S) * np.hamming(
        max(2, round(SPECTRUM_WINDOW_S * rate))
    )
    order = min(LPC_ORDER, win.shape[1] - 1)
    out = np.full((times.size, 4), np.nan)
    for k, frame in enumerate(win):
        r = np.correlate(frame, frame, "full")[frame.size - 1 : frame.size + order]
        r[0] *= 1.0 + LPC_NOISE_FLOOR
        if r[0] <= 1e-12:
            continue
        a = _lpc(r, order)
        if a is None:
            continue
        roots = np.roots(a)
        roots = roots[roots.imag > 0]
        freqs = np.angle(roots) * rate / (2 * math.pi)
        bandwidths = -np.log(np.abs(roots)) * rate / math.pi
        keep = (freqs > 90.0) & (freqs < rate / 2 - 50.0) & (bandwidths < FORMANT_MAX_BANDWIDTH_HZ)
        found = np.sort(freqs[keep])[:4]
        out[k, : found.size] = found
    return out


def runs(flags: npt.ArrayLike) -> list[tuple[int, int]]:
    """[start, stop) of each run of True in a 1-D boolean array."""
    padded = np.concatenate([[False], np.asarray(flags, dtype=bool), [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


class VoiceActivity(NamedTuple):
    """Where speech is, on the analysis grid of :class:`AcousticFrames`.

    Attributes:
        speech: (n,) True inside speech regions (their short quiet gaps included).
        active: (n,) True above the speech threshold.
        floor_db: noise floor: the minimum of the 50 ms-smoothed energy [dBFS].
        threshold_db: speech threshold [dBFS].
    """

    speech: npt.NDArray[np.bool_]
    active: npt.NDArray[np.bool_]
    floor_db: float
    threshold_db: float


def voice_activity(
    feats: AcousticFrames, *, margin_db: float, silence_dbfs: float, floor_db: float | None = None
) -> VoiceActivity:
    """Energy-and-voicing voice activity detection.

    ``floor_db`` is a noise floor known from earlier audio (live input): the floor used is the
    lower of it and the lowest 50 ms level of ``feats``.

    A frame is active above max(noise floor + ``margin_db``, ``silence_dbfs``); active runs less
    than :data:`MAX_GAP_S` apart form a region, and a region is speech only if it holds at
    least :data:`MIN_VOICED_S` of voiced frames (voicing >= :data:`VOICED`): stationary noise
    never passes the margin, and clicks or hiss that do are not voiced.
    """
    hop = feats.times_s[1] - feats.times_s[0] if feats.n > 1 else HOP_S
    power = np.pad(10.0 ** (feats.energy_db / 10.0), 2, mode="edge")
    smoothed = np.lib.stride_tricks.sliding_window_view(power, 5).mean(axis=1)
    own_floor_db = float(10.0 * np.log10(max(float(smoothed.min()), 1e-12)))
    floor_db = own_floor_db if floor_db is None else min(float(floor_db), own_floor_db)
    threshold_db = max(floor_db + margin_db, silence_dbfs)
    active = feats.energy_db > threshold_db
    regions: list[list[int]] = []
    for start, stop in runs(active):
        if regions and (start - regions[-1][1]) * hop <= MAX_GAP_S:
            regions[-1][1] = stop
        else:
            regions.append([start, stop])
    voiced = (feats.voicing >= VOICED) & active
    speech = np.zeros(feats.n, dtype=bool)
    for start, stop in regions:
        if voiced[start:stop].sum() * hop >= MIN_VOICED_S:
            speech[start:stop] = True
    return VoiceActivity(speech=speech, active=active, floor_db=floor_db, threshold_db=threshold_db)


def burst_centroid_hz(audio: Audio, search_s: tuple[float, float], onset_db: float) -> float:
    """Spectral centroid (0.5-8 kHz) of the 15 ms from a stop's release burst [Hz].

    The burst starts where a 5 ms window, stepped by 1 ms over ``search_s`` [s], first reaches
    ``onset_db`` [dBFS] (the end of the search when none does).
    """
    x, rate = audio.samples, audio.sample_rate
    steps = np.arange(search_s[0], search_s[1], 0.001)
    start = float(search_s[1])
    if steps.size:
        rising = np.flatnonzero(rms_db(frames_at(x, rate, steps, 0.005)) >= onset_db)
        if rising.size:
            start = float(steps[rising[0]] - 0.0025)
    window = frames_at(x, rate, np.array([start + 0.0075]), 0.015)[0]
    n_fft = 1 << math.ceil(math.log2(window.size))
    power = np.abs(np.fft.rfft(window * np.hanning(window.size), n_fft)) ** 2
    freqs = np.fft.rfftfreq(n_fft, 1.0 / rate)
    keep = (freqs >= 500.0) & (freqs < 8000.0)
    return float((power[keep] * freqs[keep]).sum() / max(float(power[keep].sum()), 1e-30))
