/**
 * Forward kinematics of an avatar document (`/avatar.json`), as MuJoCo's `mj_kinematics` does it
 * for hinge and slide joints: body frames from the parent's, joints applied in order about their
 * anchors. Quaternions are `[w, x, y, z]` (MuJoCo order); positions [m].
 * @module kinematics
 */

/**
 * Hamilton product `a * b` of two wxyz quaternions.
 * @param {ArrayLike<number>} a first.
 * @param {ArrayLike<number>} b second.
 * @returns {number[]} the product.
 */
export function quatMul(a, b) {
  return [
    a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
    a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
    a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
    a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
  ];
}

/**
 * Rotate vector `v` by the unit quaternion `q`.
 * @param {ArrayLike<number>} q wxyz.
 * @param {ArrayLike<number>} v (3).
 * @returns {number[]} the rotated vector.
 */
export function rotate(q, v) {
  const [w, x, y, z] = q;
  // t = 2 * (q_xyz x v); v' = v + w t + q_xyz x t
  const tx = 2 * (y * v[2] - z * v[1]);
  const ty = 2 * (z * v[0] - x * v[2]);
  const tz = 2 * (x * v[1] - y * v[0]);
  return [
    v[0] + w * tx + (y * tz - z * ty),
    v[1] + w * ty + (z * tx - x * tz),
    v[2] + w * tz + (x * ty - y * tx),
  ];
}

function axisAngle(axis, angle) {
  const norm = Math.hypot(axis[0], axis[1], axis[2]) || 1;
  const s = Math.sin(angle / 2) / norm;
  return [Math.cos(angle / 2), axis[0] * s, axis[1] * s, axis[2] * s];
}

function normalise(q) {
  const n = Math.hypot(q[0], q[1], q[2], q[3]) || 1;
  return [q[0] / n, q[1] / n, q[2] / n, q[3] / n];
}

/**
 * World pose of every body for joint positions `qpos`.
 * @param {object} avatar a validated avatar document.
 * @param {ArrayLike<number>} qpos (nq) joint positions [rad, m].
 * @returns {{xpos: number[][], xquat: number[][]}} per body: position [m] and orientation (wxyz).
 */
export function forwardKinematics(avatar, qpos) {
  const n = avatar.bodies.length;
  const xpos = new Array(n);
  const xquat = new Array(n);
  xpos[0] = [0, 0, 0];
  xquat[0] = [1, 0, 0, 0];
  for (let b = 1; b < n; b += 1) {
    const body = avatar.bodies[b];
    const parentPos = xpos[body.parent];
    const parentQuat = xquat[body.parent];
    const offset = rotate(parentQuat, body.pos);
    let pos = [parentPos[0] + offset[0], parentPos[1] + offset[1], parentPos[2] + offset[2]];
    let quat = quatMul(parentQuat, body.quat);
    for (const j of body.joints) {
      const joint = avatar.joints[j];
      const q = qpos[joint.qpos] - avatar.qpos0[joint.qpos];
      if (joint.type === "slide") {
        const axis = rotate(quat, joint.axis);
        pos = [pos[0] + axis[0] * q, pos[1] + axis[1] * q, pos[2] + axis[2] * q];
      } else {
        const before = rotate(quat, joint.pos);
        const anchor = [pos[0] + before[0], pos[1] + before[1], pos[2] + before[2]];
        quat = quatMul(quat, axisAngle(joint.axis, q));
        const after = rotate(quat, joint.pos);
        pos = [anchor[0] - after[0], anchor[1] - after[1], anchor[2] - after[2]];
      }
    }
    xpos[b] = pos;
    xquat[b] = normalise(quat);
  }
  return { xpos, xquat };
}
