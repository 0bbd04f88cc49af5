"""The one frame loop: a frame source feeds every output sink, and the sinks are finalised on any exit.

Every command that makes frames runs :func:`drive`:

- ``run`` / ``send`` / ``demo`` / the benchmarks: video frames -> tracker ->
  :class:`~retarget.pipeline.Pipeline` -> behaviours -> physics -> a :class:`LoopFrame`
  (:mod:`retarget.run`);
- ``play``: the frames of BAP/FAP files -> (physics) -> a :class:`LoopFrame` (:mod:`retarget.playback`);
- ``receive``: FBA frames from the network -> a :class:`LoopFrame` (:mod:`retarget.streaming`).

The source is a generator of frames; the outputs are :class:`Sink` s (:mod:`retarget.sinks`) that
consume each frame as it comes, so memory stays flat for a run of any length. :func:`drive` ends
in one of three ways:

- the source ends and ``check`` accepts the run: every sink is finished (its files complete under
  their names);
- ``check`` refuses it (no frame, no person found): every sink is discarded, nothing is left;
- anything stops it midway (Ctrl-C, SIGTERM, an error in a stage or a sink): every sink that has
  frames is finished all the same, the sinks without frames are discarded, ``report`` records the
  outcome (``summary.json`` says ``"interrupted": true``), and the exception goes on up.

Signals: while :func:`drive` runs in the main thread, the Python handlers of SIGINT and SIGTERM
run between frames, not in the middle of one, so every output ends on a whole frame (a second
signal before the first is handled acts at once: a source that blocks can still be stopped).
Signals with no Python handler (the default SIGTERM, which kills the process) are left alone:
``retarget``'s command line gives SIGTERM a handler that raises, as Ctrl-C raises
``KeyboardInterrupt``.
"""

from __future__ import annotations

import abc
import collections
import logging
import signal
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType, TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from retarget.stats import Reservoir

if TYPE_CHECKING:
    from retarget.net.frame import FbaFrame
    from retarget.pipeline import PoseFrame

logger = logging.getLogger(__name__)

#: Frames over which :attr:`LoopOutcome.recent_latency_ms` is kept (a live report's window).
RECENT_FRAMES = 30

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@dataclass(frozen=True, eq=False)
class LoopFrame:
    """One frame as the sinks see it.

    Attributes:
        index: 0-based frame index.
        time_s: presentation time [s].
        qpos: the avatar pose shown [rad, m] (simulated when the physics is on); ``None`` where no
            sink needs one (``receive`` without a video).
        fba: the frame's BAP/FAP parameters as written to files and sent.
        observation: the tracker's :class:`tracking.Observation` (``run`` only).
        image: the input frame, BGR (``run`` only).
        pose: the pipeline's :class:`~retarget.pipeline.PoseFrame` (``run`` only).
        reference_qpos: the kinematic pose the simulation followed (physics on), else ``None``.
        input_at_s: ``time.perf_counter()`` when the input frame was at hand (for the latency).
    """

    index: int
    time_s: float
    qpos: npt.NDArray[np.float64] | None
    fba: FbaFrame | None = None
    observation: Any = None
    image: npt.NDArray[np.uint8] | None = None
    pose: PoseFrame | None = None
    reference_qpos: npt.NDArray[np.float64] | None = None
    input_at_s: float | None = None


class Sink(abc.ABC):
    """An output that takes frames as they come and is finalised once.

    :meth:`write` is called per frame; then exactly one of :meth:`finish` (keep: every file it
    made appears complete under its name) or :meth:`discard` (nothing is left). A sink is a context
    manager whose exit discards what was not finished, so a sink entered in an
    :class:`contextlib.ExitStack` never leaves a temporary file, whatever happens.

    Attributes:
        group: what its time counts as in the stage timings (``"render"``, ``"files"``, ...).
    """

    group = "files"

    @property
    @abc.abstractmethod
    def frames(self) -> int:
        """Frames written so far."""

    @abc.abstractmethod
    def write(self, frame: LoopFrame) -> None:
        """Take one frame."""

    @abc.abstractmethod
    def finish(self) -> dict[Path, int]:
        """Finalise: the files made (each complete under its name) and the frames each holds.

        A sink without frames makes no file (it returns ``{}``).
        """

    @abc.abstractmethod
    def discard(self) -> None:
        """Drop everything written; no file is left (idempotent; nothing after :meth:`finish`)."""

    def __enter__(self) -> Sink:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.discard()


@dataclass
class LoopOutcome:
    """How a :func:`drive` went, for the caller's report (``summary.json``).

    Attributes:
        frames: frames every sink took.
        interrupted: stopped before the source ended (a signal or an exception).
        reason: why it stopped early: ``"SIGINT"``, ``"SIGTERM"`` or the error, else ``None``.
        outputs: file name -> frames it holds, for the files finished.
        failed: file outputs that could not be finished (sink -> the error), on an interrupted run.
        group_ms: per sink group (``"render"``, ``"files"``, ...) the time of a frame's writes [ms].
        latency_ms: from the input at hand (:attr:`LoopFrame.input_at_s`) to every sink written [ms].
        recent_latency_ms: the latency of the last :data:`RECENT_FRAMES` frames [ms].
    """

    frames: int = 0
    interrupted: bool = False
    reason: str | None = None
    outputs: dict[str, int] = field(default_factory=dict)
    failed: dict[str, str] = field(default_factory=dict)
    group_ms: dict[str, Reservoir] = field(default_factory=dict)
    latency_ms: Reservoir = field(default_factory=Reservoir)
    recent_latency_ms: collections.deque[float] = field(
        default_factory=lambda: collections.deque(maxlen=RECENT_FRAMES)
    )


def drive(
    frames: Iterable[LoopFrame],
    sinks: Sequence[Sink],
    *,
    check: Callable[[LoopOutcome], None] | None = None,
    report: Callable[[LoopOutcome], None] | None = None,
    progress: Callable[[LoopOutcome], None] | None = None,
) -> LoopOutcome:
    """Feed every frame of ``frames`` to every sink, in order; finalise the sinks on any exit.

    Args:
        frames: the frame source (a generator is closed at the end, which closes what it opened).
        sinks: the outputs; enter them in the caller's ``ExitStack`` first (see :class:`Sink`).
        check: called when the source has ended; raising refuses the run (every sink discarded).
        report: called with the outcome once the sinks are finished, also on an interrupted run
            that wrote frames (e.g. to write ``summary.json``, the last file).
        progress: called after each frame.

    Returns:
        The outcome of a complete run.

    Raises:
        BaseException: whatever stopped the loop, after the sinks with frames were finished; or
            what ``check`` raised; or, on a complete run, the first sink that failed to finish
            (after the others finished).
    """
    outcome = LoopOutcome()
    with _SignalsBetweenFrames() as signals:
        try:
            for frame in frames:
                _write(frame, sinks, outcome)
                if progress is not None:
                    progress(outcome)
                signals.deliver()  # Ctrl-C and SIGTERM act here, between frames
        except BaseException as err:
            try:
                _close(frames)
            finally:
                if outcome.frames:
                    outcome.interrupted = True
                    outcome.reason = _reason(err)
                    _finish(sinks, outcome, strict=False)
                    if report is not None:
                        report(outcome)
                else:
                    _discard(sinks)
            raise
        _close(frames)
        if check is not None:
            try:
                check(outcome)
            except BaseException:
                _discard(sinks)
                raise
        _finish(sinks, outcome, strict=True)
        if report is not None:
            report(outcome)
    return outcome


def _write(frame: LoopFrame, sinks: Sequence[Sink], outcome: LoopOutcome) -> None:
    spent: dict[str, float] = {}
    for sink in sinks:
        t0 = time.perf_counter()
        sink.write(frame)
        spent[sink.group] = spent.get(sink.group, 0.0) + time.perf_counter() - t0
    done = time.perf_counter()
    for group, seconds in spent.items():
        reservoir = outcome.group_ms.get(group)
        if reservoir is None:
            reservoir = outcome.group_ms[group] = Reservoir()
        reservoir.add(seconds * 1e3)
    if frame.input_at_s is not None:
        latency = (done - frame.input_at_s) * 1e3
        outcome.latency_ms.add(latency)
        outcome.recent_latency_ms.append(latency)
    outcome.frames += 1


def _finish(sinks: Sequence[Sink], outcome: LoopOutcome, *, strict: bool) -> None:
    """Finish every sink; one that fails does not stop the others (``strict``: then raise)."""
    first_error: BaseException | None = None
    for sink in sinks:
        try:
            for path, n in sink.finish().items():
                outcome.outputs[path.name] = n
        except Exception as err:  # a sink that cannot finish (ffmpeg died, disk full)
            sink.discard()
            outcome.failed[type(sink).__name__] = str(err)
            logger.warning("%s could not be finished: %s", type(sink).__name__, err)
            first_error = first_error or err
    if strict and first_error is not None:
        raise first_error


def _discard(sinks: Sequence[Sink]) -> None:
    for sink in sinks:
        try:
            sink.discard()
        except Exception as err:  # keep discarding the others
            logger.warning("%s could not be discarded: %s", type(sink).__name__, err)


def _close(frames: Iterable[LoopFrame]) -> None:
    close = getattr(frames, "close", None)
    if close is not None:
        close()


def _reason(err: BaseException) -> str:
    if isinstance(err, KeyboardInterrupt):
        return "SIGINT"
    if not isinstance(err, Exception):  # e.g. the CLI's SIGTERM exception
        return str(err) or type(err).__name__
    return f"{type(err).__name__}: {err}"


class _SignalsBetweenFrames:
    """Holds SIGINT and SIGTERM (their Python handlers) until :meth:`deliver`, in the main thread.

    A signal while another is held runs its handler at once (a stuck source can be stopped). On
    exit the handlers are restored; a signal still held then (it came while the sinks were being
    finalised) is delivered, unless an exception is already on its way up.
    """

    def __init__(self) -> None:
        self._previous: dict[int, Callable[[int, FrameType | None], Any]] = {}
        self._held: int | None = None

    def __enter__(self) -> _SignalsBetweenFrames:
        if threading.current_thread() is not threading.main_thread():
            return self
        for signum in _SIGNALS:
            handler = signal.getsignal(signum)
            if callable(handler):
                self._previous[signum] = handler
                signal.signal(signum, self._hold)
        return self

    def _hold(self, signum: int, frame: FrameType | None) -> None:
        if self._held is not None:
            self._previous[signum](signum, frame)
        self._held = signum

    def deliver(self) -> None:
        """Run the handler of a signal held since the last call (it may raise)."""
        if self._held is not None:
            signum, self._held = self._held, None
            self._previous[signum](signum, None)

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        held, self._held = self._held, None
        if held is not None and exc_type is None:
            self._previous[held](held, None)
