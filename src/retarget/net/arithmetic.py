"""Adaptive binary arithmetic coding of small integers, for the FBA packet payload.

The coder works on exact Python integers, so it needs neither carry propagation nor a fixed flush:
the interval ``[low, low + width)`` is measured in units of ``256 ** -n_bytes`` and grows a byte of
precision whenever ``width`` falls below 2**24. Each binary decision splits the interval by the
probability of a 0 (12 bits, :data:`PROB_ONE` = 1.0) kept in a context: an index into a list of
probabilities (:class:`ContextSet`), which moves 1/16 of the way to each coded bit, so it learns
within a few dozen decisions. ``finish`` writes the shortest byte string whose value (right-padded
with zero bytes) lies in the final interval: the termination costs less than a byte, which matters
for packets of a few bytes. The decoder repeats the encoder's arithmetic and can recompute that
shortest string, so a packet whose code bytes are not exactly what an encoder writes for the
decoded symbols is detected (:meth:`BinaryDecoder.finish`).

Integers are binarised as: a zero flag, a sign, then ``m = |v| - 1`` as the unary length of
``m + 1`` in bits (adaptive contexts, one per position) followed by its lower bits at p = 1/2
(Elias-gamma with adaptive prefix). :class:`IntModel` holds the contexts of one kind of integer.
"""

from __future__ import annotations

from typing import NamedTuple

from retarget.exceptions import RetargetError

PROB_BITS = 12
PROB_ONE = 1 << PROB_BITS
HALF = PROB_ONE // 2
_ADAPT_SHIFT = 4
_PROB_MIN, _PROB_MAX = 31, PROB_ONE - 31
_RENORM_BELOW = 1 << 24
_START_BYTES = 4
#: Unary prefixes are shorter than this: magnitudes below 2**MAX_PREFIX.
MAX_PREFIX = 32


class CodeError(RetargetError):
    """Code bytes that no encoder writes (too long, or a prefix beyond :data:`MAX_PREFIX`)."""


class ContextSet:
    """Allocates contexts: each is an index into a list of adaptive probabilities of a 0 bit.

    The coders work on a plain ``list[int]`` of probabilities [1/4096], so a stream's whole model
    state is copied (for a decoder that must not change its reference on a bad packet) in one
    ``list.copy()``. :meth:`initial` gives the starting list.
    """

    def __init__(self) -> None:
        self._p0: list[int] = []

    def context(self, p0: float = 0.5) -> int:
        """A new context starting at probability ``p0`` of a 0 bit [0-1]; returns its index."""
        self._p0.append(min(max(round(p0 * PROB_ONE), _PROB_MIN), _PROB_MAX))
        return len(self._p0) - 1

    def int_model(self, p_zero: float = 0.5) -> IntModel:
        """Contexts for one kind of integer (see :class:`IntModel`)."""
        zero = self.context(p_zero)
        sign = self.context()
        prefix = self.context()
        for _ in range(MAX_PREFIX - 1):
            self.context()
        return IntModel(zero, sign, prefix)

    def initial(self) -> list[int]:
        """A fresh copy of the starting probabilities."""
        return list(self._p0)


class IntModel(NamedTuple):
    """Context indices for one kind of integer: zero flag, sign, first of the unary prefix positions."""

    zero: int
    sign: int
    prefix: int


class BinaryEncoder:
    """Encodes binary decisions into bytes (see the module docstring).

    Args:
        probs: the adaptive probabilities the contexts index (updated in place).
    """

    def __init__(self, probs: list[int]) -> None:
        self.probs = probs
        self._low = 0
        self._width = 1 << (8 * _START_BYTES)
        self._n_bytes = _START_BYTES

    def bit(self, bit: int, context: int | None = None) -> None:
        """Code one bit with an adaptive context (``None``: p = 1/2, no adaptation)."""
        width = self._width
        p0 = HALF if context is None else self.probs[context]
        split = (width * p0) >> PROB_BITS
        if context is not None:
            self.probs[context] = _adapt(p0, bit)
        if bit:
            self._low += split
            width -= split
        else:
            width = split
        while width < _RENORM_BELOW:
            self._low <<= 8
            width <<= 8
            self._n_bytes += 1
        self._width = width

    def bits(self, value: int, n: int) -> None:
        """Code the ``n`` low bits of ``value`` at p = 1/2, up to 8 at a time, most significant first."""
        while n > 0:
            k = min(n, 8)
            n -= k
            unit = self._width >> k
            self._low += ((value >> n) & ((1 << k) - 1)) * unit
            self._width = unit
            while self._width < _RENORM_BELOW:
                self._low <<= 8
                self._width <<= 8
                self._n_bytes += 1

    def uint(self, value: int, model: IntModel) -> None:
        """Code ``value >= 0`` (zero flag, then the gamma code of ``value``)."""
        self.bit(1 if value else 0, model.zero)
        if value:
            self._magnitude(value - 1, model)

    def sint(self, value: int, model: IntModel) -> None:
        """Code a signed integer (zero flag, sign, gamma code of ``|value| - 1``)."""
        self.bit(1 if value else 0, model.zero)
        if value:
            self.bit(1 if value < 0 else 0, model.sign)
            self._magnitude(abs(value) - 1, model)

    def _magnitude(self, m: int, model: IntModel) -> None:
        length = (m + 1).bit_length() - 1
        if length >= MAX_PREFIX:
            raise CodeError(f"value {m + 1} too large for the integer code (below 2**{MAX_PREFIX})")
        for i in range(length):
            self.bit(1, model.prefix + i)
        self.bit(0, model.prefix + length)
        self.bits(m + 1, length)

    def finish(self) -> bytes:
        """The shortest code bytes for everything coded so far."""
        return _shortest(self._low, self._width, self._n_bytes)


def _adapt(p0: int, bit: int) -> int:
    """A probability of a 0 moved 1/16 of the way towards the coded bit, kept off 0 and 1."""
    if bit:
        return max(p0 - (p0 >> _ADAPT_SHIFT), _PROB_MIN)
    return min(p0 + ((PROB_ONE - p0) >> _ADAPT_SHIFT), _PROB_MAX)


def _shortest(low: int, width: int, n_bytes: int) -> bytes:
    for size in range(n_bytes + 1):
        unit = 1 << (8 * (n_bytes - size))
        value = -(-low // unit)
        if value * unit < low + width:
            return value.to_bytes(size, "big")
    raise AssertionError("unreachable: the full-length code always fits")  # pragma: no cover


class BinaryDecoder:
    """Decodes what :class:`BinaryEncoder` wrote, given the same contexts in the same order.

    Args:
        data: the code bytes.
        probs: the adaptive probabilities the contexts index (updated in place).
    """

    def __init__(self, data: bytes | memoryview, probs: list[int]) -> None:
        self.probs = probs
        self._data = bytes(data)
        self._low = 0
        self._width = 1 << (8 * _START_BYTES)
        self._n_bytes = _START_BYTES
        self._code = int.from_bytes(self._data[:_START_BYTES].ljust(_START_BYTES, b"\0"), "big")

    def bit(self, context: int | None = None) -> int:
        """Decode one bit (the same ``context`` the encoder used)."""
        p0 = HALF if context is None else self.probs[context]
        split = (self._width * p0) >> PROB_BITS
        if self._code - self._low >= split:
            bit = 1
            self._low += split
            self._width -= split
        else:
            bit = 0
            self._width = split
        if context is not None:
            self.probs[context] = _adapt(p0, bit)
        if self._width < _RENORM_BELOW:
            self._renormalise()
        return bit

    def _renormalise(self) -> None:
        while self._width < _RENORM_BELOW:
            self._low <<= 8
            self._width <<= 8
            nxt = self._data[self._n_bytes] if self._n_bytes < len(self._data) else 0
            self._code = (self._code << 8) | nxt
            self._n_bytes += 1

    def bits(self, n: int) -> int:
        """Decode ``n`` bits coded at p = 1/2 (by :meth:`BinaryEncoder.bits`)."""
        value = 0
        while n > 0:
            k = min(n, 8)
            n -= k
            unit = self._width >> k
            chunk = (self._code - self._low) // unit
            if chunk >> k:
                raise CodeError("raw bits beyond the interval: not written by an encoder")
            value = (value << k) | chunk
            self._low += chunk * unit
            self._width = unit
            self._renormalise()
        return value

    def uint(self, model: IntModel) -> int:
        """Decode an integer written by :meth:`BinaryEncoder.uint`."""
        return self._magnitude(model) + 1 if self.bit(model.zero) else 0

    def sint(self, model: IntModel) -> int:
        """Decode an integer written by :meth:`BinaryEncoder.sint`."""
        if not self.bit(model.zero):
            return 0
        negative = self.bit(model.sign)
        value = self._magnitude(model) + 1
        return -value if negative else value

    def _magnitude(self, model: IntModel) -> int:
        length = 0
        while length < MAX_PREFIX and self.bit(model.prefix + length):
            length += 1
        if length == MAX_PREFIX:
            raise CodeError(f"integer prefix of {MAX_PREFIX} bits: not written by an encoder")
        return ((1 << length) | self.bits(length)) - 1

    def finish(self) -> None:
        """Check the code bytes are exactly the encoder's shortest termination.

        Raises:
            CodeError: the bytes differ from what an encoder writes for the decoded bits.
        """
        if _shortest(self._low, self._width, self._n_bytes) != self._data:
            raise CodeError(
                f"{len(self._data)} code bytes are not an encoder's termination of the decoded symbols"
            )
