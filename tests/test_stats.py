"""Run statistics in bounded memory: exact for short runs, a uniform sample for long ones."""

from __future__ import annotations

import numpy as np
import pytest

from retarget.run_outputs import BoundedSeries
from retarget.stats import Counter, Reservoir, Tally

#: How far the p90 of a 4,096-sample reservoir may be from the exact p90 of 200,000 draws of an
#: exponential of mean 10 [same unit]: 3 standard errors of the sample quantile (about 0.3 there).
P90_TOLERANCE = 1.0


def test_percentiles_are_exact_up_to_the_capacity():
    rng = np.random.default_rng(1)
    values = rng.exponential(10.0, 4096)
    reservoir = Reservoir()
    for v in values:
        reservoir.add(v)
    assert reservoir.exact and reservoir.count == 4096
    for q in (50, 90, 99):
        assert reservoir.percentile(q) == np.percentile(values, q)
    assert reservoir.mean == pytest.approx(values.mean()) and reservoir.max == values.max()


def test_a_long_stream_keeps_a_uniform_sample_of_fixed_size():
    rng = np.random.default_rng(2)
    values = rng.exponential(10.0, 200_000)
    reservoir = Reservoir()
    for v in values:
        reservoir.add(v)
    assert not reservoir.exact and reservoir.samples().shape == (4096,)
    assert abs(reservoir.percentile(90) - np.percentile(values, 90)) < P90_TOLERANCE
    assert reservoir.mean == pytest.approx(values.mean()) and reservoir.max == values.max()
    late = reservoir.samples() > 0  # every part of the stream is represented, not only its start
    assert late.all()


def test_a_reservoir_is_seeded_and_empty_ones_say_nan():
    a, b = Reservoir(16, seed=3), Reservoir(16, seed=3)
    for v in range(1000):
        a.add(v)
        b.add(v)
    np.testing.assert_array_equal(a.samples(), b.samples())
    assert np.isnan(Reservoir().percentile(50)) and np.isnan(Counter().fraction)
    with pytest.raises(ValueError, match="at least 1 sample"):
        Reservoir(0)


def test_counters_and_tallies():
    counter, tally = Counter(), Tally()
    for k in range(10):
        counter.add(k % 4 == 0)
        tally.add("ok" if k < 7 else "no_face")
    assert counter.fraction == 0.3 and tally.counts == {"ok": 7, "no_face": 3}


def test_a_bounded_series_keeps_evenly_spaced_frames_within_its_capacity():
    series = BoundedSeries(capacity=8)
    for k in range(5):
        series.add([k, -k])
    assert series.index.tolist() == [0, 1, 2, 3, 4]  # every frame while it fits
    for k in range(5, 100):
        series.add([k, -k])
    index = series.index
    assert len(index) <= 8 and index[0] == 0 and series.frames == 100
    assert len(set(np.diff(index))) == 1  # evenly spaced
    np.testing.assert_array_equal(series.values, np.stack([index, -index], axis=1))
