/**
 * The receiver's rules: loss, reordering, duplicates, restarts and jumps, with a bounded jitter
 * buffer. A sans-I/O port of `FbaReceiver` in `retarget/net/udp.py` (its module docstring states
 * the rules); the caller hands it each message with its arrival time and asks for due frames.
 * Over a WebSocket nothing is lost or reordered, but a sender restart (a new stream id), garbage
 * and an old stream's frames are handled the same way as over UDP.
 * @module receiver
 */

import { FbaDecoder, PacketError, REASONS, SEQ_MODULO, mod, parseHeader, seqDelta } from "./codec.js";

/** How far ahead of the highest sequence number received an intra frame is followed at once [frames]. */
export const MAX_FORWARD_JUMP = 256;
/** How far behind the next frame to deliver an intra frame is only late [frames]. */
export const MAX_BACKWARD_JUMP = 1000;
/** What `stats.dropped` counts beyond the codec's reasons. */
export const RECEIVER_REASONS = ["duplicate", "late", "out_of_window"];
const SEEN_WINDOW = 64n;
const SEEN_MASK = (1n << SEEN_WINDOW) - 1n;

/** @returns {object} fresh counters (they only ever grow; the Python `StreamStats`). */
export function newStats() {
  const dropped = {};
  for (const reason of [...REASONS, ...RECEIVER_REASONS]) dropped[reason] = 0;
  return { received: 0, bytes: 0, decoded: 0, dropped, lost: 0, duplicates: 0, reordered: 0, restarts: 0, jumps: 0 };
}

/**
 * All dropped messages.
 * @param {object} stats from {@link newStats}.
 * @returns {number} the sum over reasons.
 */
export function droppedTotal(stats) {
  return Object.values(stats.dropped).reduce((a, b) => a + b, 0);
}

/** Receives FBA packets and returns decoded frames in order. */
export class StreamReceiver {
  /**
   * @param {object} tables from {@link import("./codec.js").codecTables}.
   * @param {object} [options] settings (the Python receiver's defaults).
   * @param {number} [options.bufferFrames=8] jitter buffer slots.
   * @param {number} [options.maxDelayS=0.1] longest wait for a missing earlier frame [s].
   * @param {number} [options.maxPacketBytes=1400] larger messages are dropped [bytes].
   */
  constructor(tables, { bufferFrames = 8, maxDelayS = 0.1, maxPacketBytes = 1400 } = {}) {
    if (!(bufferFrames >= 1) || !(maxDelayS >= 0)) throw new RangeError("bufferFrames must be >= 1 and maxDelayS >= 0");
    this.bufferFrames = bufferFrames;
    this.maxDelayS = maxDelayS;
    this.maxPacketBytes = maxPacketBytes;
    this.stats = newStats();
    this.decoder = new FbaDecoder(tables, { maxPacketBytes });
    this.slots = new Array(bufferFrames).fill(null);
    this.stream = null;
    this.next = null;
    this.highest = null;
    this.seen = 0n;
    this.held = null;
  }

  /**
   * Take one message that arrived at `nowS`; returns the frames now due (as one UDP poll does).
   * Never throws for a bad message: it is counted in `stats` and dropped.
   * @param {Uint8Array} packet the message.
   * @param {number} nowS its arrival time [s] (monotonic).
   * @returns {object[]} decoded frames, in order.
   */
  receive(packet, nowS) {
    const frames = [];
    this.accept(packet, nowS, frames);
    this.releaseDue(nowS, frames, false);
    return frames;
  }

  /**
   * Frames whose wait for a missing earlier frame is over at `nowS`.
   * @param {number} nowS [s].
   * @returns {object[]} decoded frames.
   */
  poll(nowS) {
    const frames = [];
    this.releaseDue(nowS, frames, false);
    return frames;
  }

  /**
   * Deliver every buffered frame now (skipping gaps).
   * @param {number} nowS [s].
   * @returns {object[]} decoded frames.
   */
  flush(nowS) {
    const frames = [];
    this.releaseDue(nowS, frames, true);
    return frames;
  }

  /** @returns {number} frames waiting in the jitter buffer. */
  buffered() {
    return this.slots.filter((s) => s !== null).length;
  }

  drop(reason) {
    this.stats.dropped[reason] += 1;
  }

  accept(packet, nowS, frames) {
    this.stats.received += 1;
    this.stats.bytes += packet.length;
    let header;
    try {
      header = parseHeader(packet, { maxPacketBytes: this.maxPacketBytes, streamId: this.stream, nearSeq: this.highest });
    } catch (err) {
      if (err instanceof PacketError) {
        this.drop(err.reason);
        return;
      }
      throw err;
    }
    if (header.intra) {
      if (header.streamId !== this.stream || this.next === null) {
        this.restart(header, nowS, frames);
      } else if (!this.inWindow(header.seq)) {
        if (!this.confirmsHeld(header)) {
          this.held = header;
          this.drop("out_of_window");
          return;
        }
        this.jump(header, nowS, frames);
      }
    }
    this.held = null;
    this.track(header, packet.slice(), nowS, frames);
  }

  inWindow(seq) {
    return seqDelta(seq, this.highest) <= MAX_FORWARD_JUMP && seqDelta(seq, this.next) >= -MAX_BACKWARD_JUMP;
  }

  confirmsHeld(header) {
    if (this.held === null) return false;
    const ahead = seqDelta(header.seq, this.held.seq);
    return ahead > 0 && ahead <= MAX_FORWARD_JUMP;
  }

  restart(header, nowS, frames) {
    if (this.stream !== null) {
      this.releaseDue(nowS, frames, true);
      this.stats.restarts += 1;
    }
    this.follow(header);
  }

  jump(header, nowS, frames) {
    this.releaseDue(nowS, frames, true);
    const ahead = seqDelta(header.seq, this.next);
    if (ahead > 0) {
      this.stats.lost += ahead;
      this.stats.jumps += 1;
    } else {
      this.stats.restarts += 1;
    }
    this.follow(header);
  }

  follow(header) {
    this.stream = header.streamId;
    this.next = header.seq;
    this.highest = mod(header.seq - 1, SEQ_MODULO);
    this.seen = 0n;
    this.slots = new Array(this.bufferFrames).fill(null);
    this.decoder.reset();
  }

  track(header, packet, nowS, frames) {
    if (this.next === null || this.highest === null) return;
    const ahead = seqDelta(header.seq, this.highest);
    if (ahead > 0) {
      const shift = BigInt(Math.min(ahead, 64));
      this.seen = ((this.seen << shift) | 1n) & SEEN_MASK;
      this.highest = header.seq;
    } else {
      const back = -ahead;
      if (back < 64 && (this.seen >> BigInt(back)) & 1n) {
        this.stats.duplicates += 1;
        this.drop("duplicate");
        return;
      }
      if (back < 64) this.seen |= 1n << BigInt(back);
      this.stats.reordered += 1;
    }
    if (seqDelta(header.seq, this.next) < 0) {
      this.drop("late");
      return;
    }
    if (this.slots.every((s) => s !== null)) {
      this.skipToOldest();
      this.deliverInOrder(frames);
    }
    const free = this.slots.findIndex((s) => s === null);
    this.slots[free] = { seq: header.seq, arrival: nowS, packet };
  }

  skipToOldest() {
    let oldest = null;
    for (const slot of this.slots) {
      if (slot !== null && (oldest === null || seqDelta(slot.seq, this.next) < seqDelta(oldest.seq, this.next))) oldest = slot;
    }
    if (oldest !== null && this.next !== null) {
      this.stats.lost += seqDelta(oldest.seq, this.next);
      this.next = oldest.seq;
    }
  }

  deliverInOrder(frames) {
    while (this.next !== null) {
      const index = this.slots.findIndex((s) => s !== null && s.seq === this.next);
      if (index < 0) return;
      const { packet } = this.slots[index];
      this.slots[index] = null;
      this.decode(packet, frames);
      this.next = mod(this.next + 1, SEQ_MODULO);
    }
  }

  releaseDue(nowS, frames, force) {
    for (;;) {
      this.deliverInOrder(frames);
      const waiting = this.slots.filter((s) => s !== null);
      if (!waiting.length) return;
      const oldestArrival = Math.min(...waiting.map((s) => s.arrival));
      if (!(force || nowS - oldestArrival >= this.maxDelayS)) return;
      this.skipToOldest();
    }
  }

  decode(packet, frames) {
    try {
      frames.push(this.decoder.decode(packet));
      this.stats.decoded += 1;
    } catch (err) {
      if (!(err instanceof PacketError)) throw err;
      this.drop(err.reason);
    }
  }
}
