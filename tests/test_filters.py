"""One Euro filter and the outlier gate on signals with known truth."""

from __future__ import annotations

import numpy as np
import pytest

from retarget.exceptions import ConfigError
from retarget.filters import GateDecision, OneEuroFilter, OutlierGate

FPS = 25.0


def test_one_euro_removes_jitter_at_rest():
    rng = np.random.default_rng(0)
    t = np.arange(250) / FPS
    truth = np.array([100.0, 200.0])
    noisy = truth + rng.normal(0, 2.0, (len(t), 2))  # 2 px jitter
    f = OneEuroFilter()
    out = np.array([f(x, ti) for x, ti in zip(noisy, t, strict=True)])
    raw_jitter = np.std(noisy[50:], axis=0).mean()
    filtered_jitter = np.std(out[50:], axis=0).mean()
    assert filtered_jitter < 0.35 * raw_jitter


def test_one_euro_follows_fast_motion_with_little_lag():
    t = np.arange(100) / FPS
    truth = np.column_stack([400.0 * t, np.zeros_like(t)])  # 400 px/s sweep
    f = OneEuroFilter()
    out = np.array([f(x, ti) for x, ti in zip(truth, t, strict=True)])
    lag_px = np.abs(out[50:, 0] - truth[50:, 0]).mean()
    assert lag_px < 400.0 / FPS  # less than one frame of motion behind


def test_one_euro_holds_on_repeated_timestamps_and_resets():
    f = OneEuroFilter()
    f([0.0], 0.0)
    assert f([10.0], 0.0)[0] == 0.0
    f.reset()
    assert f([10.0], 1.0)[0] == 10.0
    with pytest.raises(ConfigError, match="min_cutoff_hz > 0"):
        OneEuroFilter(min_cutoff_hz=0.0)


def test_gate_rejects_a_spike_and_bridges_a_short_gap_then_loses():
    gate = OutlierGate(max_speed=500.0, max_bridge_s=0.2)
    x, d = gate([0.0, 0.0], 0.0)
    x, d = gate([4.0, 0.0], 0.04)  # 100 px/s: fine
    assert d is GateDecision.ACCEPTED
    x, d = gate([300.0, 0.0], 0.08)  # 7400 px/s: impossible
    assert d is GateDecision.REJECTED and x[0] < 10.0
    x, d = gate(None, 0.12)
    assert d is GateDecision.BRIDGED and 4.0 <= x[0] < 12.0
    x, d = gate(None, 0.40)
    assert d is GateDecision.LOST and x is None


def test_gate_accepts_a_real_relocation_after_repeated_evidence():
    gate = OutlierGate(max_speed=500.0, max_rejections=2)
    gate([0.0], 0.0)
    decisions = [gate([300.0], 0.04 * k)[1] for k in range(1, 5)]
    assert decisions[:2] == [GateDecision.REJECTED, GateDecision.REJECTED]
    assert decisions[2] is GateDecision.ACCEPTED
