/**
 * The adaptive binary arithmetic decoder of the FBA packet payload: a port of
 * `retarget/net/arithmetic.py` (read its module docstring for the coding).
 *
 * Python keeps the interval's lower end `low` as an exact integer that grows by a byte per
 * renormalisation. This decoder keeps `diff = code - low` instead, which stays below the interval
 * width (< 2**32), so plain doubles hold every value exactly (products stay below 2**44). `low`
 * itself is only needed by {@link BinaryDecoder#finish}, which rebuilds it as a BigInt from the
 * code bytes.
 * @module arithmetic
 */

export const PROB_BITS = 12;
export const PROB_ONE = 1 << PROB_BITS;
const HALF = PROB_ONE / 2;
const ADAPT_SHIFT = 4;
const PROB_MIN = 31;
const PROB_MAX = PROB_ONE - 31;
const RENORM_BELOW = 2 ** 24;
const START_BYTES = 4;
/** Unary prefixes are shorter than this: magnitudes below 2**MAX_PREFIX. */
export const MAX_PREFIX = 32;

/** Code bytes that no encoder writes. */
export class CodeError extends Error {
  /** @param {string} message what was wrong. */
  constructor(message) {
    super(message);
    this.name = "CodeError";
  }
}

/** Python's `round()` (half to even) of a non-negative number. */
function roundHalfEven(x) {
  const floor = Math.floor(x);
  const fraction = x - floor;
  if (fraction > 0.5) return floor + 1;
  if (fraction < 0.5) return floor;
  return floor % 2 === 0 ? floor : floor + 1;
}

/**
 * Allocates contexts: each is an index into a list of adaptive probabilities of a 0 bit
 * [1/4096], in the order the Python `ContextSet` allocates them.
 */
export class ContextSet {
  constructor() {
    /** @type {number[]} */
    this.p0 = [];
  }

  /**
   * A new context starting at probability `p0` of a 0 bit.
   * @param {number} [p0=0.5] [0-1].
   * @returns {number} its index.
   */
  context(p0 = 0.5) {
    this.p0.push(Math.min(Math.max(roundHalfEven(p0 * PROB_ONE), PROB_MIN), PROB_MAX));
    return this.p0.length - 1;
  }

  /**
   * Contexts for one kind of integer: zero flag, sign, then MAX_PREFIX unary prefix positions.
   * @param {number} [pZero=0.5] the starting probability of a zero.
   * @returns {{zero: number, sign: number, prefix: number}} the context indices.
   */
  intModel(pZero = 0.5) {
    const zero = this.context(pZero);
    const sign = this.context();
    const prefix = this.context();
    for (let i = 0; i < MAX_PREFIX - 1; i += 1) this.context();
    return { zero, sign, prefix };
  }

  /** @returns {number[]} a fresh copy of the starting probabilities. */
  initial() {
    return this.p0.slice();
  }
}

function adapt(p0, bit) {
  if (bit) return Math.max(p0 - (p0 >> ADAPT_SHIFT), PROB_MIN);
  return Math.min(p0 + ((PROB_ONE - p0) >> ADAPT_SHIFT), PROB_MAX);
}

/**
 * The shortest big-endian byte string whose value, right-padded with zero bytes to `nBytes`,
 * lies in [low, low + width): what the encoder's `finish` writes.
 */
function shortest(low, width, nBytes) {
  const end = low + width;
  for (let size = 0; size <= nBytes; size += 1) {
    const unit = 1n << BigInt(8 * (nBytes - size));
    let value = (low + unit - 1n) / unit;
    if (value * unit < end) {
      const out = new Uint8Array(size);
      for (let i = size - 1; i >= 0; i -= 1) {
        out[i] = Number(value & 0xffn);
        value >>= 8n;
      }
      return out;
    }
  }
  throw new Error("unreachable: the full-length code always fits");
}

/** Decodes what the Python `BinaryEncoder` wrote, given the same contexts in the same order. */
export class BinaryDecoder {
  /**
   * @param {Uint8Array} data the code bytes.
   * @param {number[]} probs the adaptive probabilities the contexts index (updated in place).
   */
  constructor(data, probs) {
    this.probs = probs;
    this.data = data;
    this.width = 2 ** (8 * START_BYTES);
    this.nBytes = START_BYTES;
    let code = 0;
    for (let i = 0; i < START_BYTES; i += 1) code = code * 256 + (i < data.length ? data[i] : 0);
    this.diff = code; // code - low, with low = 0
  }

  /**
   * Decode one bit.
   * @param {number|null} [context=null] the context the encoder used (null: p = 1/2, no adaptation).
   * @returns {number} 0 or 1.
   */
  bit(context = null) {
    const p0 = context === null ? HALF : this.probs[context];
    const split = Math.floor((this.width * p0) / PROB_ONE);
    let bit;
    if (this.diff >= split) {
      bit = 1;
      this.diff -= split;
      this.width -= split;
    } else {
      bit = 0;
      this.width = split;
    }
    if (context !== null) this.probs[context] = adapt(p0, bit);
    if (this.width < RENORM_BELOW) this.renormalise();
    return bit;
  }

  /** Grow the precision by a byte while the interval is narrower than 2**24. */
  renormalise() {
    while (this.width < RENORM_BELOW) {
      this.width *= 256;
      const next = this.nBytes < this.data.length ? this.data[this.nBytes] : 0;
      this.diff = this.diff * 256 + next;
      this.nBytes += 1;
    }
  }

  /**
   * Decode `n` bits coded at p = 1/2, most significant first.
   * @param {number} n how many (at most 32).
   * @returns {number} their value.
   */
  bits(n) {
    let value = 0;
    let left = n;
    while (left > 0) {
      const k = Math.min(left, 8);
      left -= k;
      const span = 2 ** k;
      const unit = Math.floor(this.width / span);
      const chunk = Math.floor(this.diff / unit);
      if (chunk >= span) throw new CodeError("raw bits beyond the interval: not written by an encoder");
      value = value * span + chunk;
      this.diff -= chunk * unit;
      this.width = unit;
      this.renormalise();
    }
    return value;
  }

  /**
   * Decode an unsigned integer (zero flag, then the gamma code of the value).
   * @param {{zero: number, sign: number, prefix: number}} model its contexts.
   * @returns {number} the value.
   */
  uint(model) {
    return this.bit(model.zero) ? this.magnitude(model) + 1 : 0;
  }

  /**
   * Decode a signed integer (zero flag, sign, gamma code of |value| - 1).
   * @param {{zero: number, sign: number, prefix: number}} model its contexts.
   * @returns {number} the value.
   */
  sint(model) {
    if (!this.bit(model.zero)) return 0;
    const negative = this.bit(model.sign);
    const value = this.magnitude(model) + 1;
    return negative ? -value : value;
  }

  magnitude(model) {
    let length = 0;
    while (length < MAX_PREFIX && this.bit(model.prefix + length)) length += 1;
    if (length === MAX_PREFIX) {
      throw new CodeError(`integer prefix of ${MAX_PREFIX} bits: not written by an encoder`);
    }
    return 2 ** length + this.bits(length) - 1;
  }

  /**
   * Check the code bytes are exactly the encoder's shortest termination of what was decoded.
   * @throws {CodeError} they differ.
   */
  finish() {
    let code = 0n;
    for (let i = 0; i < this.nBytes; i += 1) {
      code = (code << 8n) | BigInt(i < this.data.length ? this.data[i] : 0);
    }
    const expected = shortest(code - BigInt(this.diff), BigInt(this.width), this.nBytes);
    const same =
      expected.length === this.data.length && expected.every((byte, i) => byte === this.data[i]);
    if (!same) {
      throw new CodeError(
        `${this.data.length} code bytes are not an encoder's termination of the decoded symbols`,
      );
    }
  }
}
