/**
 * What the overlay shows: rates over a sliding window (frames per second, kbit/s) and the latency
 * read from the packets' timestamps.
 * @module meters
 */

/**
 * The `p`-quantile (0-1) of some numbers, linear between order statistics (numpy's default).
 * @param {number[]} values the sample.
 * @param {number} p the quantile, 0-1.
 * @returns {number} NaN for an empty sample.
 */
export function quantile(values, p) {
  if (!values.length) return NaN;
  const sorted = Float64Array.from(values).sort();
  const at = (sorted.length - 1) * p;
  const lo = Math.floor(at);
  const hi = Math.min(lo + 1, sorted.length - 1);
  return sorted[lo] + (sorted[hi] - sorted[lo]) * (at - lo);
}

/** Events (and their sizes) in the last `windowS` seconds. */
export class RateMeter {
  /** @param {number} [windowS=2] the window [s]. */
  constructor(windowS = 2) {
    this.windowS = windowS;
    this.events = [];
  }

  /**
   * Count an event.
   * @param {number} nowS its time [s].
   * @param {number} [size=1] its size (e.g. bytes).
   */
  add(nowS, size = 1) {
    this.events.push([nowS, size]);
    this.trim(nowS);
  }

  trim(nowS) {
    let drop = 0;
    while (drop < this.events.length && this.events[drop][0] < nowS - this.windowS) drop += 1;
    if (drop) this.events.splice(0, drop);
  }

  /**
   * Events per second over the window.
   * @param {number} nowS [s].
   * @returns {number} the rate [1/s] (0 before two events).
   */
  rate(nowS) {
    this.trim(nowS);
    return this.events.length / this.windowS;
  }

  /**
   * Sizes per second over the window.
   * @param {number} nowS [s].
   * @returns {number} [size unit/s].
   */
  sizeRate(nowS) {
    this.trim(nowS);
    return this.events.reduce((sum, e) => sum + e[1], 0) / this.windowS;
  }
}

/**
 * Latency from packet timestamps. The sender's clock is not known, so the latency of a frame is
 * how much later than expected it arrives: (arrival - timestamp) minus the smallest such offset of
 * the stream, i.e. the delay over the fastest frame (queueing, jitter, a stalled sender). A
 * restarted stream starts anew; so does a stream whose offset fell by more than `resyncMs`.
 */
export class LatencyMeter {
  /** @param {number} [windowS=10] how long latencies are kept for the median and p90 [s]. */
  constructor(windowS = 10) {
    this.windowS = windowS;
    this.reset();
  }

  /** Forget the stream (a restart). */
  reset() {
    this.base = null;
    this.samples = [];
  }

  /**
   * One frame.
   * @param {number} arrivalMs its arrival [ms] (the page's monotonic clock).
   * @param {number} timestampMs its packet timestamp [ms].
   * @returns {number} its latency [ms].
   */
  add(arrivalMs, timestampMs) {
    const offset = arrivalMs - timestampMs;
    if (this.base === null || offset < this.base) this.base = offset;
    const latency = offset - this.base;
    this.samples.push([arrivalMs, latency]);
    while (this.samples.length && this.samples[0][0] < arrivalMs - this.windowS * 1e3) this.samples.shift();
    return latency;
  }

  /** @returns {{median: number, p90: number}} over the window [ms] (NaN before a frame). */
  summary() {
    const values = this.samples.map((s) => s[1]);
    return { median: quantile(values, 0.5), p90: quantile(values, 0.9) };
  }
}
