"""Visemes and mouth FAPs from speech: WAV reading, synthetic phonemes, the shared speech files."""

from __future__ import annotations

import importlib.util
import struct
import subprocess
import sys
import wave
from pathlib import Path

import numpy as np
import pytest

from retarget.behaviours import (
    MOUTH_FAP_IDS,
    AudioError,
    AudioFormatError,
    VisemeSettings,
    audio_from_samples,
    read_wav,
    visemes_from_samples,
    visemes_from_wav,
)
from retarget.behaviours.visemes import MOUTH_SHAPES
from retarget.exceptions import RetargetError
from retarget.fba import FAPS, VISEMES, read_fap, write_fap

REPO = Path(__file__).resolve().parents[1]
RATE = 16000
SAMPLE_TOL = 1e-4  # [full scale] after a 16-bit round trip: 1 LSB = 3e-5
VISEME = {name: i for i, name in enumerate(VISEMES)}

# Measured with scripts/eval_visemes.py (numbers in its output); thresholds = measured - margin.
NORTH_WIND_EXACT_MIN = {25.0: 0.70, 100.0: 0.70}  # measured 0.84 (25 fps), 0.82 (100 fps)
NORTH_WIND_COARSE_MIN = {25.0: 0.75, 100.0: 0.75}  # measured 0.88, 0.86
ONSET_ERROR_MAX_S = 0.04  # measured -0.008 s (25 fps), -0.013 s (100 fps)
BOUNDARY_MEDIAN_MAX_S = 0.03  # measured 0.010 s at 100 fps (16 coarse-group boundaries)
XFACE_JAW_CORRELATION_MIN = 0.40  # measured 0.51-0.65 per file at lag 0
XFACE_JAW_IN_SPEECH_MIN = 0.10  # measured 0.23-0.31 over our speech frames only
XFACE_BEST_LAG_MAX = 1  # [frames]; measured 0 or -1


# -- helpers -------------------------------------------------------------------------------------


def write_pcm(path: Path, samples: np.ndarray, *, width: int = 2, rate: int = RATE) -> Path:
    """Write float samples in [-1, 1] ((n,) or (n, channels)) as PCM of ``width`` bytes."""
    x = np.atleast_2d(np.asarray(samples, dtype=np.float64).T).T
    if width == 1:
        raw = np.clip(np.rint(x * 127 + 128), 0, 255).astype(np.uint8).tobytes()
    elif width == 3:
        ints = np.clip(np.rint(x * (2**23 - 1)), -(2**23), 2**23 - 1).astype("<i4")
        raw = ints.view(np.uint8).reshape(-1, 4)[:, :3].tobytes()
    else:
        full = 2 ** (8 * width - 1) - 1
        raw = np.clip(np.rint(x * full), -full - 1, full).astype(f"<i{width}").tobytes()
    with wave.open(str(path), "wb") as out:
        out.setnchannels(x.shape[1])
        out.setsampwidth(width)
        out.setframerate(rate)
        out.writeframes(raw)
    return path


def write_riff(
    path: Path, payload: bytes, *, tag: int, channels: int, bits: int, sub_tag: int = 1, rate: int = RATE
) -> Path:
    """Write a WAV with a format tag (3 = float; 0xFFFE = extensible, sub-format ``sub_tag``)."""
    block = channels * bits // 8
    fmt = struct.pack("<HHIIHH", tag, channels, rate, rate * block, block, bits)
    if tag == 0xFFFE:
        guid = struct.pack("<H", sub_tag) + b"\x00\x00\x00\x00\x10\x00\x80\x00\x00\xaa\x00\x38\x9b\x71"
        fmt += struct.pack("<HHI", 22, bits, 0) + guid
    body = b"WAVE" + b"fmt " + struct.pack("<I", len(fmt)) + fmt + b"data" + struct.pack("<I", len(payload))
    path.write_bytes(b"RIFF" + struct.pack("<I", len(body) + len(payload)) + body + payload)
    return path


def resonator(x: np.ndarray, freq_hz: float, bandwidth_hz: float) -> np.ndarray:
    """Two-pole resonator with unit gain at DC (Klatt)."""
    r = np.exp(-np.pi * bandwidth_hz / RATE)
    c = 2 * r * np.cos(2 * np.pi * freq_hz / RATE)
    gain = 1 - c + r * r
    y = np.zeros_like(x)
    y1 = y2 = 0.0
    for i, v in enumerate(x):
        y0 = gain * v + c * y1 - r * r * y2
        y[i], y2, y1 = y0, y1, y0
    return y


def vowel(f1: float, f2: float, f3: float = 2600.0, *, f0: float = 120.0, dur: float = 0.3, amp: float = 0.3):
    """A synthetic vowel: impulse train at f0 with a -6 dB/octave source through three formants."""
    n = int(dur * RATE)
    source = np.zeros(n)
    source[:: int(RATE / f0)] = 1.0
    y = np.convolve(source, 0.95 ** np.arange(200))[:n]
    for freq, bw in ((f1, 80.0), (f2, 100.0), (f3, 150.0)):
        y = resonator(y, freq, bw)
    return y / np.abs(y).max() * amp


def band_noise(rng: np.random.Generator, dur: float, lo_hz: float, hi_hz: float, amp: float) -> np.ndarray:
    n = int(dur * RATE)
    spectrum = np.fft.rfft(rng.standard_normal(n))
    freqs = np.fft.rfftfreq(n, 1 / RATE)
    spectrum[(freqs < lo_hz) | (freqs > hi_hz)] = 0
    y = np.fft.irfft(spectrum, n)
    return y / np.abs(y).max() * amp


def silence(dur: float) -> np.ndarray:
    return np.zeros(int(dur * RATE))


def utterance(*parts: np.ndarray, seed: int = 0) -> np.ndarray:
    """Parts between 0.2 s silences, with a -80 dBFS noise floor (a quiet room)."""
    x = np.concatenate([silence(0.2), *parts, silence(0.2)])
    return x + 1e-4 * np.random.default_rng(seed).standard_normal(x.size)


def spoken(track) -> list[str]:
    return [VISEMES[v] for v in track.current if v]


def majority(track) -> str:
    labels = spoken(track)
    return max(set(labels), key=labels.count)


A_VOWEL = (720.0, 1150.0)


def load_eval_script():
    spec = importlib.util.spec_from_file_location("eval_visemes", REPO / "scripts" / "eval_visemes.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["eval_visemes"] = module
    spec.loader.exec_module(module)
    return module


# -- WAV reading ---------------------------------------------------------------------------------


@pytest.mark.parametrize("width", [1, 2, 3, 4])
def test_pcm_widths_read_back(tmp_path, width):
    x = 0.5 * np.sin(2 * np.pi * 440 * np.arange(1600) / RATE)
    audio = read_wav(write_pcm(tmp_path / f"pcm{width}.wav", x, width=width))
    tolerance = 1.0 / 127 if width == 1 else SAMPLE_TOL
    assert audio.sample_rate == RATE
    np.testing.assert_allclose(audio.samples, x, atol=tolerance)


def test_stereo_is_mixed_down(tmp_path):
    x = 0.5 * np.sin(2 * np.pi * 440 * np.arange(1600) / RATE)
    audio = read_wav(write_pcm(tmp_path / "stereo.wav", np.stack([x, np.zeros_like(x)], axis=1)))
    np.testing.assert_allclose(audio.samples, x / 2, atol=SAMPLE_TOL)


@pytest.mark.parametrize("bits", [32, 64])
def test_float_wav_read_by_own_riff_reader(tmp_path, bits):
    x = 0.25 * np.sin(2 * np.pi * 300 * np.arange(800) / RATE)
    payload = np.stack([x, -x], axis=1).astype(f"<f{bits // 8}").tobytes()
    audio = read_wav(write_riff(tmp_path / "f.wav", payload, tag=3, channels=2, bits=bits))
    np.testing.assert_allclose(audio.samples, 0.0, atol=1e-7)  # left + right cancel
    mono = read_wav(
        write_riff(tmp_path / "m.wav", x.astype(f"<f{bits // 8}").tobytes(), tag=3, channels=1, bits=bits)
    )
    np.testing.assert_allclose(mono.samples, x, atol=1e-7)


def test_extensible_wav(tmp_path):
    x = 0.25 * np.sin(2 * np.pi * 300 * np.arange(800) / RATE)
    payload = np.rint(x * 32767).astype("<i2").tobytes()
    audio = read_wav(write_riff(tmp_path / "ext.wav", payload, tag=0xFFFE, channels=1, bits=16))
    np.testing.assert_allclose(audio.samples, x, atol=SAMPLE_TOL)
    payload = x.astype("<f4").tobytes()
    audio = read_wav(write_riff(tmp_path / "extf.wav", payload, tag=0xFFFE, channels=1, bits=32, sub_tag=3))
    np.testing.assert_allclose(audio.samples, x, atol=1e-7)


def test_truncated_header_is_a_clear_error(tmp_path):
    good = write_pcm(tmp_path / "good.wav", np.zeros(100))
    broken = tmp_path / "broken.wav"
    broken.write_bytes(good.read_bytes()[:20])
    with pytest.raises(AudioFormatError, match=r"broken\.wav: .*(truncated|broken)"):
        read_wav(broken)
    with pytest.raises(RetargetError):
        visemes_from_wav(broken, fps=25)


def test_truncated_data_is_read_with_a_warning(tmp_path, caplog):
    good = write_pcm(tmp_path / "good.wav", 0.1 * np.ones(1000))
    cut = tmp_path / "cut.wav"
    cut.write_bytes(good.read_bytes()[:-500])
    audio = read_wav(cut)
    assert audio.samples.size == 750
    assert "truncated WAV data" in caplog.text


@pytest.mark.parametrize("cut", [1, 2, 3])
def test_a_file_cut_inside_its_last_frame_is_read_up_to_it(tmp_path, caplog, cut):
    good = write_pcm(tmp_path / "good.wav", 0.1 * np.ones((1000, 2)))  # 16-bit stereo: 4 bytes a frame
    cut_file = tmp_path / "cut.wav"
    cut_file.write_bytes(good.read_bytes()[: -(400 + cut)])
    audio = read_wav(cut_file)
    assert audio.samples.size == 899  # 100 whole frames lost, and the one cut
    np.testing.assert_allclose(audio.samples, 0.1, atol=SAMPLE_TOL)
    assert "truncated WAV data" in caplog.text


def test_data_before_fmt_is_a_clear_error(tmp_path):
    good = write_pcm(tmp_path / "good.wav", np.zeros(100)).read_bytes()
    fmt_start = good.index(b"fmt ")
    fmt = good[fmt_start : fmt_start + 8 + struct.unpack("<I", good[fmt_start + 4 : fmt_start + 8])[0]]
    swapped = tmp_path / "swapped.wav"
    swapped.write_bytes(good[:fmt_start] + good[fmt_start + len(fmt) :] + fmt)
    with pytest.raises(AudioFormatError, match=r"swapped\.wav: broken or truncated WAV file"):
        read_wav(swapped)


def test_text_file_named_wav_is_a_clear_error(tmp_path):
    fake = tmp_path / "notes.wav"
    fake.write_text("this is not audio\n")
    with pytest.raises(AudioFormatError, match=r"notes\.wav: not a WAV file: expected a RIFF/WAVE header"):
        visemes_from_wav(fake, fps=25)


def test_missing_and_unsupported_files(tmp_path):
    with pytest.raises(AudioFormatError, match="cannot read the audio file"):
        read_wav(tmp_path / "absent.wav")
    adpcm = write_riff(tmp_path / "adpcm.wav", b"\x00" * 64, tag=2, channels=1, bits=4)
    with pytest.raises(AudioFormatError, match="unsupported sample format|bit samples"):
        read_wav(adpcm)
    empty = write_pcm(tmp_path / "empty.wav", np.zeros(0))
    with pytest.raises(AudioFormatError, match="no audio samples"):
        read_wav(empty)


def test_in_memory_samples_are_validated():
    with pytest.raises(AudioError, match=r"\(n,\) or \(n, channels\)"):
        audio_from_samples(np.zeros((2, 2, 2)), RATE)
    with pytest.raises(AudioError, match="sample_rate"):
        audio_from_samples(np.zeros(10), 0)
    with pytest.raises(AudioError, match="fps"):
        visemes_from_samples(np.zeros(RATE), RATE, fps=0)
    with pytest.raises(AudioError, match="no samples"):
        visemes_from_samples(np.zeros(0), RATE, fps=25)
    with pytest.raises(AudioError, match="VisemeSettings.intensity"):
        VisemeSettings(intensity=-1)
    ints = audio_from_samples(np.array([0, 16384, -32768], dtype=np.int16), RATE)
    np.testing.assert_allclose(ints.samples, [0.0, 0.5, -1.0])


# -- silence, noise, framing ---------------------------------------------------------------------


def test_silent_wav_gives_neutral_viseme(tmp_path):
    track = visemes_from_wav(write_pcm(tmp_path / "silence.wav", np.zeros(2 * RATE)), fps=25)
    assert track.n_frames == 50
    assert np.all(track.viseme[:, :2] == 0)
    assert not track.faps.any()
    assert not track.speech.any()


@pytest.mark.parametrize("level_dbfs", [-50.0, -30.0])
def test_noise_only_wav_gives_no_mouth_motion(tmp_path, level_dbfs):
    noise = 10 ** (level_dbfs / 20) * np.random.default_rng(3).standard_normal(2 * RATE)
    track = visemes_from_wav(write_pcm(tmp_path / "noise.wav", noise), fps=25)
    assert np.all(track.viseme[:, 0] == 0)
    assert not track.faps.any()


def test_n_frames_pads_and_trims():
    x = utterance(vowel(*A_VOWEL))
    default = visemes_from_samples(x, RATE, fps=25)
    assert default.n_frames == int(x.size / RATE * 25)
    longer = visemes_from_samples(x, RATE, fps=25, n_frames=60)
    shorter = visemes_from_samples(x, RATE, fps=25, n_frames=10)
    assert longer.n_frames == 60 and shorter.n_frames == 10
    np.testing.assert_array_equal(longer.viseme[: default.n_frames], default.viseme)
    np.testing.assert_array_equal(shorter.viseme, default.viseme[:10])
    assert np.all(longer.viseme[default.n_frames :, 0] == 0)
    assert not longer.faps[default.n_frames :].any()


@pytest.mark.parametrize("onset_s", [0.52, 0.57])
def test_frames_are_centred_on_k_over_fps(onset_s):
    # Frame k spans [k/fps - 0.5/fps, k/fps + 0.5/fps]: at 10 fps a vowel starting at 0.52 s or
    # 0.57 s first fills frame 6 (0.55-0.65 s); start-aligned frames would give frame 5.
    x = np.concatenate([silence(onset_s), vowel(*A_VOWEL, dur=0.6), silence(0.4)])
    track = visemes_from_samples(x, RATE, fps=10)
    np.testing.assert_allclose(track.times_s, np.arange(track.n_frames) / 10)
    assert np.flatnonzero(track.current)[0] == 6


# -- classification of synthetic speech ----------------------------------------------------------


@pytest.mark.parametrize(
    ("formants", "expected"),
    [((720, 1150), "A:"), ((580, 1900), "e"), ((330, 2200), "I"), ((560, 880), "Q"), ((330, 900), "U")],
)
def test_synthetic_vowels_by_formants(formants, expected):
    track = visemes_from_samples(utterance(vowel(*formants)), RATE, fps=25)
    assert majority(track) == expected, spoken(track)


def test_female_voice_is_formant_scaled():
    # F0 220 Hz and formants 17 % higher: still I, not e.
    track = visemes_from_samples(utterance(vowel(390, 2570, 3050, f0=220)), RATE, fps=25)
    assert majority(track) == "I", spoken(track)


@pytest.mark.parametrize(
    ("band", "amp", "expected"),
    [((4500, 7800), 0.1, "s z"), ((2200, 4000), 0.1, "tS dZ S"), ((1000, 7800), 0.01, "T D")],
)
def test_fricatives_between_vowels(band, amp, expected):
    rng = np.random.default_rng(1)
    x = utterance(vowel(*A_VOWEL, dur=0.25), band_noise(rng, 0.15, *band, amp), vowel(*A_VOWEL, dur=0.25))
    track = visemes_from_samples(x, RATE, fps=25)
    consonants = [v for v in spoken(track) if v != "A:"]
    assert consonants and max(set(consonants), key=consonants.count) == expected, spoken(track)


def test_nasal_murmur_between_vowels():
    x = utterance(
        vowel(*A_VOWEL, dur=0.25), vowel(250, 1200, 2500, dur=0.12, amp=0.09), vowel(*A_VOWEL, dur=0.25)
    )
    assert "n l" in spoken(visemes_from_samples(x, RATE, fps=25))


@pytest.mark.parametrize(
    ("burst_hz", "expected"), [((300, 1500), "p b m"), ((1800, 3000), "k g"), ((4000, 7500), "t d")]
)
def test_stop_closure_and_burst_place(burst_hz, expected):
    rng = np.random.default_rng(1)
    x = utterance(
        vowel(*A_VOWEL, dur=0.25),
        silence(0.08),
        band_noise(rng, 0.012, *burst_hz, 0.15),
        vowel(*A_VOWEL, dur=0.25),
    )
    track = visemes_from_samples(x, RATE, fps=25)
    consonants = set(spoken(track)) - {"A:"}
    assert consonants == {expected}, spoken(track)


# -- FAP 1 and mouth FAPs ------------------------------------------------------------------------


def test_mouth_table_shapes():
    jaw, t_lip, b_lip, stretch, _, push_t, push_b = MOUTH_SHAPES.T
    assert not MOUTH_SHAPES[VISEME["none"]].any()
    assert jaw[VISEME["p b m"]] == 0 and t_lip[VISEME["p b m"]] > 0 and b_lip[VISEME["p b m"]] > 0
    assert jaw[VISEME["A:"]] == jaw.max()
    assert stretch[VISEME["e"]] > 0 and stretch[VISEME["I"]] > 0
    for rounded in ("Q", "U"):
        assert stretch[VISEME[rounded]] < 0 and push_t[VISEME[rounded]] > 0 and push_b[VISEME[rounded]] > 0


def test_blend_ramps_from_the_previous_viseme():
    x = utterance(vowel(*A_VOWEL, dur=0.3), vowel(330, 2200, dur=0.3))
    track = visemes_from_samples(x, RATE, fps=100)
    select1, select2, blend, define = track.viseme.T
    changes = np.flatnonzero(select1[1:] != select1[:-1]) + 1
    assert changes.size >= 2
    for k in changes:
        assert select2[k] == select1[k - 1]
        assert blend[k] < 63
    assert blend.min() >= 0 and blend.max() == 63 and not define.any()
    steady = np.flatnonzero(select1 == VISEME["A:"])
    assert np.all(blend[steady[-5:]] == 63)


def test_mouth_faps_follow_the_visemes():
    x = utterance(vowel(*A_VOWEL), vowel(330, 2200), vowel(330, 900))
    track = visemes_from_samples(x, RATE, fps=25)
    steady = track.viseme[:, 2] == 63
    jaw = track.faps[:, 2]
    stretch = track.faps[:, 52]
    push = track.faps[:, 16]
    at = {name: steady & (track.current == VISEME[name]) for name in ("A:", "I", "U")}
    assert all(mask.any() for mask in at.values()), spoken(track)
    assert jaw[at["A:"]].mean() > jaw[at["I"]].mean() > 0
    assert stretch[at["I"]].min() > 0 and stretch[at["U"]].max() < 0 and push[at["U"]].min() > 0
    np.testing.assert_array_equal(track.faps[:, 5], track.faps[:, 52])  # inner = outer corner
    assert not track.faps[~track.mask].any()
    assert set(np.flatnonzero(track.mask[0]) + 1) == {1, *MOUTH_FAP_IDS}


@pytest.mark.shared
def test_mouth_faps_stay_in_range_and_within_the_rig(shared_data):
    from retarget.avatar import load_avatar
    from retarget.fba.conversion import fba_map

    track = visemes_from_wav(shared_data / "fba" / "xface" / "sample.wav", fps=25)
    for fap_id in MOUTH_FAP_IDS:
        spec = FAPS[fap_id - 1]
        values = track.faps[:, fap_id - 1]
        assert spec.i_range_min <= values.min() and values.max() <= spec.i_range_max, spec.name
    fmap = fba_map(load_avatar())
    q = fmap.avatar.rest_qpos
    for values, mask in zip(track.faps, track.mask, strict=True):
        fmap.apply_faps(values, mask, q)
        assert not fmap.clip(q.copy()).any()


def test_fap_animation_round_trip(tmp_path):
    track = visemes_from_samples(utterance(vowel(*A_VOWEL), vowel(330, 900)), RATE, fps=25)
    anim = track.to_fap_animation(name="speech")
    assert anim.kind == "fap" and anim.version == "2.1" and anim.fps == 25
    assert anim.mask[:, 0].all()
    back = read_fap(write_fap(anim, tmp_path / "speech.fap"))
    np.testing.assert_array_equal(back.viseme, track.viseme)
    np.testing.assert_array_equal(back.values[:, 2:], track.faps[:, 2:])
    np.testing.assert_array_equal(back.mask, track.mask)


# -- the shared speech files ---------------------------------------------------------------------


@pytest.mark.shared
@pytest.mark.parametrize("fps", [25.0, 100.0])
def test_north_wind_agrees_with_the_textgrid(shared_data, fps):
    result = load_eval_script().evaluate_north_wind(shared_data, fps)
    assert result["exact"] >= NORTH_WIND_EXACT_MIN[fps], result
    assert result["coarse"] >= NORTH_WIND_COARSE_MIN[fps], result
    assert abs(result["onset_error_s"]) <= ONSET_ERROR_MAX_S, result
    if fps == 100.0:
        assert result["boundary_median_s"] <= BOUNDARY_MEDIAN_MAX_S, result


@pytest.mark.shared
def test_textgrid_reader_and_phoneme_map(shared_data, tmp_path):
    ev = load_eval_script()
    tiers = ev.read_textgrid(shared_data / "speech" / "the_north_wind_and_the_sun.TextGrid")
    tier = ev.phoneme_tier(tiers)
    assert len(tier) == 16 and tier[1].label == "ð" and tier[-1].end_s == pytest.approx(1.2833, abs=1e-4)
    assert [ev.viseme_of(iv.label) for iv in tier[:6]] == [0, 3, 11, 8, 13, 3]
    short = tmp_path / "short.TextGrid"
    short.write_text(
        'File type = "ooTextFile"\nObject class = "TextGrid"\n\n0\n1\n<exists>\n1\n'
        '"IntervalTier"\n"phones"\n0\n1\n2\n0\n0.4\n"p"\n0.4\n1\n"a"\n'
    )
    assert [(iv.label, iv.end_s) for iv in ev.read_textgrid(short)["phones"]] == [("p", 0.4), ("a", 1.0)]


@pytest.mark.shared
def test_xface_open_jaw_correlates_with_the_real_fap_files(shared_data):
    results = load_eval_script().evaluate_xface(shared_data)
    assert len(results) == 8
    for name, r in results.items():
        assert r["r"] >= XFACE_JAW_CORRELATION_MIN, (name, r)
        assert r["r_speech"] >= XFACE_JAW_IN_SPEECH_MIN, (name, r)
        assert abs(r["lag"]) <= XFACE_BEST_LAG_MAX, (name, r)


@pytest.mark.shared
def test_eval_script_prints_its_table(shared_data):
    result = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "eval_visemes.py"), "--data", str(shared_data)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert "North Wind and the Sun vs TextGrid" in result.stdout
    assert "open_jaw (FAP 3) correlation" in result.stdout
