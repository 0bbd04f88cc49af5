"""What ``summary.json`` says of a run: timings, tracking and how the run ended, in bounded memory.

:class:`RunStats` counts per frame (running counters, reservoirs of timings: see
:mod:`retarget.stats` for how the percentiles are estimated past 4,096 frames);
:func:`run_summary` turns them and the frame loop's outcome into the summary's content.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from retarget.frame_loop import LoopOutcome
from retarget.physics import SIDES
from retarget.pipeline import Pipeline
from retarget.stats import Counter, Reservoir, Tally
from tracking.observation import TargetState

#: The timed stages of a run's frame source (the pipeline times its own; the sinks are timed by
#: the frame loop).
STAGES = ("decode", "track", "behaviours", "physics")


@dataclass
class RunStats:
    """What ``summary.json`` reports of the frames so far, in O(1) memory.

    Attributes:
        stage_ms: per stage of the frame source (decode, track, behaviours, physics) [ms].
        hand_known: per side, frames where the hand is known (any state but lost).
        hand_tracked: per side, frames where the hand is tracked.
        head_found: frames with a head (any state but lost).
        face_status: the tracker's per-frame ``Observation.face_status`` values, where it has one.
    """

    stage_ms: dict[str, Reservoir] = field(default_factory=lambda: {k: Reservoir() for k in STAGES})
    hand_known: dict[str, Counter] = field(default_factory=lambda: {s: Counter() for s in SIDES})
    hand_tracked: dict[str, Counter] = field(default_factory=lambda: {s: Counter() for s in SIDES})
    head_found: Counter = field(default_factory=Counter)
    face_status: Tally = field(default_factory=Tally)

    def observe(self, obs: Any) -> None:  # noqa: ANN401 - a tracking.Observation
        """Count one frame's observation."""
        for side in SIDES:
            state = obs.hand(side).state
            self.hand_known[side].add(state is not TargetState.LOST)
            self.hand_tracked[side].add(state is TargetState.TRACKED)
        self.head_found.add(obs.head.state is not TargetState.LOST)
        face_status = getattr(obs, "face_status", None)  # replayed observations may have none
        if face_status is not None:
            self.face_status.add(str(getattr(face_status, "value", face_status)))


def run_summary(
    source: object,
    outcome: LoopOutcome,
    stats: RunStats,
    pipeline: Pipeline,
    fps: float,
    render: bool,
    nick_cue: str,
) -> dict[str, Any]:
    """The content of ``summary.json`` (but the physics and the outputs)."""
    n = outcome.frames
    timed = {**stats.stage_ms, **outcome.group_ms, "latency": outcome.latency_ms}  # sinks: render, files
    stages = {name: {"median_ms": r.percentile(50), "p90_ms": r.percentile(90)} for name, r in timed.items()}
    stages = {name: value for name, value in stages.items() if timed[name].count}
    stages.update(pipeline.timer.summary())
    return {
        "source": str(source),
        "frames": n,
        "source_fps": fps,
        "duration_s": n / fps,
        "interrupted": outcome.interrupted,
        "stopped_by": outcome.reason,
        "frames_written": dict(outcome.outputs),
        "failed_outputs": dict(outcome.failed),
        "rendered": bool(render),
        "hand_tracked_fraction": {side: stats.hand_tracked[side].fraction for side in SIDES},
        "head_tracked_fraction": stats.head_found.fraction,
        "tracking": {
            **{
                f"{side}_hand": {
                    "known_fraction": stats.hand_known[side].fraction,
                    "tracked_fraction": stats.hand_tracked[side].fraction,
                }
                for side in SIDES
            },
            "head_found_fraction": stats.head_found.fraction,
            "face_status": dict(stats.face_status.counts),
        },
        "nick_cue": nick_cue,
        "calibration": {
            "calibrated": pipeline.mapping.calibrated,
            "scale": pipeline.mapping.scale,
        },
        "stages": stages,
        "percentiles": (
            "exact"
            if all(r.exact for r in (*stats.stage_ms.values(), outcome.latency_ms))
            else f"from a uniform sample of {outcome.latency_ms.capacity} frames per stage (retarget.stats)"
        ),
    }
