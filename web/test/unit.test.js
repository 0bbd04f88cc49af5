// Unit tests of the page's modules that need no golden stream (those are in conformance.test.js).
import assert from "node:assert/strict";
import { test } from "node:test";

import { BinaryDecoder, CodeError, ContextSet } from "../src/arithmetic.js";
import { AvatarError, validateAvatar } from "../src/avatar.js";
import { MissingReferenceError, PacketError, codecTables, parseHeader, seqDelta } from "../src/codec.js";
import { crc32 } from "../src/crc32.js";
import { forwardKinematics, quatMul, rotate } from "../src/kinematics.js";
import { LatencyMeter, RateMeter, quantile } from "../src/meters.js";
import { PoseState } from "../src/pose.js";
import { StreamReceiver } from "../src/receiver.js";
import { loadTables } from "./tables.js";

const CODEC = { packetFormat: 3, numBaps: 296, numFaps: 68 };

test("crc32 is zlib's", () => {
  assert.equal(crc32(new TextEncoder().encode("123456789")), 0xcbf43926);
  const a = new TextEncoder().encode("1234");
  const b = new TextEncoder().encode("56789");
  assert.equal(crc32(b, crc32(a)), 0xcbf43926); // continued, as zlib.crc32(b, crc32(a))
});

test("sequence numbers wrap", () => {
  assert.equal(seqDelta(2, 2 ** 32 - 3), 5);
  assert.equal(seqDelta(2 ** 32 - 3, 2), -5);
  assert.equal(seqDelta(2 ** 31 + 10, 10), -(2 ** 31));
});

test("the tables hold 296 BAPs and 68 FAPs and the linked head parameters", () => {
  const tables = loadTables();
  assert.equal(tables.baps.length, 296);
  assert.equal(tables.faps.length, 68);
  const codec = codecTables(tables);
  assert.deepEqual(codec.linkedFaps, [47, 48, 49]); // head_pitch, head_yaw, head_roll (ids 48-50)
  assert.deepEqual(codec.linkedBaps, [[61, 49], [60, 48], [59, 47]]); // vc4_*, skullbase_* (ids 62/50, 61/49, 60/48)
});

test("a header is checked before anything is decoded", () => {
  const cases = [
    [new Uint8Array(1401).fill(0xa9), "oversized"],
    [new Uint8Array([0xa9, 0]), "truncated"],
    [new Uint8Array([0x09, 0, 0]), "bad_magic"],
    [new Uint8Array([0xb1, 0, 0]), "bad_version"],
    [new Uint8Array([0xb9, 0, 0]), "bad_flags"],
    [new Uint8Array([0xbb, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16]), "bad_crc"],
  ];
  for (const [packet, reason] of cases) {
    assert.throws(() => parseHeader(packet), (err) => err instanceof PacketError && err.reason === reason, reason);
  }
  assert.throws(() => parseHeader(new Uint8Array([0xba, 0, 0])), MissingReferenceError);
});

test("code bytes an encoder never writes are refused", () => {
  const contexts = new ContextSet();
  const model = contexts.intModel(0.5);
  // a zero costs less than a byte: the encoder's termination of one zero is no byte at all
  const empty = new BinaryDecoder(new Uint8Array(0), contexts.initial());
  assert.equal(empty.uint(model), 0);
  empty.finish();
  const padded = new BinaryDecoder(new Uint8Array([0]), contexts.initial());
  assert.equal(padded.uint(model), 0);
  assert.throws(() => padded.finish(), CodeError);
  const ones = new BinaryDecoder(new Uint8Array(40).fill(0xff), contexts.initial());
  assert.throws(() => ones.uint(model), CodeError); // a prefix of 32 ones
});

test("the receiver never throws on garbage and counts it", () => {
  const receiver = new StreamReceiver(codecTables(loadTables()));
  for (let k = 0; k < 200; k += 1) {
    const packet = new Uint8Array(k % 40).map((_, i) => (i * 37 + k * 11) & 0xff);
    if (packet.length) packet[0] = 0xa0 | (k & 0x1f);
    assert.deepEqual(receiver.receive(packet, k * 0.04), []);
  }
  const { dropped, received } = receiver.stats;
  assert.equal(received, 200);
  assert.equal(Object.values(dropped).reduce((a, b) => a + b, 0), 200);
});

/** A two-body arm: a hinge about z at the origin, a slide along x, a hinge about x offset by 1 m. */
function tinyAvatar() {
  return {
    format: "retarget-avatar",
    version: 1,
    name: "tiny",
    nq: 3,
    qpos0: [0, 0, 0],
    rest_qpos: [0, 0, 0],
    fba: { packet_format: 3, num_baps: 296, num_faps: 68 },
    bodies: [
      { name: "world", parent: -1, pos: [0, 0, 0], quat: [1, 0, 0, 0], joints: [] },
      { name: "upper", parent: 0, pos: [0, 0, 1], quat: [1, 0, 0, 0], joints: [0, 1] },
      { name: "lower", parent: 1, pos: [1, 0, 0], quat: [1, 0, 0, 0], joints: [2] },
    ],
    joints: [
      { name: "turn", type: "hinge", body: 1, qpos: 0, pos: [0, 0, 0], axis: [0, 0, 1], range: [-1, 1] },
      { name: "reach", type: "slide", body: 1, qpos: 1, pos: [0, 0, 0], axis: [1, 0, 0], range: [0, 0.5] },
      { name: "bend", type: "hinge", body: 2, qpos: 2, pos: [0, 1, 0], axis: [1, 0, 0], range: [-2, 2] },
    ],
    geoms: [{ name: "g", body: 2, type: "sphere", size: [0.1, 0, 0], pos: [0, 0, 0], quat: [1, 0, 0, 0], rgba: [1, 1, 1, 1], group: 0 }],
    cameras: [{ name: "front", body: 0, pos: [0, -3, 1], quat: [Math.SQRT1_2, Math.SQRT1_2, 0, 0], fovy_deg: 45 }],
    lights: [],
    map: {
      bap_unit_rad: 1e-5,
      bap: [{ joint: "turn", qpos: 0, ids: [49, 61] }],
      fap: [{ joint: "reach", qpos: 1, ids: [3, 4], scale: 0.001 }],
      head: [{ joint: "bend", qpos: 2, fap: 49 }],
      neck_baps: [49, 61],
    },
  };
}

test("forward kinematics turns and slides about the joints' anchors", () => {
  const avatar = validateAvatar(tinyAvatar(), CODEC);
  const close = (a, b) => a.every((v, i) => Math.abs(v - b[i]) < 1e-12);
  const rest = forwardKinematics(avatar, [0, 0, 0]);
  assert.ok(close(rest.xpos[2], [1, 0, 1]));
  const turned = forwardKinematics(avatar, [Math.PI / 2, 0.5, 0]); // turned 90 deg about z, then 0.5 along the turned x
  assert.ok(close(turned.xpos[1], [0, 0.5, 1]), `${turned.xpos[1]}`);
  assert.ok(close(turned.xpos[2], [0, 1.5, 1]), `${turned.xpos[2]}`);
  // a hinge whose anchor is 1 m off the body origin: the body swings about the anchor
  const bent = forwardKinematics(avatar, [0, 0, Math.PI]);
  assert.ok(close(bent.xpos[2], [1, 2, 1]), `${bent.xpos[2]}`);
  assert.ok(close(rotate(quatMul([Math.SQRT1_2, 0, 0, Math.SQRT1_2], [1, 0, 0, 0]), [1, 0, 0]), [0, 1, 0]));
});

test("frames pose the avatar: sums, fallbacks, the head rule, held values and clipping", () => {
  const pose = new PoseState(validateAvatar(tinyAvatar(), CODEC));
  const frame = (baps, faps) => {
    const f = { bapValues: null, bapMask: null, fapValues: null, fapMask: null };
    if (baps) {
      f.bapValues = new Float64Array(296);
      f.bapMask = new Uint8Array(296);
      for (const [id, v] of Object.entries(baps)) [f.bapValues[id - 1], f.bapMask[id - 1]] = [v, 1];
    }
    if (faps) {
      f.fapValues = new Float64Array(68);
      f.fapMask = new Uint8Array(68);
      for (const [id, v] of Object.entries(faps)) [f.fapValues[id - 1], f.fapMask[id - 1]] = [v, 1];
    }
    return f;
  };
  pose.apply(frame({ 49: 30000, 61: 20000 }, { 4: 200, 49: 100000 }));
  let q = pose.shown();
  assert.ok(Math.abs(q[0] - 0.5) < 1e-12); // (30000 + 20000) * 1e-5
  assert.ok(Math.abs(q[1] - 0.2) < 1e-12); // the fallback FAP 4, 200 * 0.001
  assert.equal(q[2], 0); // the BAPs animate the neck: FAP 49 is not read into the head
  pose.apply(frame(null, { 3: 900, 49: 150000 }));
  q = pose.shown();
  assert.ok(Math.abs(q[0] - 0.5) < 1e-12); // held
  assert.equal(q[1], 0.5); // 0.9 clipped to the range
  assert.ok(Math.abs(pose.q[1] - 0.9) < 1e-12); // the held value is not clipped
  assert.ok(Math.abs(q[2] - 1.5) < 1e-12); // no neck BAP in this frame: the head FAP drives it
  assert.deepEqual(pose.coverage(frame({ 100: 1 }, { 60: 1 })), { sent: 2, used: 0 });
  assert.deepEqual(pose.coverage(frame({ 49: 1 }, null)), { sent: 1, used: 1 });
});

test("an avatar document that does not fit is refused with a message", () => {
  const cases = [
    [(d) => (d.format = "gltf"), /format "gltf"/],
    [(d) => (d.version = 2), /version 2/],
    [(d) => (d.fba.packet_format = 2), /packet format 2/],
    [(d) => (d.bodies[2].parent = 5), /parent 5/],
    [(d) => (d.joints[0].type = "ball"), /"ball"/],
    [(d) => (d.joints[1].qpos = 7), /out of range/],
    [(d) => (d.map.bap[0].ids = [297]), /BAP ids/],
    [(d) => (d.cameras = []), /no camera/],
    [(d) => (d.geoms[0].size = [1, "a", 2]), /must be numbers/],
  ];
  for (const [breakIt, message] of cases) {
    const doc = tinyAvatar();
    breakIt(doc);
    assert.throws(() => validateAvatar(doc, CODEC), (err) => err instanceof AvatarError && message.test(err.message), String(message));
  }
  assert.throws(() => validateAvatar([], CODEC), AvatarError);
  assert.throws(() => validateAvatar(null, CODEC), AvatarError);
});

test("meters: quantiles, rates over a window, latency over the fastest frame", () => {
  assert.equal(quantile([3, 1, 2, 4], 0.5), 2.5);
  assert.ok(Number.isNaN(quantile([], 0.5)));
  const rate = new RateMeter(2);
  for (let k = 0; k < 100; k += 1) rate.add(k * 0.04, 10);
  assert.equal(rate.rate(3.96), 25.5); // 51 events within the last 2 s
  assert.equal(rate.sizeRate(3.96), 255);
  const latency = new LatencyMeter(10);
  assert.equal(latency.add(1000, 0), 0);
  assert.equal(latency.add(1060, 40), 20);
  assert.equal(latency.add(1070, 80), 0); // a faster frame: the new zero
  latency.reset();
  assert.ok(Number.isNaN(latency.summary().median));
});
