"""Tests of retarget.behaviours.microphone and retarget.behaviours.live_visemes: live speech to visemes."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from retarget.behaviours.audio import Audio, AudioError, analyse
from retarget.behaviours.live_visemes import LiveViseme, LiveVisemes, MicrophoneVisemes, replay_live
from retarget.behaviours.microphone import OPEN_TIMEOUT_S, Microphone, parse_device
from retarget.behaviours.visemes import MOUTH_FAP_IDS, MOUTH_SHAPES, VisemeSettings, visemes_from_audio

RATE = 16000
FPS = 25.0
JAW = 2  # FAP 3 open_jaw, index id - 1
SILENCE = "lavfi:anullsrc=r=16000:cl=mono"
SINE_HZ = 200.0
SINE = f"lavfi:sine=frequency={SINE_HZ:g}:sample_rate=16000"  # amplitude 1/8
ERROR_SLACK_S = 1.0  # an unopenable device fails within the open timeout plus this [s]
# A device stuck opening is killed at the timeout, not terminated with 0.5 s grace: below the grace [s].
KILL_SLACK_S = 0.45
# Incremental features vs analyse() of the whole capture at the same frames: the spectral ones
# are exact; voicing measured 1e-6 median, 0.007 max (a window one LPC sample off: 6e-4, 0.05).
VOICING_MEDIAN_TOL = 1e-4
VOICING_MAX_TOL = 0.02

# Live (fed frame by frame, 25 fps, default 0.4 s window, 60 ms delay) vs offline visemes of the
# same 16 kHz capture. Measured (2026-12-14, by hand) 0.88 class agreement and 0.98 open_jaw
# correlation on the_north_wind_and_the_sun.wav (also 0.78 / 0.91 on sr_english.wav, 0.89 / 0.97
# on xface sample.wav); thresholds = measured - margin.
NORTH_WIND_CLASS_AGREEMENT_MIN = 0.70
NORTH_WIND_JAW_CORRELATION_MIN = 0.85


# -- helpers -------------------------------------------------------------------------------------


def drive(live: LiveVisemes, samples: np.ndarray, *, fps: float = FPS) -> list[LiveViseme]:
    """Feed ``samples`` (at RATE) to ``live`` one video frame at a time, as the run loop does."""
    assert live.fps == fps
    return replay_live(live, Audio(samples, RATE))


def vowel(duration_s: float, *, f0_hz: float = 120.0, level: float = 0.3, seed: int = 0) -> np.ndarray:
    """A steady open vowel (A:, F1 700 Hz, F2 1200 Hz) as a sum of harmonics under three formants."""
    t = np.arange(round(duration_s * RATE)) / RATE
    freqs = f0_hz * np.arange(1, int(5000 / f0_hz))
    gain = 1.0 / freqs  # source tilt
    for formant_hz in (700.0, 1200.0, 2500.0):
        gain = gain / np.abs(1 - (freqs / formant_hz) ** 2 + 1j * freqs * 80.0 / formant_hz**2)
    phases = np.random.default_rng(seed).uniform(0, 2 * np.pi, freqs.size)
    x = (gain * np.sin(2 * np.pi * freqs * t[:, None] + phases)).sum(axis=1)
    return level * x / np.abs(x).max()


def noise(duration_s: float, *, rms: float = 0.003, seed: int = 1) -> np.ndarray:
    """White noise (0.003 rms = -50 dBFS)."""
    return rms * np.random.default_rng(seed).standard_normal(round(duration_s * RATE))


def microphone_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("microphone-")]


@pytest.fixture(scope="module")
def north_wind(shared_data: Path) -> Audio:
    """the_north_wind_and_the_sun.wav as captured: through ffmpeg at 16 kHz, read unpaced."""
    wav = shared_data / "speech" / "the_north_wind_and_the_sun.wav"
    with Microphone(f"file:{wav}", realtime=False) as mic:
        assert mic.wait(5.0), "ffmpeg did not finish reading the file"
        assert not mic.running
        return mic.latest(10.0)


# -- capture -------------------------------------------------------------------------------------


def test_silence_capture_gives_the_neutral_mouth():
    with Microphone(SILENCE) as mic:
        mouth = MicrophoneVisemes(mic, FPS)
        frames = []
        for _ in range(round(1.0 * FPS)):
            frames.append(mouth.frame_now())
            time.sleep(1.0 / FPS)
        assert mic.time_s > 0.5  # real audio came in, paced
    assert any(f.status == "silence" for f in frames), [f.status for f in frames]
    assert {f.status for f in frames} <= {"waiting", "silence"}
    for frame in frames:
        assert frame.viseme[0] == 0 and frame.viseme[1] == 0
        assert frame.faps[JAW] == 0.0
        assert np.all(frame.faps == 0.0)
        assert frame.mask[0] and frame.mask[[i - 1 for i in MOUTH_FAP_IDS]].all()
        assert frame.mask.sum() == 1 + len(MOUTH_FAP_IDS)


def test_steady_noise_capture_never_moves_the_mouth():
    with Microphone("lavfi:anoisesrc=r=16000:a=0.02:c=pink:seed=3", realtime=False) as mic:
        while mic.samples_received < 2 * RATE:
            time.sleep(0.01)
        audio = mic.latest(2.0)
    frames = drive(LiveVisemes(FPS), audio.samples)
    assert all(f.status in ("waiting", "silence") for f in frames), [f.status for f in frames]
    assert max(float(np.abs(f.faps).max()) for f in frames) == 0.0


def test_file_capture_live_visemes_agree_with_offline(north_wind: Audio):
    audio = north_wind
    assert audio.sample_rate == RATE
    assert audio.duration_s == pytest.approx(1.283, abs=0.01)  # the whole file, resampled to 16 kHz
    offline = visemes_from_audio(audio, fps=FPS)
    live = drive(LiveVisemes(FPS), audio.samples)
    assert len(live) == offline.n_frames
    np.testing.assert_allclose([f.time_s for f in live], offline.times_s, atol=1e-9)
    live_class = np.array([f.viseme[0] for f in live])
    live_jaw = np.array([f.faps[JAW] for f in live])
    agreement = float(np.mean(live_class == offline.current))
    correlation = float(np.corrcoef(live_jaw, offline.faps[:, JAW])[0, 1])
    assert agreement >= NORTH_WIND_CLASS_AGREEMENT_MIN, (agreement, live_class, offline.current)
    assert correlation >= NORTH_WIND_JAW_CORRELATION_MIN, (correlation, live_jaw, offline.faps[:, JAW])
    assert {f.status for f in live} >= {"silence", "speech"}


def test_live_features_are_the_offline_features(north_wind: Audio):
    offline = analyse(north_wind)
    live = LiveVisemes(FPS)
    voicing_diff = []
    width = round(live.window_s * RATE)
    for k in range(0, north_wind.samples.size - width, RATE // 10):  # every 100 ms
        end = k + width
        live.update(Audio(north_wind.samples[k:end], RATE), end / RATE)
        feats = live.features
        frames = np.rint(feats.times_s / 0.01).astype(int)
        assert frames.size >= round(0.3 / 0.01)
        for name in ("energy_db", "zcr", "centroid_hz", "band_db"):
            np.testing.assert_allclose(getattr(feats, name), getattr(offline, name)[frames], atol=1e-9)
        voiced = offline.voicing[frames] >= 0.5
        np.testing.assert_allclose(feats.f0_hz[voiced], offline.f0_hz[frames][voiced], atol=1.0)
        voicing_diff.append(np.abs(feats.voicing - offline.voicing[frames]))
    diff = np.concatenate(voicing_diff)
    assert np.median(diff) <= VOICING_MEDIAN_TOL
    assert diff.max() <= VOICING_MAX_TOL


@pytest.mark.timing
def test_file_capture_paced_at_real_time(shared_data: Path):
    """ffmpeg paces the file (a real process, so a real clock): the audio time shown advances as
    the wall clock does, frame by frame, however slowly a busy machine runs this loop."""
    wav = shared_data / "speech" / "the_north_wind_and_the_sun.wav"
    start = time.perf_counter()
    frames, walls = [], []
    with Microphone(f"file:{wav}") as mic:
        mouth = MicrophoneVisemes(mic, FPS)
        while mic.running and time.perf_counter() - start < 20.0:
            frames.append(mouth.frame_now())
            walls.append(time.perf_counter())
            time.sleep(1.0 / FPS)
        elapsed = time.perf_counter() - start
        received_s = mic.time_s
    assert received_s == pytest.approx(1.283, abs=0.01)
    assert elapsed > 0.9 * received_s  # paced at real time from the start, never faster
    speech = [f for f in frames if f.status == "speech"]
    assert len(speech) >= 3, [f.status for f in frames]
    assert max(f.faps[JAW] for f in speech) > 100.0
    shown = [
        (f.time_s, wall) for f, wall in zip(frames, walls, strict=True) if f.status in ("silence", "speech")
    ]
    times, wall = np.array(shown).T
    assert np.all(np.diff(times) >= 0)
    # Audio comes 10 ms at a time: between two frames the audio shown advances by the wall time
    # that passed (one frame period on an idle machine, more on a busy one).
    assert np.median(np.abs(np.diff(times) - np.diff(wall))) < 0.03


@pytest.mark.timing
def test_unopenable_device_fails_with_one_clear_line():
    start = time.perf_counter()
    with pytest.raises(
        AudioError, match=r"^no microphone: ffmpeg could not open oss:/dev/nonexistent: .*No such"
    ):
        Microphone("oss:/dev/nonexistent")
    assert time.perf_counter() - start < OPEN_TIMEOUT_S + ERROR_SLACK_S
    with pytest.raises(AudioError) as info:
        Microphone("oss:/dev/nonexistent")
    assert "\n" not in str(info.value)
    assert not microphone_threads()


@pytest.mark.timing
def test_pulse_without_a_sound_server_fails_clearly():
    runtime = os.environ.get("XDG_RUNTIME_DIR", "")
    if os.environ.get("PULSE_SERVER") or (runtime and Path(runtime, "pulse", "native").exists()):
        pytest.skip("a PulseAudio/PipeWire server is running here: pulse:default would open")
    start = time.perf_counter()
    with pytest.raises(
        AudioError, match=r"^no microphone: ffmpeg could not open pulse:default: .*sound server"
    ):
        Microphone("pulse:default")
    assert time.perf_counter() - start < OPEN_TIMEOUT_S + ERROR_SLACK_S


@pytest.mark.timing
def test_device_without_audio_times_out(tmp_path: Path):
    fifo = tmp_path / "never_written"
    os.mkfifo(fifo)  # ffmpeg blocks opening it (and ignores SIGTERM meanwhile)
    start = time.perf_counter()
    with pytest.raises(AudioError, match=r"no microphone: file:.*never_written gave no audio within 0\.5 s"):
        Microphone(f"file:{fifo}", open_timeout_s=0.5)
    assert time.perf_counter() - start < 0.5 + KILL_SLACK_S
    assert not microphone_threads()


@pytest.mark.parametrize(
    ("device", "message"),
    [
        ("default", r"must be FORMAT:INPUT \(e\.g\. pulse:default.*got 'default'"),
        ("", r"must be FORMAT:INPUT"),
        ("no such:x", r"must be FORMAT:INPUT"),
        ("nosuchformat:x", r"unknown audio input format 'nosuchformat'.*this ffmpeg reads: file, .*lavfi"),
        ("pulse:", r"names no input after 'pulse:'"),
        ("file:/nonexistent/speech.wav", r"no such audio file '/nonexistent/speech\.wav'"),
    ],
)
def test_malformed_device_raises(device: str, message: str):
    with pytest.raises(AudioError, match=message):
        parse_device(device)
    with pytest.raises(AudioError, match=message):
        Microphone(device)


def test_bad_capture_options_raise():
    with pytest.raises(AudioError, match="buffer_s must be a positive time"):
        Microphone(SILENCE, buffer_s=0.0)
    with pytest.raises(AudioError, match="sample_rate must be a whole rate"):
        Microphone(SILENCE, sample_rate=100)


def test_memory_stays_bounded_and_the_ring_keeps_order():
    buffer_s = 0.2503  # 4005 samples: ffmpeg's 10 ms pieces (160) straddle the ring's end
    with Microphone(SINE, buffer_s=buffer_s, realtime=False) as mic:
        while mic.samples_received < 8 * buffer_s * RATE:
            time.sleep(0.005)
        audio, end_s = mic.snapshot(5.0)
        assert mic.buffer_s == pytest.approx(buffer_s, abs=0.5 / RATE)
        assert mic.buffered_s <= mic.buffer_s
        assert end_s >= 8 * buffer_s
    assert audio.samples.size == round(buffer_s * RATE)
    # The oldest-to-newest order across the ring's wrap: a sine without a discontinuity.
    step_max = 2 * np.pi * SINE_HZ / RATE / 8 + 2 / 32768  # slope bound of a 1/8 sine + 2 LSB
    assert np.abs(np.diff(audio.samples)).max() <= step_max
    assert np.abs(audio.samples).max() == pytest.approx(1 / 8, abs=0.002)


def test_latest_before_enough_audio_returns_what_there_is():
    with Microphone(SILENCE, buffer_s=10.0) as mic:
        audio = mic.latest(60.0)
        assert audio.samples.size <= mic.samples_received
        assert audio.samples.size < 60 * RATE
        window, end_s = mic.snapshot(60.0)  # everything received so far, up to the ring's size
        assert window.samples.size == min(round(end_s * RATE), round(mic.buffer_s * RATE))


def test_close_stops_ffmpeg():
    mic = Microphone(SILENCE)
    pid = mic.pid
    assert mic.running
    os.kill(pid, 0)  # alive
    mic.close()
    assert not mic.running
    with pytest.raises(ProcessLookupError):  # ended and reaped
        os.kill(pid, 0)
    assert not microphone_threads()
    mic.close()  # idempotent
    with Microphone(SILENCE) as other:
        pid = other.pid
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_stream_end_relaxes_the_mouth(shared_data: Path):
    wav = shared_data / "speech" / "the_north_wind_and_the_sun.wav"
    with Microphone(f"file:{wav}", realtime=False) as mic:
        mic.wait(5.0)
        mouth = MicrophoneVisemes(mic, FPS)
        # the mouth open on a vowel (after a noise floor to measure it against), as the stream ends
        spoken = drive(mouth.live, np.concatenate([noise(1.0), vowel(1.5) + noise(1.5, seed=2)]))
        assert spoken[-1].status == "speech" and spoken[-1].faps[JAW] > 0
        frames = [mouth.frame_now() for _ in range(10)]
    assert all(f.status == "ended" for f in frames)
    jaw = [f.faps[JAW] for f in frames]
    assert jaw[0] > 0 and np.all(np.diff(jaw) <= 0)  # it relaxes, it does not snap shut
    assert np.all(frames[-1].faps == 0.0)


# -- live visemes (synthetic audio) ---------------------------------------------------------------


def test_running_floor_keeps_a_long_vowel_speech():
    """A window inside a steady vowel is not the noise floor: the floor heard before is kept."""
    x = np.concatenate([noise(1.0), vowel(1.5) + noise(1.5, seed=2), noise(1.0, seed=3)])
    live = LiveVisemes(FPS)
    frames = drive(live, x)
    ramp = round(live.settings.transition_s * FPS)
    inside = frames[round(1.0 * FPS) + ramp + 1 : round(2.5 * FPS) - 1]
    assert all(f.status == "speech" and f.viseme[0] == 10 for f in inside), [int(f.viseme[0]) for f in inside]
    assert min(f.faps[JAW] for f in inside) > 300.0
    assert live.noise_floor_db < -45.0  # the noise's level, not the vowel's
    assert all(f.faps[JAW] == 0.0 for f in frames[: round(0.9 * FPS)])
    assert frames[-1].faps[JAW] == 0.0


def test_seeded_floor_for_speech_from_the_first_window():
    x = vowel(1.0) + noise(1.0)
    unseeded = drive(LiveVisemes(FPS), x)
    seeded = drive(LiveVisemes(FPS, floor_db=-55.0), x)
    assert all(f.faps[JAW] == 0.0 for f in unseeded)  # its floor is the vowel: documented
    assert all(f.faps[JAW] > 300.0 for f in seeded[4:])


def test_mouth_never_jumps():
    x = np.concatenate(
        [noise(0.5), vowel(0.4), noise(0.3, seed=4), vowel(0.3, f0_hz=200.0), noise(0.5, seed=5)]
    )
    settings = VisemeSettings(transition_s=0.08)
    live = LiveVisemes(FPS, settings=settings)
    frames = drive(live, x)
    faps = np.array([f.faps for f in frames])
    ramp = round(settings.transition_s * FPS)
    full_range = np.abs(MOUTH_SHAPES).max(axis=0).max() * 1.3  # LOUDNESS_MAX
    assert np.abs(np.diff(faps, axis=0)).max() <= full_range / ramp + 1e-9
    blends = np.array([f.viseme[2] for f in frames])
    changes = np.flatnonzero(np.diff([f.viseme[0] for f in frames])) + 1
    assert changes.size >= 2
    for k in changes:  # FAP 1 blend ramps 0 -> 63 over transition_s after each change
        assert blends[k] == round(63 / ramp)
    offline = visemes_from_audio(Audio(x, RATE), fps=FPS, settings=settings)
    assert np.abs(np.diff(offline.faps[:, JAW])).max() > np.abs(np.diff(faps[:, JAW])).max()


def test_waiting_until_the_delay_has_passed():
    live = LiveVisemes(FPS)
    first = live.update(Audio(vowel(0.02), RATE), 0.02)
    assert first.status == "waiting"
    assert np.all(first.faps == 0.0)
    assert first.viseme.tolist() == [0, 0, 63, 0]


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"delay_s": 0.01}, r"delay_s must be in \[0\.050, 1\] s at 25 fps"),
        ({"window_s": 0.1}, r"window_s must be at least"),
        ({"window_s": float("nan")}, r"window_s must be at least"),
    ],
)
def test_bad_live_options_raise(options: dict, message: str):
    with pytest.raises(AudioError, match=message):
        LiveVisemes(FPS, **options)


def test_window_before_the_stream_raises():
    with pytest.raises(AudioError, match="cannot end at 0.100 s of the stream"):
        LiveVisemes(FPS).update(Audio(np.zeros(RATE), RATE), 0.1)


def test_no_new_audio_shows_the_same_frame_one_step_on():
    x = np.concatenate([noise(0.5), vowel(0.5)])
    live = LiveVisemes(FPS, settings=VisemeSettings(transition_s=0.12))  # a 3-frame ramp
    width = round(live.window_s * RATE)
    for k in range(round(0.9 * FPS)):
        end = round((k / FPS + live.delay_s) * RATE)
        window = Audio(x[max(0, end - width) : end], RATE)
        first = live.update(window, end / RATE)
        if first.viseme[0] != 0:
            break
    assert first.viseme[0] == 10 and first.viseme[2] < 63, first
    again = live.update(window, end / RATE)  # the video loop ran ahead of the audio
    assert again.time_s == first.time_s and again.status == first.status == "speech"
    assert again.viseme[0] == 10
    assert again.viseme[2] > first.viseme[2]  # the blend ramp goes on
    assert again.faps[JAW] > first.faps[JAW] > 0.0


def test_live_run_moves_the_lips_from_a_paced_capture_and_stops_it(tmp_path, shared_data):
    """The run loop with a microphone layer: a file paced in real time stands in for the device."""
    from retarget.avatar import load_avatar
    from retarget.fba import read_fap
    from retarget.run import BehaviourLayers, run

    avatar = load_avatar()
    speech = shared_data / "fba" / "xface" / "sample.wav"
    layers = BehaviourLayers(avatar, microphone=f"file:{speech}")
    microphone = layers._microphone
    assert microphone is not None and microphone.running
    video_fps = 29.97  # head_nodding.mp4; pace the loop like a live camera

    def pace(time_s: float, qpos) -> None:  # noqa: ANN001
        time.sleep(1.0 / video_fps)

    result = run(
        shared_data / "video" / "head_nodding.mp4",
        tmp_path / "run",
        render=False,
        max_frames=75,
        behaviour_layers=layers,
        on_frame=pace,
    )
    assert not microphone.running  # run() closed the layers
    fap = read_fap(result.out_dir / "animation.fap")
    jaw = fap.values[:, JAW]
    assert (jaw > 0).sum() >= 10, jaw  # speech opened the mouth on many frames
    assert np.abs(np.diff(jaw)).max() < np.abs(jaw).max()  # the step limit: no jump to full open


def test_microphone_option_errors_are_one_line(tmp_path):
    from cli_helpers import assert_one_line_error, run_cli

    result = run_cli("run", str(tmp_path / "clip.mp4"), "--microphone", "--out", str(tmp_path / "o"))
    assert_one_line_error(result, "--microphone needs --camera")
    out = str(tmp_path / "o")
    result = run_cli("run", "--camera", "0", "--microphone", "oss:/dev/nonexistent", "--out", out)
    assert_one_line_error(result, "microphone.*oss:/dev/nonexistent")


def test_threshold_before_any_audio_is_that_of_the_known_floor():
    """threshold_db is floor + vad_margin_db (at least silence_dbfs) from the start, as documented."""
    assert LiveVisemes(FPS, floor_db=-40.0).threshold_db == -30.0
    assert LiveVisemes(FPS, floor_db=-80.0).threshold_db == -60.0  # silence_dbfs
    assert LiveVisemes(FPS).threshold_db == -60.0  # no floor known yet
    live = LiveVisemes(FPS, floor_db=-40.0)
    drive(live, vowel(0.5) + noise(0.5))
    s = live.settings
    assert live.threshold_db == max(live.noise_floor_db + s.vad_margin_db, s.silence_dbfs)
    live.reset()  # a new stream starts again from the known floor
    assert live.threshold_db == -30.0
