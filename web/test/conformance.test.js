// The page's decoder against the Python decoder, on golden streams that
// tests/test_web_conformance.py writes (it sets RETARGET_GOLDEN_DIR and runs this file):
// exactly the same frames (integers), counters, joint angles and body poses.
import assert from "node:assert/strict";
import { readFileSync, readdirSync, writeFileSync } from "node:fs";
import { join } from "node:path";
import { test } from "node:test";

import { validateAvatar } from "../src/avatar.js";
import { FbaDecoder, codecTables } from "../src/codec.js";
import { forwardKinematics } from "../src/kinematics.js";
import { PoseState } from "../src/pose.js";
import { StreamReceiver } from "../src/receiver.js";
import { loadTables } from "./tables.js";

const dir = process.env.RETARGET_GOLDEN_DIR;
const skip = dir ? false : "RETARGET_GOLDEN_DIR is not set: tests/test_web_conformance.py writes the golden streams and runs this";
const POSE_TOLERANCE = 1e-9; // [rad, m]
const KINEMATICS_TOLERANCE = 1e-9; // [m], quaternion components

const tables = loadTables();
const codec = codecTables(tables);
const codecInfo = { packetFormat: 3, numBaps: tables.baps.length, numFaps: tables.faps.length };
const report = { streams: 0, frames: 0, poses: 0, kinematic_poses: 0 };
const plain = (x) => (x === 0 ? 0 : x); // -0 is 0 in the Python record

function record(frame) {
  const out = { seq: frame.seq, stream_id: frame.streamId, intra: frame.intra, timestamp_ms: frame.timestampMs };
  for (const kind of ["bap", "fap"]) {
    const values = frame[`${kind}Values`];
    const mask = frame[`${kind}Mask`];
    if (values === null) {
      out[kind] = null;
    } else {
      const ids = [];
      const kept = [];
      mask.forEach((on, i) => {
        if (on) {
          ids.push(i + 1);
          kept.push(plain(values[i]));
        }
      });
      out[kind] = { ids, values: kept };
    }
  }
  out.viseme = frame.fapValues === null ? null : frame.viseme;
  out.expression = frame.fapValues === null ? null : frame.expression;
  return out;
}

const read = (name) => JSON.parse(readFileSync(join(dir, name), "utf8"));
const files = dir ? readdirSync(dir).filter((f) => f.startsWith("stream_")).sort() : [];

test("the decoder's contexts start where the Python coder's do", { skip }, () => {
  const { initial_probabilities: expected } = read("contexts.json");
  assert.deepEqual(new FbaDecoder(codec).initialProbabilities(), expected);
});

test("golden streams decode to the Python receiver's frames and counters", { skip }, async (t) => {
  const avatar = validateAvatar(read("kinematics_shipped.json").avatar, codecInfo);
  for (const file of files) {
    await t.test(file, () => {
      const golden = read(file);
      const receiver = new StreamReceiver(codec, {
        bufferFrames: golden.receiver.buffer_frames,
        maxDelayS: golden.receiver.max_delay_s,
      });
      const frames = [];
      for (const [time, b64] of golden.packets) frames.push(...receiver.receive(new Uint8Array(Buffer.from(b64, "base64")), time));
      frames.push(...receiver.flush(golden.end_s));
      const records = frames.map(record);
      assert.equal(records.length, golden.frames.length, `${golden.name}: frame count`);
      records.forEach((r, k) => assert.deepEqual(r, golden.frames[k], `${golden.name}: frame ${k}`));
      assert.deepEqual(receiver.stats, golden.stats, `${golden.name}: counters`);
      if (golden.poses) {
        const pose = new PoseState(avatar);
        frames.forEach((frame, k) => {
          pose.apply(frame);
          const shown = pose.shown();
          const worst = Math.max(...golden.poses[k].map((v, i) => Math.abs(v - shown[i])));
          assert.ok(worst <= POSE_TOLERANCE, `${golden.name}: frame ${k} joint angles differ by ${worst}`);
        });
        report.poses += frames.length;
      }
      report.streams += 1;
      report.frames += frames.length;
    });
  }
});

test("forward kinematics of avatar.json gives MuJoCo's body poses", { skip }, async (t) => {
  for (const file of ["kinematics_shipped.json", "kinematics_height_1.5.json"]) {
    await t.test(file, () => {
      const { avatar, poses } = read(file);
      validateAvatar(avatar, codecInfo);
      for (const { qpos, xpos, xquat } of poses) {
        const fk = forwardKinematics(avatar, qpos);
        xpos.forEach((p, b) => {
          const err = Math.max(...p.map((v, i) => Math.abs(v - fk.xpos[b][i])));
          assert.ok(err <= KINEMATICS_TOLERANCE, `${file}: body ${avatar.bodies[b].name} is ${err} m off`);
          const sign = Math.sign(xquat[b].reduce((s, v, i) => s + v * fk.xquat[b][i], 0)) || 1;
          const qerr = Math.max(...xquat[b].map((v, i) => Math.abs(v - sign * fk.xquat[b][i])));
          assert.ok(qerr <= KINEMATICS_TOLERANCE, `${file}: body ${avatar.bodies[b].name} orientation ${qerr} off`);
        });
        report.kinematic_poses += 1;
      }
    });
  }
});

test("report what was checked", { skip }, () => {
  writeFileSync(join(dir, "js_report.json"), JSON.stringify(report));
});
