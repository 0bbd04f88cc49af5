"""The JavaScript decoder against the Python one: golden streams written here, decoded under Node.

The Python encoder writes the shared clips' BAP and FAP frames (and the shipped greeting gesture,
whose neck BAPs and head FAPs exercise the linked FAP prediction) at quantiser scales 1, 8 and 31,
one stream with visemes, expressions and changing masks, and one impaired stream: lost,
reordered and duplicated packets, garbage of every kind, a forward jump and a sender restart.
The Python receiver (:class:`retarget.net.FbaReceiver`, fed over a real loopback UDP socket and a
fake clock) gives the expected frames and counters; ``web/test/conformance.test.js`` (Node's test
runner) decodes the same packets with the page's receiver and must give exactly the same integers
and counts, the joint angles of :func:`retarget.fba.conversion.animation_to_poses`, and MuJoCo's
body poses from ``/avatar.json``. Node reports what it checked, so a run that checked nothing fails.
"""

from __future__ import annotations

import base64
import json
import os
import random
import shutil
import struct
import subprocess
import zlib
from pathlib import Path

import mujoco
import numpy as np
import pytest
from net_helpers import WAIT_S, FakeClock

from retarget.avatar import load_avatar
from retarget.fba import read_fba
from retarget.fba.conversion import animation_to_poses
from retarget.net import FbaEncoder, FbaFrame, FbaReceiver, FbaSender, animations_from_frames
from retarget.net.arithmetic import BinaryEncoder
from retarget.net.codec import (
    _CONTEXTS,
    _MODELS,
    FLAG_BAP,
    FLAG_INTRA,
    INTRA_HEADER,
    MAGIC,
    VERSION,
    parse_header,
)
from retarget.net.frame import frames_from_animations
from retarget.web_avatar import avatar_scene

REPO = Path(__file__).resolve().parents[1]
WEB = REPO / "web"
NODE = shutil.which("node")
pytestmark = pytest.mark.skipif(
    NODE is None or not (WEB / "node_modules").is_dir(),
    reason="node or web/node_modules missing (install Node.js >= 20 with npm, then `make web`)",
)

#: Arrival times of consecutive packets [s] (25 fps).
FRAME_S = 0.04
#: The receiver's settings on both sides.
RECEIVER = {"buffer_frames": 8, "max_delay_s": 0.1}
#: Joint angles of the two languages agree to this [rad, m] (the same integers, float64 both).
POSE_TOLERANCE = 1e-9
#: Body positions [m] and quaternions of the page's kinematics agree with MuJoCo's to this.
KINEMATICS_TOLERANCE = 1e-9
GESTURES = REPO / "src" / "retarget" / "gestures"


def _record(frame: FbaFrame) -> dict:
    out: dict = {"seq": frame.seq, "stream_id": frame.stream_id, "intra": frame.intra}
    out["timestamp_ms"] = frame.timestamp_ms
    for kind in ("bap", "fap"):
        values, mask = getattr(frame, f"{kind}_values"), getattr(frame, f"{kind}_mask")
        if values is None:
            out[kind] = None
        else:
            ids = np.flatnonzero(mask)
            out[kind] = {"ids": (ids + 1).tolist(), "values": values[ids].tolist()}
    out["viseme"] = None if frame.viseme is None else frame.viseme.tolist()
    out["expression"] = None if frame.expression is None else frame.expression.tolist()
    return out


def _python_receive(schedule: list[tuple[float, bytes]]) -> tuple[list[FbaFrame], dict, float]:
    """The Python receiver's frames and counters for packets arriving at the given times."""
    clock = FakeClock()
    frames: list[FbaFrame] = []
    with FbaReceiver(clock=clock, **RECEIVER) as receiver, FbaSender("127.0.0.1", receiver.port) as sender:
        for t, packet in schedule:
            clock.now = t
            sender.send_packet(packet)
            before = receiver.stats.received
            deadline_polls = 0
            while receiver.stats.received == before and deadline_polls < 3:  # the datagram arrives
                frames += receiver.poll(WAIT_S)
                deadline_polls += 1
        end = schedule[-1][0] + 1.0
        clock.now = end
        frames += receiver.flush()
        stats = receiver.stats
    assert stats.received == len(schedule), "a loopback datagram went missing"
    return frames, {**stats.__dict__, "dropped": dict(stats.dropped)}, end


def _golden(path: Path, name: str, schedule: list[tuple[float, bytes]], *, poses: bool) -> dict:
    frames, stats, end = _python_receive(schedule)
    golden: dict = {
        "name": name,
        "receiver": RECEIVER,
        "packets": [[t, base64.b64encode(p).decode()] for t, p in schedule],
        "end_s": end,
        "frames": [_record(f) for f in frames],
        "stats": stats,
    }
    if poses:  # every frame has the same sections: animation_to_poses pairs them row by row
        bap, fap = animations_from_frames(frames, fps=25.0)
        golden["poses"] = animation_to_poses(load_avatar(), bap=bap, fap=fap)[0].tolist()
    (path / f"stream_{name}.json").write_text(json.dumps(golden))
    return golden


def _clean(packets: list[bytes], start: float = 1000.0) -> list[tuple[float, bytes]]:
    return [(start + k * FRAME_S, p) for k, p in enumerate(packets)]


def _encode(frames: list[FbaFrame], **encoder: int) -> list[bytes]:
    enc = FbaEncoder(**encoder)
    return [enc.encode(f) for f in frames]


def _with_fap12(frames: list[FbaFrame], rng: random.Random) -> list[FbaFrame]:
    """FAP frames with visemes and expressions (held for a few frames, then changed) and FAP 1/2
    leaving and re-entering the mask."""
    out = []
    viseme, expression = [0, 0, 0, 0], [0, 0, 0, 0, 0, 0]
    for k, f in enumerate(frames):
        if k % 4 == 0:
            viseme = [rng.randrange(15), rng.randrange(15), rng.randrange(128), rng.randrange(2)]
        if k % 7 == 0:
            expression = [rng.randrange(7), rng.randrange(256), rng.randrange(7), rng.randrange(256), 0, 1]
        mask = np.array(f.fap_mask)
        mask[0] = k % 11 != 5
        mask[1] = k % 13 < 9
        out.append(
            FbaFrame(
                fap_values=f.fap_values,
                fap_mask=mask,
                viseme=viseme,
                expression=expression,
                timestamp_ms=f.timestamp_ms,
            )
        )
    return out


def _with_crc(body: bytes) -> bytes:
    return body + struct.pack(">I", zlib.crc32(body))


def _bad_payloads(intra: bytes) -> tuple[bytes, bytes]:
    """Two packets with ``intra``'s header and a good CRC that fail in the payload: a quantiser
    scale of 0 (bad_field) and a code byte more than the encoder's termination (bad_code)."""
    header = parse_header(intra)
    coder = BinaryEncoder(_CONTEXTS.initial())
    coder.uint(40, _MODELS.misc)  # the frame interval [ms]
    coder.uint(0, _MODELS.misc)  # the BAP section's quantiser scale: 0 is not one
    byte0 = (MAGIC << 5) | (VERSION << 3) | FLAG_INTRA | FLAG_BAP
    start = INTRA_HEADER.pack(byte0, header.stream_id, header.seq, header.timestamp_ms)
    return _with_crc(start + coder.finish()), _with_crc(intra[:-4] + b"\xff")


def _impaired(greeting: list[FbaFrame], rng: random.Random) -> list[tuple[float, bytes]]:
    """Loss, reordering, duplicates, garbage, a forward jump and a restart, at 25 fps arrivals."""
    first = FbaEncoder(intra_interval=10, quant_scale=8, stream_id=0x1234ABCD, first_seq=(1 << 32) - 20)
    packets = [first.encode(f) for f in greeting[:45]]  # the sequence numbers wrap at frame 20
    packets[30], _ = _bad_payloads(packets[30])  # intra frames 30 and 40 fail after their CRC passed
    _, packets[40] = _bad_payloads(packets[40])
    jumped = FbaEncoder(intra_interval=10, quant_scale=8, stream_id=0x1234ABCD, first_seq=first.seq + 600)
    jump = [jumped.encode(f) for f in greeting[45:60]]  # 600 ahead: held, then confirmed
    restarted = FbaEncoder(intra_interval=10, quant_scale=8, stream_id=0x0BADF00D)
    after = [restarted.encode(f) for f in greeting[:40]]
    order: list[bytes] = []
    for k, p in enumerate(packets):
        if k in (7, 23, 24, 25):  # one lost, then a burst of three (the buffer waits, then skips)
            continue
        if k == 12:
            order.append(packets[13])  # 13 before 12
        elif k == 13:
            order.append(packets[12])
            continue
        order.append(p)
        if k in (3, 30):
            order.append(p)  # a duplicate at once
        if k == 20:
            order.append(packets[7])  # the lost one after all, long after the buffer gave up: late
        if k == 35:
            order.append(packets[10])  # an old one again: a duplicate
    good = packets[5]
    flipped = bytearray(good)
    flipped[len(flipped) // 2] ^= 0x10
    garbage = [
        bytes(rng.randrange(256) for _ in range(rng.randrange(1, 60))),  # noise
        b"",  # empty
        good[:2],  # truncated
        bytes([good[0] & 0x1F]) + good[1:],  # bad magic
        bytes([(good[0] & ~0x18) | (2 << 3)]) + good[1:],  # version 2
        bytes([good[0] & ~0x6]) + good[1:],  # no section
        bytes(flipped),  # bad CRC
        b"\xa9" + bytes(rng.randrange(256) for _ in range(1500)),  # oversized
        bytes([0xB9]) + bytes(rng.randrange(256) for _ in range(12)),  # an intra frame's size, bad CRC
    ]
    mixed: list[bytes] = []
    for k, p in enumerate(order):
        mixed.append(p)
        if k % 6 == 2 and garbage:
            mixed.append(garbage.pop())
    mixed += [jump[0], jump[1], jump[5]] + jump[10:] + after
    stale_p = packets[44]  # the old stream's last P frame after the restart: its check byte fails
    mixed.insert(len(mixed) - 30, stale_p)
    return _clean(mixed)


@pytest.fixture(scope="module")
def golden_dir(tmp_path_factory: pytest.TempPathFactory, shared_data: Path) -> Path:
    path = tmp_path_factory.mktemp("golden")
    rng = random.Random(16)
    comprendpas = read_fba(shared_data / "video" / "comprendpas.bap")
    beg = read_fba(shared_data / "fba" / "xface" / "beg.fap")  # its mask changes
    disgust = read_fba(shared_data / "fba" / "xface" / "disgust.fap")
    greeting = list(
        frames_from_animations(
            bap=read_fba(GESTURES / "greeting.bap"), fap=read_fba(GESTURES / "greeting.fap")
        )
    )
    for q in (1, 8, 31):
        _golden(
            path,
            f"comprendpas_bap_q{q}",
            _clean(_encode(list(frames_from_animations(bap=comprendpas)), quant_scale=q)),
            poses=True,
        )
        _golden(
            path,
            f"xface_beg_fap_q{q}",
            _clean(_encode(list(frames_from_animations(fap=beg)), quant_scale=q)),
            poses=True,
        )
        _golden(
            path,
            f"greeting_linked_q{q}",
            _clean(_encode(greeting, quant_scale=q, intra_interval=7 * q)),
            poses=True,
        )
    both = list(frames_from_animations(bap=comprendpas, fap=disgust))  # FAP ends first: sections change
    _golden(path, "comprendpas_and_disgust_q8", _clean(_encode(both, quant_scale=8)), poses=False)
    fap12 = _with_fap12(list(frames_from_animations(fap=beg)), rng)
    _golden(
        path, "visemes_expressions_q8", _clean(_encode(fap12, quant_scale=8, intra_interval=25)), poses=True
    )
    _golden(path, "impaired_q8", _impaired(greeting, rng), poses=True)
    (path / "contexts.json").write_text(json.dumps({"initial_probabilities": _CONTEXTS.initial()}))
    _write_kinematics(path, rng)
    return path


def _write_kinematics(path: Path, rng: random.Random) -> None:
    for label, avatar in (("shipped", load_avatar()), ("height_1.5", load_avatar(1.5))):
        lower, upper = avatar.lower_upper()
        data = mujoco.MjData(avatar.model)
        poses = []
        for k in range(12):
            qpos = (
                avatar.rest_qpos
                if k == 0
                else np.array([rng.uniform(a, b) for a, b in zip(lower, upper, strict=True)])
            )
            data.qpos[:] = qpos
            mujoco.mj_kinematics(avatar.model, data)
            poses.append({"qpos": qpos.tolist(), "xpos": data.xpos.tolist(), "xquat": data.xquat.tolist()})
        doc = {"avatar": avatar_scene(avatar), "poses": poses}
        (path / f"kinematics_{label}.json").write_text(json.dumps(doc))


def _run_node(golden_dir: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [NODE, "--test", "--test-reporter=spec", "test/conformance.test.js"],  # type: ignore[list-item]
        cwd=WEB,
        env={**os.environ, "RETARGET_GOLDEN_DIR": str(golden_dir)},
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_the_javascript_decoder_gives_the_python_decoders_integers_counts_and_angles(
    golden_dir: Path,
) -> None:
    result = _run_node(golden_dir)
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-2000:]
    report = json.loads((golden_dir / "js_report.json").read_text())
    streams = sorted(golden_dir.glob("stream_*.json"))
    assert report["streams"] == len(streams) == 12
    expected = [json.loads(p.read_text()) for p in streams]
    assert report["frames"] == sum(len(g["frames"]) for g in expected) > 1200
    assert report["poses"] == sum(len(g.get("poses", [])) for g in expected) > 1000
    assert report["kinematic_poses"] == 24
    impaired = next(g for g in expected if g["name"] == "impaired_q8")["stats"]
    # the impaired stream exercised every rule (the Python counts Node matched exactly)
    assert impaired["lost"] > 0 and impaired["duplicates"] >= 3 and impaired["reordered"] > 0
    assert impaired["restarts"] == 1 and impaired["jumps"] == 1
    for reason in ("truncated", "bad_magic", "bad_version", "bad_flags", "bad_crc", "oversized", "late",
                   "duplicate", "out_of_window", "missing_reference", "bad_field", "bad_code"):  # fmt: skip
        assert impaired["dropped"][reason] > 0, reason


def test_a_decoder_that_differs_by_one_integer_fails_the_comparison(golden_dir: Path, tmp_path: Path) -> None:
    """The comparison can fail: one golden value off by one is reported."""
    broken = tmp_path / "golden"
    shutil.copytree(golden_dir, broken)
    (broken / "js_report.json").unlink(missing_ok=True)  # written there when the test above ran first
    path = broken / "stream_greeting_linked_q8.json"
    golden = json.loads(path.read_text())
    golden["frames"][30]["fap"]["values"][-1] += 1
    path.write_text(json.dumps(golden))
    result = _run_node(broken)
    assert result.returncode != 0
    assert "greeting_linked_q8" in result.stdout
