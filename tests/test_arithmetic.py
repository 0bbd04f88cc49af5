"""Tests of retarget.net.arithmetic: the adaptive binary arithmetic coder of the FBA payload."""

from __future__ import annotations

import math
import random

import pytest

from retarget.net.arithmetic import MAX_PREFIX, BinaryDecoder, BinaryEncoder, CodeError, ContextSet

#: Coded size may exceed the adaptive model's ideal cost by this much [bits] (termination, start-up).
OVERHEAD_BITS = 40


def _round_trip(values: list[int], p_zero: float) -> tuple[bytes, list[int]]:
    contexts = ContextSet()
    model = contexts.int_model(p_zero)
    encoder = BinaryEncoder(contexts.initial())
    for v in values:
        encoder.sint(v, model)
    data = encoder.finish()
    decoder = BinaryDecoder(data, contexts.initial())
    out = [decoder.sint(model) for _ in values]
    decoder.finish()
    return data, out


def test_signed_integers_round_trip_over_many_seeded_sequences() -> None:
    rng = random.Random(0)
    for _ in range(300):
        sigma = rng.choice([0.3, 2.0, 50.0, 1e5, 1e9])
        values = [int(rng.gauss(0, sigma)) for _ in range(rng.randint(0, 60))]
        _, out = _round_trip(values, rng.uniform(0.05, 0.95))
        assert out == values


def test_all_zero_message_costs_no_bytes_and_size_follows_the_entropy() -> None:
    data, _ = _round_trip([0] * 40, 0.9)
    assert data == b""
    rng = random.Random(1)
    bits = [int(rng.random() < 0.1) for _ in range(4000)]
    contexts = ContextSet()
    context = contexts.context(0.5)
    encoder = BinaryEncoder(contexts.initial())
    for b in bits:
        encoder.bit(b, context)
    ideal = len(bits) * -(0.1 * math.log2(0.1) + 0.9 * math.log2(0.9))
    size_bits = 8 * len(encoder.finish())
    # a context adapting by 1/16 learns fast but pays ~8% on a stationary source
    assert ideal * 0.97 < size_bits < ideal * 1.12 + OVERHEAD_BITS


def test_changed_code_bytes_are_detected_or_decode_differently() -> None:
    rng = random.Random(2)
    values = [int(rng.gauss(0, 20)) for _ in range(30)]
    data, _ = _round_trip(values, 0.5)
    caught = 0
    for k in range(len(data)):
        for flip in (0x01, 0x80):
            bad = bytearray(data)
            bad[k] ^= flip
            contexts = ContextSet()
            model = contexts.int_model(0.5)
            decoder = BinaryDecoder(bytes(bad), contexts.initial())
            try:
                out = [decoder.sint(model) for _ in values]
                decoder.finish()
            except CodeError:
                caught += 1
                continue
            assert out != values
    assert caught > 0
    contexts = ContextSet()
    model = contexts.int_model(0.5)
    decoder = BinaryDecoder(data + b"\x00", contexts.initial())
    [decoder.sint(model) for _ in values]
    with pytest.raises(CodeError, match="not an encoder's termination"):
        decoder.finish()


def test_magnitudes_beyond_the_prefix_limit_raise() -> None:
    contexts = ContextSet()
    model = contexts.int_model()
    with pytest.raises(CodeError, match="too large"):
        BinaryEncoder(contexts.initial()).sint(1 << MAX_PREFIX, model)
    decoder = BinaryDecoder(b"\xff" * 64, contexts.initial())
    with pytest.raises(CodeError, match="prefix"):
        for _ in range(8):
            decoder.sint(model)
