/**
 * The FBA packet format 3 decoder: a port of the decoder half of `retarget/net/codec.py`, whose
 * module docstring holds the byte layout. Same checks, same reasons, same integers: the Python
 * test `tests/test_web_conformance.py` holds the two to that.
 * @module codec
 */

import { BinaryDecoder, CodeError, ContextSet } from "./arithmetic.js";
import { crc32 } from "./crc32.js";

export const MAGIC = 0b101;
export const VERSION = 3;
export const SEQ_MODULO = 2 ** 32;
export const DEFAULT_MAX_PACKET_BYTES = 1400;
const INTRA_HEADER_BYTES = 13;
const INTRA_CRC_BYTES = 4;
const P_HEADER_BYTES = 2;
const P_CHECK_BYTES = 1;
const MAX_QUANT_SCALE = 31;
const MAX_ABS_VALUE = 2 ** 31 - 1;
export const FLAG_INTRA = 0x1;
export const FLAG_BAP = 0x2;
export const FLAG_FAP = 0x4;

/** Every reason a {@link PacketError} can carry (the Python `REASONS`). */
export const REASONS = [
  "oversized",
  "truncated",
  "bad_crc",
  "bad_magic",
  "bad_version",
  "bad_flags",
  "bad_field",
  "bad_code",
  "missing_reference",
];

/** A packet is malformed, or cannot be decoded. */
export class PacketError extends Error {
  /**
   * @param {string} reason one of {@link REASONS}.
   * @param {string} detail what was wrong, expected and found.
   */
  constructor(reason, detail) {
    super(`FBA packet rejected (${reason}): ${detail}`);
    this.name = "PacketError";
    this.reason = reason;
  }
}

/** A predictive frame whose reference frame was not decoded. */
export class MissingReferenceError extends PacketError {
  /** @param {string} detail what was missing. */
  constructor(detail) {
    super("missing_reference", detail);
    this.name = "MissingReferenceError";
  }
}

/** `x mod m`, never negative (Python's `%`). */
export function mod(x, m) {
  const r = x % m;
  return r < 0 ? r + m : r;
}

/**
 * Signed wrap-aware difference `a - b` of two u32 sequence numbers.
 * @param {number} a [u32].
 * @param {number} b [u32].
 * @returns {number} in [-2**31, 2**31).
 */
export function seqDelta(a, b) {
  return mod(a - b + 2 ** 31, SEQ_MODULO) - 2 ** 31;
}

const P_ZERO_BY_BUCKET = [0.9, 0.5, 0.5, 0.2, 0.2];

/** The adaptive contexts of a stream, allocated in the Python `_Models` order. */
function makeModels() {
  const contexts = new ContextSet();
  const models = {
    time: contexts.intModel(0.9),
    misc: contexts.intModel(0.5),
    maskChanged: contexts.context(0.95),
    fap12Same: contexts.context(0.8),
    intra: { bap: contexts.intModel(0.3), fap: contexts.intModel(0.3) },
    linked: contexts.intModel(0.8),
    residual: {
      bap: P_ZERO_BY_BUCKET.map((p) => contexts.intModel(p)),
      fap: P_ZERO_BY_BUCKET.map((p) => contexts.intModel(p)),
    },
  };
  return { contexts, models };
}

function bucket(difference) {
  if (difference === 0) return 0;
  return (difference >= -2 && difference <= 2 ? 1 : 3) + (difference < 0 ? 1 : 0);
}

function readU32(bytes, offset) {
  return ((bytes[offset] << 24) >>> 0) + (bytes[offset + 1] << 16) + (bytes[offset + 2] << 8) + bytes[offset + 3];
}

function u32Bytes(...values) {
  const out = new Uint8Array(4 * values.length);
  values.forEach((v, i) => {
    out[4 * i] = (v >>> 24) & 0xff;
    out[4 * i + 1] = (v >>> 16) & 0xff;
    out[4 * i + 2] = (v >>> 8) & 0xff;
    out[4 * i + 3] = v & 0xff;
  });
  return out;
}

function pCheck(streamId, seq, body) {
  return crc32(body, crc32(u32Bytes(streamId, seq))) & 0xff;
}

/**
 * The codec's constants derived from the BAP/FAP tables.
 * @param {{baps: {name: string, quantStep: number}[], faps: {name: string, quantStep: number}[]}} tables
 *   from {@link import("./tables.js").parseFbaTables}.
 * @returns {object} quantiser steps per kind and the linked head FAPs.
 */
export function codecTables(tables) {
  const index = (table, name) => {
    const i = table.findIndex((p) => p.name === name);
    if (i < 0) throw new Error(`the FBA tables lack ${name}`);
    return i;
  };
  const axes = ["tilt", "torsion", "roll"];
  return {
    kinds: [
      { kind: "bap", n: tables.baps.length, steps: tables.baps.map((p) => p.quantStep), flag: FLAG_BAP },
      { kind: "fap", n: tables.faps.length, steps: tables.faps.map((p) => p.quantStep), flag: FLAG_FAP },
    ],
    linkedFaps: ["head_pitch", "head_yaw", "head_roll"].map((name) => index(tables.faps, name)),
    linkedBaps: axes.map((axis) => [index(tables.baps, `vc4_${axis}`), index(tables.baps, `skullbase_${axis}`)]),
  };
}

/**
 * Check a packet's size, magic, version, flags and CRC; return its header.
 * @param {Uint8Array} packet the message.
 * @param {object} [options] the checks' settings.
 * @param {number} [options.maxPacketBytes=1400] size limit [bytes].
 * @param {number|null} [options.streamId=null] the stream a P frame must belong to.
 * @param {number|null} [options.nearSeq=null] a sequence number close to a P frame's.
 * @returns {{flags: number, streamId: number, seq: number, refSeq: number, timestampMs: number|null, intra: boolean}}
 *   the header.
 * @throws {PacketError} oversized, truncated, bad_magic, bad_version, bad_flags, bad_crc.
 * @throws {MissingReferenceError} a P frame without a stream to check it against.
 */
export function parseHeader(packet, { maxPacketBytes = DEFAULT_MAX_PACKET_BYTES, streamId = null, nearSeq = null } = {}) {
  const n = packet.length;
  if (n > maxPacketBytes) throw new PacketError("oversized", `${n} bytes, limit max_packet_bytes=${maxPacketBytes}`);
  if (n < P_HEADER_BYTES + P_CHECK_BYTES) {
    throw new PacketError("truncated", `${n} bytes, a packet has at least ${P_HEADER_BYTES + P_CHECK_BYTES}`);
  }
  const byte0 = packet[0];
  if (byte0 >> 5 !== MAGIC) throw new PacketError("bad_magic", `first byte 0x${byte0.toString(16)}: its top 3 bits are not 0b101`);
  if (((byte0 >> 3) & 0x3) !== VERSION) {
    throw new PacketError("bad_version", `version ${(byte0 >> 3) & 0x3}, this decoder reads version ${VERSION}`);
  }
  if (!(byte0 & (FLAG_BAP | FLAG_FAP))) throw new PacketError("bad_flags", `flags 0x${(byte0 & 7).toString(16)}: no BAP or FAP section`);
  if (byte0 & FLAG_INTRA) {
    if (n < INTRA_HEADER_BYTES + INTRA_CRC_BYTES) {
      throw new PacketError("truncated", `${n} bytes, an intra frame has at least ${INTRA_HEADER_BYTES + INTRA_CRC_BYTES}`);
    }
    if (crc32(packet.subarray(0, n - INTRA_CRC_BYTES)) !== readU32(packet, n - INTRA_CRC_BYTES)) {
      throw new PacketError("bad_crc", "CRC-32 does not match the packet's bytes");
    }
    const seq = readU32(packet, 5);
    return { flags: byte0 & 7, streamId: readU32(packet, 1), seq, refSeq: seq, timestampMs: readU32(packet, 9), intra: true };
  }
  if (streamId === null || nearSeq === null) {
    throw new MissingReferenceError("predictive frame before any intra frame of its stream");
  }
  const seq = mod(nearSeq + mod(packet[1] - nearSeq + 128, 256) - 128, SEQ_MODULO);
  if (pCheck(streamId, seq, packet.subarray(0, n - P_CHECK_BYTES)) !== packet[n - 1]) {
    throw new PacketError("bad_crc", `check byte does not match (corrupt, or not frame ~${nearSeq} of stream ${streamId})`);
  }
  return { flags: byte0 & 7, streamId, seq, refSeq: mod(seq - 1, SEQ_MODULO), timestampMs: null, intra: false };
}

function floorDiv(a, b) {
  return Math.floor(a / b);
}

/**
 * Turns packets back into frames, keeping the predictive reference (the Python `FbaDecoder`).
 *
 * A decoded frame is `{bapValues, bapMask, fapValues, fapMask, viseme, expression, timestampMs,
 * seq, streamId, intra}`: values [parameter units] and masks (0/1) as Int32Array / Uint8Array, or
 * null where the packet has no such section; `viseme` (4) and `expression` (6) only with FAPs.
 */
export class FbaDecoder {
  /**
   * @param {object} tables from {@link codecTables}.
   * @param {object} [options] settings.
   * @param {number} [options.maxPacketBytes=1400] larger packets are rejected [bytes].
   */
  constructor(tables, { maxPacketBytes = DEFAULT_MAX_PACKET_BYTES } = {}) {
    this.tables = tables;
    this.maxPacketBytes = maxPacketBytes;
    const { contexts, models } = makeModels();
    this.contexts = contexts;
    this.models = models;
    this.state = null;
  }

  /** The starting probabilities of every context (for the conformance check). */
  initialProbabilities() {
    return this.contexts.initial();
  }

  /** Forget the reference (the next predictive frame raises MissingReferenceError). */
  reset() {
    this.state = null;
  }

  /**
   * Decode one packet.
   * @param {Uint8Array} packet the message.
   * @returns {object} the frame.
   * @throws {PacketError} malformed; the reference is kept.
   * @throws {MissingReferenceError} a P frame whose reference was not the last decoded frame.
   */
  decode(packet) {
    const last = this.state;
    const header = parseHeader(packet, {
      maxPacketBytes: this.maxPacketBytes,
      streamId: last === null ? null : last.streamId,
      nearSeq: last === null ? null : mod(last.seq + 1, SEQ_MODULO),
    });
    if (!header.intra && last !== null && last.seq !== header.refSeq) {
      throw new MissingReferenceError(
        `frame ${header.seq} of stream ${header.streamId} refers to frame ${header.refSeq}; ` +
          `last decoded: ${last.seq}; waiting for an intra frame`,
      );
    }
    const code = header.intra
      ? packet.subarray(INTRA_HEADER_BYTES, packet.length - INTRA_CRC_BYTES)
      : packet.subarray(P_HEADER_BYTES, packet.length - P_CHECK_BYTES);
    const probs = header.intra || last === null ? this.contexts.initial() : last.probs.slice();
    const coder = new BinaryDecoder(code, probs);
    let state;
    let fields;
    try {
      [state, fields] = this.decodePayload(coder, header, last);
      coder.finish();
    } catch (err) {
      if (err instanceof CodeError) throw new PacketError("bad_code", err.message);
      throw err;
    }
    this.state = state;
    return { ...fields, timestampMs: state.timestampMs, seq: header.seq, streamId: header.streamId, intra: header.intra };
  }

  decodePayload(coder, header, last) {
    const models = this.models;
    let state;
    if (header.intra) {
      state = newState(header.streamId, header.seq, header.timestampMs, 0, coder.probs);
      state.intervalMs = coder.uint(models.misc);
    } else {
      const predicted = last.timestampMs + last.intervalMs;
      const timestamp = mod(predicted + coder.sint(models.time), SEQ_MODULO);
      state = copyForNext(last, header.seq, timestamp);
      state.probs = coder.probs;
    }
    const fields = { bapValues: null, bapMask: null, fapValues: null, fapMask: null };
    const kinds = this.tables.kinds;
    if (!header.intra) {
      const present = kinds.filter((k) => header.flags & k.flag).map((k) => k.kind);
      const had = Object.keys(state.sections).sort();
      if (present.join() !== had.join()) {
        throw new PacketError("bad_flags", `P frame sections [${present}] differ from its reference's`);
      }
    }
    for (const k of kinds) {
      if (header.flags & k.flag) this.decodeSection(coder, state, k, header.intra, fields);
    }
    return [state, fields];
  }

  decodeMask(coder, n, kind) {
    const mask = new Uint8Array(n);
    let end = 0;
    const runs = coder.uint(this.models.misc);
    if (runs > n) throw new PacketError("bad_field", `${kind} mask of ${runs} runs over ${n} parameters`);
    for (let r = 0; r < runs; r += 1) {
      const start = end + coder.uint(this.models.misc);
      end = start + coder.uint(this.models.misc) + 1;
      if (end > n) throw new PacketError("bad_field", `${kind} mask run ends at ${end} > ${n} parameters`);
      mask.fill(1, start, end);
    }
    return mask;
  }

  linkedPredictions(state, scale) {
    const bap = state.sections.bap;
    const predictions = new Map();
    if (bap === undefined) return predictions;
    const bapSteps = this.tables.kinds[0].steps;
    const fapSteps = this.tables.kinds[1].steps;
    this.tables.linkedFaps.forEach((fapIndex, a) => {
      const used = this.tables.linkedBaps[a].filter((i) => bap.mask[i]);
      if (used.length) {
        let radiansE5 = 0;
        for (const i of used) radiansE5 += bap.q[i] * bapSteps[i];
        radiansE5 *= bap.scale;
        const step = fapSteps[fapIndex] * scale;
        predictions.set(fapIndex, floorDiv(2 * radiansE5 + step, 2 * step)); // round half up
      }
    });
    return predictions;
  }

  decodeSection(coder, state, k, intra, fields) {
    const { kind, n, steps } = k;
    const models = this.models;
    let section;
    if (intra) {
      const scale = coder.uint(models.misc);
      if (scale < 1 || scale > MAX_QUANT_SCALE) {
        throw new PacketError("bad_field", `${kind} quantiser scale ${scale} (must be 1-${MAX_QUANT_SCALE})`);
      }
      const mask = this.decodeMask(coder, n, kind);
      section = { q: new Float64Array(n), mask, scale, bucket: new Uint8Array(n).fill(1) };
      const linked = kind === "fap" ? this.linkedPredictions(state, scale) : new Map();
      for (let i = 0; i < n; i += 1) {
        if (!mask[i]) continue;
        section.q[i] = linked.has(i) ? linked.get(i) + coder.sint(models.linked) : coder.sint(models.intra[kind]);
      }
    } else {
      section = state.sections[kind];
      if (coder.bit(models.maskChanged)) section.mask = this.decodeMask(coder, n, kind);
      const residual = models.residual[kind];
      const linked = kind === "fap" ? this.linkedPredictions(state, section.scale) : new Map();
      for (let i = 0; i < n; i += 1) {
        if (!section.mask[i]) continue;
        if (linked.has(i)) {
          section.q[i] = linked.get(i) + coder.sint(models.linked);
        } else {
          const difference = coder.sint(residual[section.bucket[i]]);
          section.bucket[i] = bucket(difference);
          section.q[i] += difference;
        }
      }
    }
    const values = new Float64Array(n);
    for (let i = 0; i < n; i += 1) {
      if (!section.mask[i]) continue;
      values[i] = section.q[i] * steps[i] * section.scale;
      if (Math.abs(values[i]) > MAX_ABS_VALUE) {
        throw new PacketError("bad_field", `a decoded ${kind} value exceeds |${MAX_ABS_VALUE}|`);
      }
    }
    state.sections[kind] = section;
    fields[`${kind}Values`] = values;
    fields[`${kind}Mask`] = section.mask.slice();
    if (kind === "fap") {
      const viseme = [0, 0, 0, 0];
      const expression = [0, 0, 0, 0, 0, 0];
      if (section.mask[0]) {
        if (intra || coder.bit(models.fap12Same)) {
          const v = coder.bits(16);
          viseme.splice(0, 4, v >> 12, (v >> 8) & 0xf, (v >> 1) & 0x7f, v & 1);
        } else {
          viseme.splice(0, 4, ...state.viseme);
        }
        state.viseme = viseme.slice();
      }
      if (section.mask[1]) {
        if (intra || coder.bit(models.fap12Same)) {
          const e = coder.bits(24);
          expression.splice(0, 6, e >> 21, (e >> 10) & 0xff, (e >> 18) & 0x7, (e >> 2) & 0xff, (e >> 1) & 1, e & 1);
        } else {
          expression.splice(0, 6, ...state.expression);
        }
        state.expression = expression.slice();
      }
      fields.viseme = viseme;
      fields.expression = expression;
    }
  }
}

function newState(streamId, seq, timestampMs, intervalMs, probs) {
  return {
    streamId,
    seq,
    timestampMs,
    intervalMs,
    probs,
    sections: {},
    viseme: [0, 0, 0, 0],
    expression: [0, 0, 0, 0, 0, 0],
  };
}

function copyForNext(state, seq, timestampMs) {
  const sections = {};
  for (const [kind, s] of Object.entries(state.sections)) {
    sections[kind] = { q: s.q.slice(), mask: s.mask, scale: s.scale, bucket: s.bucket.slice() };
  }
  return {
    streamId: state.streamId,
    seq,
    timestampMs,
    intervalMs: seqDelta(timestampMs, state.timestampMs),
    probs: state.probs,
    sections,
    viseme: state.viseme,
    expression: state.expression,
  };
}
