/**
 * Decoded BAP/FAP frames -> avatar joint positions, through the avatar document's map: the rules
 * of `animation_to_poses` in `retarget/fba/conversion.py` (see `retarget/web_avatar.py`).
 * @module pose
 */

/** Turns frames into joint positions, holding what a frame does not send. */
export class PoseState {
  /** @param {object} avatar a validated avatar document. */
  constructor(avatar) {
    this.avatar = avatar;
    this.q = Float64Array.from(avatar.rest_qpos);
    const map = avatar.map;
    this.unit = map.bap_unit_rad;
    this.neck = map.neck_baps.map((id) => id - 1);
    this.lower = new Float64Array(avatar.nq).fill(-Infinity);
    this.upper = new Float64Array(avatar.nq).fill(Infinity);
    for (const joint of avatar.joints) {
      [this.lower[joint.qpos], this.upper[joint.qpos]] = joint.range;
    }
    this.bapIds = new Set(map.bap.flatMap((entry) => entry.ids));
    this.fapIds = new Set([...map.fap.flatMap((entry) => entry.ids), ...map.head.map((entry) => entry.fap)]);
  }

  /**
   * Apply one decoded frame to the held pose.
   * @param {object} frame from the decoder.
   */
  apply(frame) {
    const { q, unit } = this;
    const map = this.avatar.map;
    let neckFromBaps = false;
    if (frame.bapValues !== null) {
      const { bapValues: v, bapMask: m } = frame;
      for (const entry of map.bap) {
        let sum = 0;
        let present = false;
        for (const id of entry.ids) {
          if (m[id - 1]) {
            sum += v[id - 1];
            present = true;
          }
        }
        if (present) q[entry.qpos] = sum * unit;
      }
      neckFromBaps = this.neck.some((i) => m[i]);
    }
    if (frame.fapValues !== null) {
      const { fapValues: v, fapMask: m } = frame;
      for (const entry of map.fap) {
        const source = entry.ids.find((id) => m[id - 1]);
        if (source !== undefined) q[entry.qpos] = v[source - 1] * entry.scale;
      }
      if (!neckFromBaps) {
        for (const entry of map.head) {
          if (m[entry.fap - 1]) q[entry.qpos] = v[entry.fap - 1] * unit;
        }
      }
    }
  }

  /** @returns {Float64Array} the pose to show: the held one clipped to the joint limits. */
  shown() {
    const out = new Float64Array(this.q.length);
    for (let i = 0; i < out.length; i += 1) out[i] = Math.min(Math.max(this.q[i], this.lower[i]), this.upper[i]);
    return out;
  }

  /**
   * How many of a frame's parameters move a joint of this avatar.
   * @param {object} frame from the decoder.
   * @returns {{sent: number, used: number}} masked parameters, and those the map reads.
   */
  coverage(frame) {
    let sent = 0;
    let used = 0;
    const count = (mask, ids) => {
      if (mask === null) return;
      mask.forEach((on, i) => {
        if (!on) return;
        sent += 1;
        if (ids.has(i + 1)) used += 1;
      });
    };
    count(frame.bapMask, this.bapIds);
    count(frame.fapMask, this.fapIds);
    return { sent, used };
  }
}
