"""Live speech in: microphone capture through ffmpeg.

:class:`Microphone` runs the ffmpeg binary of the ``imageio-ffmpeg`` package as a subprocess
that writes mono 16-bit PCM to a pipe; a daemon thread copies it into a ring buffer of
``buffer_s`` seconds and counts the samples received, so the stream time is known.
A device is ``FORMAT:INPUT``, given to ffmpeg as ``-f FORMAT -i INPUT``: ``pulse:default``
(PulseAudio or PipeWire), ``oss:/dev/dsp``, ``openal:``, ``lavfi:sine=frequency=220`` (a
synthetic source), or ``file:PATH`` (an audio file played at real time, for demos and tests).
:mod:`retarget.behaviours.live_visemes` turns the captured audio into visemes frame by frame.
"""

from __future__ import annotations

import collections
import logging
import math
import os
import re
import subprocess
import threading
import time
import weakref
from functools import lru_cache
from pathlib import Path

import numpy as np
import numpy.typing as npt

from retarget.behaviours.audio import (
    Audio,
    AudioError,
    audio_from_samples,
)

logger = logging.getLogger(__name__)

AUDIO_INPUT_FORMATS = ("alsa", "pulse", "oss", "openal", "jack", "sndio", "lavfi", "avfoundation", "dshow")
"""ffmpeg input devices that capture audio (those this ffmpeg build has are offered)."""
OPEN_TIMEOUT_S = 3.0
"""Time a device has to deliver its first samples [s]."""
CHUNK_S = 0.01
"""ffmpeg writes the audio in pieces of this length (files and lavfi sources packet 64 ms) [s]."""
_READ_BYTES = 8192
_HINTS = {
    "pulse": "is a PulseAudio or PipeWire sound server running?",
    "oss": "is there an OSS device such as /dev/dsp?",
    "alsa": "'arecord -l' lists the capture devices",
}


# -- capture -------------------------------------------------------------------------------------


@lru_cache(maxsize=4)
def _input_formats(ffmpeg: str) -> tuple[str, ...]:
    """The audio input devices of this ffmpeg build (``ffmpeg -devices``), with ``file``."""
    try:
        listing = subprocess.run(
            [ffmpeg, "-hide_banner", "-devices"], capture_output=True, text=True, timeout=10, check=False
        ).stdout
    except (OSError, subprocess.SubprocessError) as err:
        raise AudioError(f"cannot run ffmpeg ({ffmpeg}): {err}") from err
    found: set[str] = set()
    for line in listing.splitlines():
        match = re.match(r"^\s*D[E ]?\s+(\S+)", line)
        if match:
            found.update(match.group(1).split(","))
    return ("file", *sorted(found & set(AUDIO_INPUT_FORMATS)))


def _ffmpeg_exe() -> str:
    try:
        import imageio_ffmpeg

        return str(imageio_ffmpeg.get_ffmpeg_exe())
    except (ImportError, RuntimeError) as err:
        raise AudioError(f"no ffmpeg for microphone input: install imageio-ffmpeg ({err})") from err


def parse_device(device: str, *, ffmpeg: str | None = None) -> tuple[str, str]:
    """Split a ``FORMAT:INPUT`` device string and check the format.

    Returns:
        (format, input); the format is ``file`` for an audio file.

    Raises:
        AudioError: no colon, an empty part, a format this ffmpeg cannot capture from, or a
            ``file:`` that does not exist.
    """
    fmt, sep, target = str(device).partition(":")
    examples = "e.g. pulse:default, oss:/dev/dsp, lavfi:sine=frequency=220, file:speech.wav"
    if not sep or not re.fullmatch(r"[A-Za-z0-9_]+", fmt):
        raise AudioError(f"microphone device must be FORMAT:INPUT ({examples}), got {device!r}")
    formats = _input_formats(ffmpeg or _ffmpeg_exe())
    if fmt not in formats:
        raise AudioError(
            f"unknown audio input format {fmt!r} in microphone device {device!r}; "
            f"this ffmpeg reads: {', '.join(formats)}"
        )
    if fmt == "file" and not Path(target).exists():
        raise AudioError(f"microphone device {device!r}: no such audio file {target!r}")
    if fmt not in ("file", "openal") and not target:
        raise AudioError(f"microphone device {device!r} names no input after '{fmt}:' ({examples})")
    return fmt, target


def _stop_process(process: subprocess.Popen[bytes], grace_s: float = 0.5) -> None:
    """Terminate ffmpeg, and kill it after ``grace_s`` [s] (it ignores SIGTERM while it opens a device)."""
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


class Microphone:
    """Mono 16-bit audio captured by ffmpeg into a bounded ring buffer.

    Args:
        device: ``FORMAT:INPUT`` (see the module docstring), e.g. ``pulse:default``.
        sample_rate: rate ffmpeg resamples to [Hz].
        buffer_s: audio kept [s]; older samples are dropped (memory: 2 bytes per sample).
        open_timeout_s: time the device has to deliver its first samples [s].
        realtime: pace ``file:`` and ``lavfi:`` sources at real time (ffmpeg's ``arealtime``
            filter); False reads them as fast as ffmpeg can (tests).
        ffmpeg: the ffmpeg binary (default: imageio-ffmpeg's).

    Raises:
        AudioError: a malformed device string, or the device cannot be opened or gives no audio
            within ``open_timeout_s``; the message carries ffmpeg's own reason.
    """

    def __init__(
        self,
        device: str = "pulse:default",
        *,
        sample_rate: int = 16000,
        buffer_s: float = 10.0,
        open_timeout_s: float = OPEN_TIMEOUT_S,
        realtime: bool = True,
        ffmpeg: str | None = None,
    ) -> None:
        if not (isinstance(sample_rate, (int, np.integer)) and 4000 <= sample_rate <= 192000):
            raise AudioError(f"sample_rate must be a whole rate in [4000, 192000] Hz, got {sample_rate!r}")
        for name, value in (("buffer_s", buffer_s), ("open_timeout_s", open_timeout_s)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise AudioError(f"{name} must be a positive time [s], got {value!r}")
        exe = ffmpeg or _ffmpeg_exe()
        fmt, target = parse_device(device, ffmpeg=exe)
        self.device = str(device)
        self.sample_rate = int(sample_rate)
        self._ring = np.zeros(max(1, round(buffer_s * sample_rate)), dtype=np.int16)
        self._received = 0
        self._lock = threading.Lock()
        self._first = threading.Event()
        self._ended = threading.Event()
        self._stderr: collections.deque[str] = collections.deque(maxlen=20)
        # Files and lavfi sources are paced by the filter graph, 10 ms at a time (ffmpeg's -re
        # paces whole input packets: 64 ms bursts).
        pace = ",arealtime" if realtime and fmt in ("file", "lavfi") else ""
        source = ["-i", target] if fmt == "file" else ["-f", fmt, "-i", target]
        chunk = max(1, round(CHUNK_S * self.sample_rate))  # even delivery, whatever the source's packets
        command = [
            exe, "-hide_banner", "-nostdin", "-loglevel", "error", *source,
            "-vn", "-af", f"aresample={self.sample_rate},asetnsamples=n={chunk}:p=0{pace}",
            "-ac", "1", "-ar", str(self.sample_rate), "-f", "s16le", "-flush_packets", "1", "pipe:1",
        ]  # fmt: skip
        logger.debug("microphone: %s", " ".join(command))
        try:
            self._process = subprocess.Popen(
                command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0
            )
        except OSError as err:
            raise AudioError(f"no microphone: cannot run ffmpeg ({exe}): {err.strerror}") from err
        self._finalizer = weakref.finalize(self, _stop_process, self._process)
        self._threads = [
            threading.Thread(target=self._read_audio, name="microphone-audio", daemon=True),
            threading.Thread(target=self._read_errors, name="microphone-stderr", daemon=True),
        ]
        for thread in self._threads:
            thread.start()
        self._wait_for_audio(float(open_timeout_s))

    def _wait_for_audio(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not (self._first.is_set() or self._ended.is_set()) and time.monotonic() < deadline:
            self._first.wait(0.01)
        if self._first.is_set():
            return
        ended = self._ended.is_set()
        if not ended:  # stuck opening the device: no grace
            self._process.kill()
        self.close()
        detail = self.error_detail()
        hint = _HINTS.get(self.device.partition(":")[0])
        if ended:
            raise AudioError(
                f"no microphone: ffmpeg could not open {self.device}: {detail or 'no audio'}"
                + (f" ({hint})" if hint else "")
            )
        raise AudioError(
            f"no microphone: {self.device} gave no audio within {timeout_s:.1f} s"
            + (f": {detail}" if detail else "")
        )

    def _read_audio(self) -> None:
        stdout = self._process.stdout
        if stdout is None:  # not with Popen(stdout=PIPE)
            return
        fd, odd = stdout.fileno(), b""
        try:
            while True:
                data = os.read(fd, _READ_BYTES)
                if not data:
                    break
                data = odd + data
                odd = data[len(data) & ~1 :]
                if len(data) >= 2:
                    self._append(np.frombuffer(data[: len(data) & ~1], dtype="<i2"))
        except (OSError, ValueError):  # the pipe closed under us by close()
            pass
        finally:
            self._ended.set()
        if not self._finalizer.alive:
            return
        code = self._process.wait()
        if self._first.is_set() and not self.device.startswith("file:"):
            logger.warning(
                "microphone %s stopped (ffmpeg exit %d): %s", self.device, code, self.error_detail()
            )

    def _read_errors(self) -> None:
        stderr = self._process.stderr
        if stderr is None:
            return
        try:
            for raw in iter(stderr.readline, b""):
                line = raw.decode("utf-8", "replace").strip()
                if line:
                    self._stderr.append(line)
        except (OSError, ValueError):
            pass

    def _append(self, samples: npt.NDArray[np.int16]) -> None:
        size = self._ring.size
        with self._lock:
            if samples.size >= size:  # the newest fill the ring, ending where the next will go
                self._ring[:] = np.roll(samples[-size:], (self._received + samples.size) % size)
            else:
                start = self._received % size
                first = min(samples.size, size - start)
                self._ring[start : start + first] = samples[:first]
                self._ring[: samples.size - first] = samples[first:]
            self._received += samples.size
        self._first.set()

    def error_detail(self) -> str:
        """The error lines of ffmpeg, shortened to one line ("" when it said nothing)."""
        lines = [re.sub(r"^\[[^\]]*\]\s*", "", line) for line in list(self._stderr)]
        useful = [line for line in lines if not line.startswith("Error opening input file")] or lines
        return "; ".join(dict.fromkeys(useful))

    @property
    def samples_received(self) -> int:
        """Samples received since the start."""
        with self._lock:
            return self._received

    @property
    def time_s(self) -> float:
        """Stream time: the end of the last sample received [s]."""
        return self.samples_received / self.sample_rate

    @property
    def buffered_s(self) -> float:
        """Audio held in the ring buffer [s] (at most ``buffer_s``)."""
        return min(self.samples_received, self._ring.size) / self.sample_rate

    @property
    def buffer_s(self) -> float:
        """Capacity of the ring buffer [s]."""
        return self._ring.size / self.sample_rate

    @property
    def running(self) -> bool:
        """True while ffmpeg runs and delivers audio."""
        return not self._ended.is_set() and self._process.poll() is None

    @property
    def pid(self) -> int:
        """Process id of ffmpeg."""
        return self._process.pid

    def wait(self, timeout_s: float) -> bool:
        """Wait for the stream to end (a ``file:`` source at its end); True if it has."""
        return self._ended.wait(timeout_s)

    def snapshot(self, duration_s: float) -> tuple[Audio, float]:
        """The last ``duration_s`` [s] (fewer if not yet received) and the stream time of its end [s]."""
        want = max(0, round(duration_s * self.sample_rate))
        with self._lock:
            size, received = self._ring.size, self._received
            n = min(want, received, size)
            stop = received % size
            index = np.arange(stop - n, stop) % size
            samples = self._ring[index]
        audio = audio_from_samples(samples, self.sample_rate)
        return Audio(audio.samples, audio.sample_rate, source=self.device), received / self.sample_rate

    def latest(self, duration_s: float) -> Audio:
        """The last ``duration_s`` [s] of audio, fewer if not yet received."""
        return self.snapshot(duration_s)[0]

    def close(self) -> None:
        """Stop ffmpeg and the reader threads (idempotent)."""
        self._finalizer()
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=2.0)
        for pipe in (self._process.stdout, self._process.stderr):
            if pipe is not None and not any(t.is_alive() for t in self._threads):  # theirs until they end
                pipe.close()

    def __enter__(self) -> Microphone:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
