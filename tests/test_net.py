"""Tests of retarget.net: the FBA packet codec, UDP sender/receiver, VMC output, bandwidth."""

from __future__ import annotations

import random
import socket
import threading
import time
import tracemalloc

import numpy as np
import pytest
from net_helpers import FakeClock

from retarget.fba import read_fba
from retarget.fba.io import FbaAnimation
from retarget.fba.tables import NUM_BAPS, NUM_FAPS
from retarget.net.codec import (
    BAP_QUANT_STEP,
    DEFAULT_QUANT_SCALE,
    FAP_QUANT_STEP,
    FbaDecoder,
    FbaEncoder,
)
from retarget.net.frame import FbaFrame, MissingReferenceError, PacketError, frames_from_animations
from retarget.net.udp import MAX_FORWARD_JUMP, FbaReceiver, FbaSender, StreamError, is_loopback

LOOPBACK = "127.0.0.1"
POLL_S = 0.05
WAIT_S = 5.0  # longest wait for datagrams on loopback [s]
#: Memory growth allowed while the receiver takes 1,000 more packets [bytes]: measured 21-22 kB (the
#: same over 1,000 and 2,000 packets: fixed, not per packet); a leak of 80 bytes a packet exceeds it.
MEMORY_BOUND_BYTES = 100_000
ANGLE_TOL_DEG = 1e-6


def _synthetic(n: int = 60, seed: int = 0) -> tuple[FbaAnimation, FbaAnimation]:
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None]
    bap_mask = np.zeros((n, NUM_BAPS), bool)
    bap_mask[:, [0, 1, 2, 11, 12, 186, 200, 294]] = True
    bap_mask[n // 2 :, 40:44] = True  # the mask changes mid-clip
    bap_values = np.rint(20000 * np.sin(0.1 * t + rng.uniform(0, 6, NUM_BAPS))).astype(np.int64) * bap_mask
    fap_mask = np.zeros((n, NUM_FAPS), bool)
    fap_mask[:, [0, 1, 2, 3, 18, 19, 47, 48]] = True
    fap_values = np.rint(300 * np.sin(0.2 * t + rng.uniform(0, 6, NUM_FAPS))).astype(np.int64) * fap_mask
    viseme = np.stack([t[:, 0] % 15, (t[:, 0] + 3) % 15, t[:, 0] % 64, t[:, 0] % 2], axis=1)
    expression = np.stack(
        [t[:, 0] % 7, t[:, 0] % 64, (t[:, 0] + 1) % 7, 63 - t[:, 0] % 64, 0 * t[:, 0], t[:, 0] % 2], 1
    )
    bap = FbaAnimation(kind="bap", version="3.2", name="syn", fps=25, values=bap_values, mask=bap_mask)
    fap = FbaAnimation(
        kind="fap", version="2.1", name="syn", fps=25, values=fap_values, mask=fap_mask,
        viseme=viseme, expression=expression,
    )  # fmt: skip
    return bap, fap


def _assert_close(out: FbaFrame, given: FbaFrame, scale: int = DEFAULT_QUANT_SCALE) -> None:
    for kind, step in (("bap", BAP_QUANT_STEP), ("fap", FAP_QUANT_STEP)):
        v_in, v_out = getattr(given, f"{kind}_values"), getattr(out, f"{kind}_values")
        if v_in is None:
            assert v_out is None
            continue
        np.testing.assert_array_equal(getattr(out, f"{kind}_mask"), getattr(given, f"{kind}_mask"))
        err = np.abs(v_out - v_in)
        assert np.all(err <= step * scale / 2), f"{kind} error {err.max()} beyond half a quant step"
        exact = step * scale == 1
        np.testing.assert_array_equal(v_out[exact], v_in[exact])
    if given.fap_values is not None:
        mask = given.fap_mask
        if mask[0]:
            np.testing.assert_array_equal(out.viseme, given.viseme)
        if mask[1]:
            np.testing.assert_array_equal(out.expression, given.expression)


# ---------------------------------------------------------------- codec


@pytest.mark.parametrize("scale", [1, 5])
def test_codec_round_trip_synthetic(scale: int) -> None:
    bap, fap = _synthetic()
    encoder, decoder = FbaEncoder(intra_interval=10, quant_scale=scale), FbaDecoder()
    intra = 0
    for frame in frames_from_animations(bap, fap):
        out = decoder.decode(encoder.encode(frame))
        intra += out.intra
        _assert_close(out, frame, scale)
    assert intra == 6


def test_codec_round_trip_real_files(shared_data) -> None:
    paths = [
        shared_data / "video" / "comprendpas.bap",
        *sorted((shared_data / "fba" / "xface").glob("*.fap"))[:3],
    ]
    paths += sorted((shared_data / "fba" / "vreng" / "bap_2020").glob("*.bap"))[:2]
    for path in paths:
        anim = read_fba(path)
        encoder, decoder = FbaEncoder(), FbaDecoder()
        frames = list(frames_from_animations(**{anim.kind: anim}))
        for frame in frames:
            packet = encoder.encode(frame)
            assert len(packet) <= 1400
            _assert_close(decoder.decode(packet), frame)


def test_predictive_frame_without_reference_is_skipped_until_intra() -> None:
    bap, fap = _synthetic(30)
    encoder, decoder = FbaEncoder(intra_interval=10), FbaDecoder()
    packets = [encoder.encode(f) for f in frames_from_animations(bap, fap)]
    decoder.decode(packets[0])
    for k in range(2, 10):  # frame 1 lost
        with pytest.raises(MissingReferenceError, match="waiting for an intra frame"):
            decoder.decode(packets[k])
    assert decoder.decode(packets[10]).intra


@pytest.mark.parametrize(
    ("mutate", "reason"),
    [
        (lambda p: p[:10], "truncated"),
        (lambda p: b"", "truncated"),
        (lambda p: p + bytes(2000), "oversized"),
        (lambda p: b"\x00\x00" + p[2:], "bad_magic"),
        (lambda p: p[:11] + bytes([p[11] ^ 0x40]) + p[12:], "bad_crc"),
        (lambda p: p[:-5] + p[-4:], "bad_crc"),
    ],
)
def test_malformed_packets_raise_packet_error(mutate, reason) -> None:
    bap, fap = _synthetic(2)
    packet = FbaEncoder().encode(next(frames_from_animations(bap, fap)))
    with pytest.raises(PacketError, match=reason):
        FbaDecoder().decode(mutate(packet))


def test_bad_version_with_valid_crc_is_rejected() -> None:
    import struct
    import zlib

    bap, fap = _synthetic(2)
    packet = bytearray(FbaEncoder().encode(next(frames_from_animations(bap, fap))))
    packet[0] = (packet[0] & 0b11100111) | (1 << 3)  # version 1 in version 2's place
    packet[-4:] = struct.pack(">I", zlib.crc32(bytes(packet[:-4])))
    with pytest.raises(PacketError, match="bad_version"):
        FbaDecoder().decode(bytes(packet))


def test_random_garbage_with_valid_crc_never_escapes_as_other_errors() -> None:
    import struct
    import zlib

    rng = random.Random(7)
    bap, fap = _synthetic(3)
    good = FbaEncoder().encode(next(frames_from_animations(bap, fap)))
    for _ in range(2000):
        body = bytearray(good[:-4])
        for _ in range(rng.randint(1, 6)):
            body[rng.randrange(4, len(body))] = rng.randrange(256)
        body = body[: rng.randint(10, len(body))]
        try:
            FbaDecoder().decode(bytes(body) + struct.pack(">I", zlib.crc32(bytes(body))))
        except PacketError:
            pass


def test_still_predictive_frame_is_three_bytes_and_belongs_to_its_stream() -> None:
    bap, fap = _synthetic(2)
    frame = next(frames_from_animations(bap, fap))
    encoder, decoder = FbaEncoder(stream_id=3), FbaDecoder()
    decoder.decode(encoder.encode(frame))
    still = encoder.encode(frame)
    assert len(still) == 3  # byte 0, sequence byte, check byte: no payload for "nothing moved"
    _assert_close(decoder.decode(still), frame)
    other = FbaEncoder(stream_id=4)
    other_decoder = FbaDecoder()
    other_decoder.decode(other.encode(frame))
    with pytest.raises(PacketError, match="bad_crc"):
        other_decoder.decode(encoder.encode(frame))  # stream 3's frame 2 is not stream 4's


def test_head_faps_linked_to_the_neck_baps_round_trip_and_cost_less(monkeypatch) -> None:
    """Head FAPs equal to the sum of their neck BAPs (plus a little noise, as a real rig gives)
    cost fewer bytes coded as differences to those BAPs than coded on their own."""
    from retarget.net import codec

    rng = np.random.default_rng(4)
    n = 60
    t = np.arange(n)[:, None]
    neck = [i for pair in codec.LINKED_BAPS for i in pair]  # vc4 + skullbase tilt, torsion, roll
    bap_mask = np.zeros((n, NUM_BAPS), bool)
    bap_mask[:, neck] = True
    bap_values = (np.rint(30000 * np.sin(0.05 * t + rng.uniform(0, 6, NUM_BAPS))) * bap_mask).astype(np.int64)
    fap_mask = np.zeros((n, NUM_FAPS), bool)
    fap_mask[:, list(codec.LINKED_FAPS)] = True
    fap_values = np.zeros((n, NUM_FAPS), np.int64)
    for fap_index, pair in zip(codec.LINKED_FAPS, codec.LINKED_BAPS, strict=True):
        fap_values[:, fap_index] = bap_values[:, list(pair)].sum(axis=1) + rng.integers(-300, 300, n)
    bap = FbaAnimation(kind="bap", version="3.2", name="neck", fps=25, values=bap_values, mask=bap_mask)
    fap = FbaAnimation(kind="fap", version="2.1", name="head", fps=25, values=fap_values, mask=fap_mask)
    frames = list(frames_from_animations(bap, fap))

    def stream_bytes() -> int:
        encoder, decoder = FbaEncoder(intra_interval=20), FbaDecoder()
        total = 0
        for frame in frames:
            packet = encoder.encode(frame)
            total += len(packet)
            _assert_close(decoder.decode(packet), frame)
        return total

    linked = stream_bytes()
    monkeypatch.setattr(codec, "_linked_predictions", lambda state, scale: {})
    unlinked = stream_bytes()  # the same frames, each head FAP coded on its own
    assert linked < unlinked


def test_stream_rate_of_the_shared_real_bap_file_is_under_two_kbit_s(shared_data) -> None:
    from retarget.net.bandwidth import fba_stream_rate

    rate = fba_stream_rate(read_fba(shared_data / "video" / "comprendpas.bap"))
    assert 0.5 < rate.kbit_s < 2.0


# ---------------------------------------------------------------- UDP


def _drain(receiver: FbaReceiver, want: int, deadline_s: float = 5.0) -> list[FbaFrame]:
    frames: list[FbaFrame] = []
    end = time.monotonic() + deadline_s
    while len(frames) < want and time.monotonic() < end:
        frames += receiver.poll(POLL_S)
    return frames + receiver.flush()


def test_receiver_refuses_remote_bind_without_flag() -> None:
    with pytest.raises(StreamError, match="allow_remote"):
        FbaReceiver("0.0.0.0", 0)


def test_loopback_end_to_end_no_loss() -> None:
    bap, fap = _synthetic(80)
    given = list(frames_from_animations(bap, fap))
    with (
        FbaReceiver(LOOPBACK, 0) as receiver,
        FbaSender(LOOPBACK, receiver.port, intra_interval=20) as sender,
    ):
        out: list[FbaFrame] = []
        for frame in given:
            sender.send(frame)
            out += receiver.poll(0.0)
        out += _drain(receiver, len(given) - len(out))
    assert len(out) == len(given)
    for o, g in zip(out, given, strict=True):
        _assert_close(o, g)
    assert receiver.stats.lost == 0 and receiver.stats.dropped_total == 0
    assert receiver.stats.decoded == len(given)


def test_lossy_reordered_duplicated_garbage_stream() -> None:
    rng = random.Random(1234)
    bap, fap = _synthetic(300)
    given = list(frames_from_animations(bap, fap))
    encoder = FbaEncoder(intra_interval=5)
    packets = [(k, encoder.encode(f)) for k, f in enumerate(given)]
    kept = [p for p in packets if rng.random() >= 0.10]
    n_lost = len(packets) - len(kept)
    for i in range(0, len(kept) - 1, 7):  # swap neighbours: reordering
        kept[i], kept[i + 1] = kept[i + 1], kept[i]
    schedule: list[tuple[int, bytes]] = []
    n_dup = n_garbage = 0
    for item in kept:
        schedule.append(item)
        if rng.random() < 0.05:
            schedule.append(item)
            n_dup += 1
        if rng.random() < 0.05:
            schedule.append((-1, bytes(rng.randrange(256) for _ in range(rng.randint(0, 60)))))
            n_garbage += 1
    # the clock stands still: only a full buffer gives up on a gap, however slow this machine is
    with (
        FbaReceiver(LOOPBACK, 0, buffer_frames=4, max_delay_s=1.0, clock=FakeClock()) as receiver,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock,
    ):
        out: list[FbaFrame] = []
        for i, (_, packet) in enumerate(schedule):
            sock.sendto(packet, (LOOPBACK, receiver.port))
            if i % 10 == 0:
                out += receiver.poll(0.01)
        out += _drain(receiver, 10**9, deadline_s=0.5)
    stats = receiver.stats
    seqs = [f.seq for f in out]
    assert seqs == sorted(seqs), "receiver went backwards"
    assert len(set(seqs)) == len(seqs)
    for frame in out:
        _assert_close(frame, given[frame.seq])
    assert stats.duplicates == n_dup
    assert stats.dropped["duplicate"] == n_dup
    garbage_reasons = ("bad_magic", "bad_version", "bad_flags", "truncated", "bad_crc", "bad_code")
    assert sum(stats.dropped[r] for r in garbage_reasons) == n_garbage
    assert stats.lost == n_lost
    assert stats.reordered >= len(kept) // 7 - 1
    assert stats.received == len(schedule)
    assert 0 < len(out) < len(given)


def _deliver(receiver: FbaReceiver, sock: socket.socket, packets: list[bytes]) -> list[FbaFrame]:
    """Send ``packets`` one at a time, each read by the receiver before the next goes."""
    out: list[FbaFrame] = []
    for packet in packets:
        target = receiver.stats.received + 1
        sock.sendto(packet, (LOOPBACK, receiver.port))
        deadline = time.monotonic() + WAIT_S
        while receiver.stats.received < target and time.monotonic() < deadline:
            out += receiver.poll(POLL_S)
        assert receiver.stats.received == target, "a datagram did not arrive on loopback"
    return out


def test_jitter_buffer_holds_a_frame_for_max_delay_then_skips_the_gap() -> None:
    bap, fap = _synthetic(8)
    encoder = FbaEncoder(intra_interval=1)  # intra frames only: each decodes without the one before
    packets = [encoder.encode(f) for f in frames_from_animations(bap, fap)]
    clock = FakeClock()
    with (
        FbaReceiver(LOOPBACK, 0, max_delay_s=0.25, clock=clock) as receiver,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock,
    ):
        assert [f.seq for f in _deliver(receiver, sock, [packets[0], packets[1], packets[3]])] == [0, 1]
        assert receiver.buffered() == 1  # frame 3 waits for frame 2
        clock.now += 0.125
        assert receiver.poll(0.0) == [] and receiver.stats.lost == 0
        clock.now += 0.125  # frame 3 has waited max_delay_s
        assert [f.seq for f in receiver.poll(0.0)] == [3]
        assert receiver.stats.lost == 1 and receiver.buffered() == 0
        assert _deliver(receiver, sock, [packets[2]]) == [] and receiver.stats.dropped["late"] == 1
        # frames 4-7 as 5, 4, 7, 6: each pair leaves in order as soon as it is complete
        out = _deliver(receiver, sock, [packets[5], packets[4], packets[7], packets[6]])
    assert [f.seq for f in out] == [4, 5, 6, 7]
    assert receiver.stats.reordered == 3 and receiver.stats.lost == 1  # frames 2 (late), 4 and 6
    assert receiver.stats.dropped_total == 1


@pytest.mark.timing
def test_jitter_buffer_waits_in_real_time() -> None:
    bap, fap = _synthetic(3)
    encoder = FbaEncoder()
    packets = [encoder.encode(f) for f in frames_from_animations(bap, fap)]
    with (
        FbaReceiver(LOOPBACK, 0, max_delay_s=0.1) as receiver,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock,
    ):
        _deliver(receiver, sock, [packets[0], packets[2]])
        start = time.monotonic()
        while receiver.buffered() and time.monotonic() - start < 10.0:
            receiver.poll(0.01)
        waited_s = time.monotonic() - start
    assert receiver.buffered() == 0 and receiver.stats.lost == 1
    assert waited_s < 3.0  # released after about max_delay_s (0.1 s), whatever the load


def test_one_forged_far_ahead_packet_costs_no_frame() -> None:
    """An intra frame with a valid CRC 2**30 ahead (forged, or a stray of a stale sender) once read
    ``lost`` 1,073,741,813 and dropped the next 39 real frames: now it is held, and dropped."""
    bap, fap = _synthetic(100)
    given = list(frames_from_animations(bap, fap))
    encoder = FbaEncoder(intra_interval=50, stream_id=77)
    real = [encoder.encode(f) for f in given]
    forged = FbaEncoder(stream_id=77, first_seq=40 + (1 << 30)).encode(given[0])
    with (
        FbaReceiver(LOOPBACK, 0, clock=FakeClock()) as receiver,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock,
    ):
        out = _deliver(receiver, sock, real[:40] + [forged] + real[40:]) + receiver.flush()
    stats = receiver.stats
    assert [f.seq for f in out] == list(range(100))
    assert stats.lost == 0 and stats.jumps == 0 and stats.restarts == 0
    assert stats.dropped["out_of_window"] == 1 and stats.dropped_total == 1


def test_a_jump_within_the_window_is_followed_at_once_and_counted_lost() -> None:
    bap, fap = _synthetic(160)
    encoder = FbaEncoder(intra_interval=10)
    packets = [encoder.encode(f) for f in frames_from_animations(bap, fap)]
    with (
        FbaReceiver(LOOPBACK, 0, clock=FakeClock()) as receiver,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock,
    ):
        out = _deliver(receiver, sock, packets[:30] + packets[130:]) + receiver.flush()  # 100 lost
    assert [f.seq for f in out] == [*range(30), *range(130, 160)]
    assert receiver.stats.lost == 100 and receiver.stats.jumps == 0 and receiver.stats.dropped_total == 0


def test_a_stream_that_jumped_beyond_the_window_is_followed_from_its_second_intra_frame() -> None:
    """A sender that kept counting through an outage longer than MAX_FORWARD_JUMP frames."""
    bap, fap = _synthetic(60)
    given = list(frames_from_animations(bap, fap))
    encoder = FbaEncoder(intra_interval=10, stream_id=9)
    before = [encoder.encode(f) for f in given[:30]]
    encoder.seq += 5000  # frames 30-5029 never reach the receiver
    after = [encoder.encode(f) for f in given[30:]]  # intra frames at 5030, 5040, ...
    with (
        FbaReceiver(LOOPBACK, 0, clock=FakeClock()) as receiver,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock,
    ):
        out = _deliver(receiver, sock, before + after) + receiver.flush()
    stats = receiver.stats
    assert 5000 > MAX_FORWARD_JUMP
    assert [f.seq for f in out] == [*range(30), *range(5040, 5060)]
    assert stats.jumps == 1 and stats.lost == 5040 - 30
    assert stats.dropped["out_of_window"] == 1  # 5030, held until 5040 confirmed it
    assert stats.dropped["bad_crc"] == 9  # 5031-5039: their 8-bit numbers do not fit near frame 29


def test_sender_restart_is_followed() -> None:
    bap, fap = _synthetic(40)
    given = list(frames_from_animations(bap, fap))
    with FbaReceiver(LOOPBACK, 0, max_delay_s=0.0) as receiver:
        out: list[FbaFrame] = []
        for stream_id, first in ((10, 0), (11, 0)):
            with FbaSender(LOOPBACK, receiver.port, stream_id=stream_id) as sender:
                sender.encoder.seq = first
                for frame in given[:20]:
                    sender.send(frame)
                    out += receiver.poll(0.0)
            out += _drain(receiver, 20 * (stream_id - 9) - len(out))
    assert receiver.stats.restarts == 1
    assert [f.stream_id for f in out] == [10] * 20 + [11] * 20
    for o, g in zip(out, given[:20] * 2, strict=True):
        _assert_close(o, g)


@pytest.mark.parametrize(
    "stream_ids",
    [(0x0107, 0x0207), tuple(FbaEncoder().stream_id for _ in range(10))],
    ids=["same_low_byte", "ten_random"],
)
def test_restarted_sender_loses_no_frame_after_its_first_intra_frame(stream_ids: tuple[int, ...]) -> None:
    """Each restart starts again at frame 0, 300 frames behind the receiver. With the 8-bit stream id
    of format 2, ids sharing their low byte (1 restart in 256) had every new frame dropped as stale."""
    bap, fap = _synthetic(300)
    given = list(frames_from_animations(bap, fap))
    with (
        FbaReceiver(LOOPBACK, 0, clock=FakeClock()) as receiver,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock,
    ):
        first = FbaEncoder(stream_id=stream_ids[0], intra_interval=50)
        out = _deliver(receiver, sock, [first.encode(f) for f in given])
        for stream_id in stream_ids[1:]:
            restarted = FbaEncoder(stream_id=stream_id, intra_interval=50)
            out += _deliver(receiver, sock, [restarted.encode(f) for f in given[:30]])
        out += receiver.flush()
    assert receiver.stats.restarts == len(stream_ids) - 1
    assert receiver.stats.lost == 0 and receiver.stats.dropped_total == 0
    assert [(f.stream_id, f.seq) for f in out] == [(stream_ids[0], k) for k in range(300)] + [
        (sid, k) for sid in stream_ids[1:] for k in range(30)
    ]


def test_restart_with_the_same_fixed_stream_id_is_followed_from_its_second_intra_frame() -> None:
    bap, fap = _synthetic(30)
    given = list(frames_from_animations(bap, fap))
    old_encoder = FbaEncoder(stream_id=5, first_seq=5000)
    old = [old_encoder.encode(f) for f in given[:20]]
    new_encoder = FbaEncoder(stream_id=5, intra_interval=10)  # back at frame 0, 5020 behind
    new = [new_encoder.encode(f) for f in given]
    with (
        FbaReceiver(LOOPBACK, 0, clock=FakeClock()) as receiver,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock,
    ):
        out = _deliver(receiver, sock, old + new) + receiver.flush()
    assert [f.seq for f in out] == [*range(5000, 5020), *range(10, 30)]
    assert receiver.stats.restarts == 1 and receiver.stats.lost == 0
    assert receiver.stats.dropped["out_of_window"] == 1


def test_loopback_is_127_0_0_0_slash_8_and_ipv6_loopback() -> None:
    for host in ("127.0.0.1", "127.0.0.2", "127.255.255.254", "localhost", "LOCALHOST", "::1", "[::1]"):
        assert is_loopback(host), host
    assert is_loopback("::ffff:127.0.0.3")  # IPv4-mapped
    for host in ("0.0.0.0", "128.0.0.1", "10.0.0.1", "::", "::2", "example.com", "localhost.example", ""):
        assert not is_loopback(host), host


def _ipv6_loopback() -> bool:
    try:
        with socket.socket(socket.AF_INET6, socket.SOCK_DGRAM) as probe:
            probe.bind(("::1", 0))
    except OSError:
        return False
    return True


@pytest.mark.parametrize("host", ["127.0.0.2", "localhost", "::1", "[::1]"])
def test_sender_and_receiver_on_any_loopback_address(host: str) -> None:
    if "::1" in host and not _ipv6_loopback():
        pytest.skip("no IPv6 loopback here")
    bap, fap = _synthetic(5)
    given = list(frames_from_animations(bap, fap))
    with FbaReceiver(host, 0) as receiver, FbaSender(host, receiver.port) as sender:
        for frame in given:
            sender.send(frame)
        out = _drain(receiver, len(given))
    assert [f.seq for f in out] == list(range(5)) and receiver.stats.lost == 0


def test_sender_to_an_unknown_host_is_a_clear_error() -> None:
    with pytest.raises(StreamError, match="cannot send to no-such-host.invalid:9000"):
        FbaSender("no-such-host.invalid", 9000)


def test_memory_bounded_over_long_run() -> None:
    bap, fap = _synthetic(50)
    frames = list(frames_from_animations(bap, fap))
    rng = random.Random(3)
    encoder = FbaEncoder(intra_interval=10, stream_id=5)
    bursts = []  # random frames, 10 % lost and 5 % truncated; encoded before memory is traced
    for _ in range(20):
        packets = [encoder.encode(frames[rng.randrange(50)]) for _ in range(100)]
        bursts.append([p if rng.random() > 0.05 else p[:9] for p in packets if rng.random() >= 0.1])
    with (
        FbaReceiver(LOOPBACK, 0, buffer_frames=8, max_delay_s=0.0) as receiver,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock,
    ):

        def send(burst: list[bytes]) -> None:
            for packet in burst:
                sock.sendto(packet, (LOOPBACK, receiver.port))
            receiver.poll(0.0)

        for burst in bursts[:10]:
            send(burst)
        tracemalloc.start()
        before = tracemalloc.take_snapshot()
        decoded_before = receiver.stats.decoded
        for burst in bursts[10:]:  # 1,000 packets (decoding under tracemalloc is slow: 6 s)
            send(burst)
        after = tracemalloc.take_snapshot()
        tracemalloc.stop()
        growth = sum(s.size_diff for s in after.compare_to(before, "filename"))
        assert len(receiver._slots) == 8
        assert receiver.stats.received > 1_500 and receiver.stats.decoded > decoded_before
        assert growth < MEMORY_BOUND_BYTES


def test_poll_never_raises_on_bad_datagrams() -> None:
    rng = random.Random(5)
    with FbaReceiver(LOOPBACK, 0) as receiver, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        bap, fap = _synthetic(3)
        good = FbaEncoder().encode(next(frames_from_animations(bap, fap)))
        for n in (0, 1, 12, 17, 1401, 9000):
            sock.sendto(bytes(rng.randrange(256) for _ in range(n)), (LOOPBACK, receiver.port))
        sock.sendto(good + bytes(1500), (LOOPBACK, receiver.port))
        sock.sendto(good[:-1], (LOOPBACK, receiver.port))
        sock.sendto(good, (LOOPBACK, receiver.port))
        frames = _drain(receiver, 1)
    assert len(frames) == 1
    assert receiver.stats.received == 9
    assert receiver.stats.dropped["oversized"] == 3
    assert receiver.stats.dropped_total == 8


# ---------------------------------------------------------------- VMC


def test_vmc_over_osc() -> None:
    from pythonosc import dispatcher, osc_server

    from retarget.avatar import load_avatar
    from retarget.net.vmc import UNITY_HUMAN_BONES, VmcSender

    avatar = load_avatar()
    received: list[tuple] = []
    disp = dispatcher.Dispatcher()
    disp.set_default_handler(lambda address, *args: received.append((address, *args)))
    server = osc_server.ThreadingOSCUDPServer((LOOPBACK, 0), disp)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        sender = VmcSender(LOOPBACK, server.server_address[1], avatar)
        eyelid = avatar.joint("close_t_r_eyelid")
        blinks = [0.0, 0.5, 1.0]
        for k, blink in enumerate(blinks):
            q = avatar.rest_qpos
            q[avatar.joint("r_elbow_flexion").qpos_index] = np.pi / 2
            q[eyelid.qpos_index] = blink * eyelid.range[1]
            sender.send(q, time_s=k / 25)
        sender.close()
        end = time.monotonic() + 3.0
        while sum(m[0] == "/VMC/Ext/T" for m in received) < len(blinks) and time.monotonic() < end:
            time.sleep(0.01)
    finally:
        server.shutdown()
        server.server_close()
    addresses = {m[0] for m in received}
    assert {
        "/VMC/Ext/Root/Pos",
        "/VMC/Ext/Bone/Pos",
        "/VMC/Ext/Blend/Val",
        "/VMC/Ext/Blend/Apply",
    } <= addresses
    assert {"/VMC/Ext/OK", "/VMC/Ext/T"} <= addresses
    bones = [m for m in received if m[0] == "/VMC/Ext/Bone/Pos"]
    for bone in bones:
        assert bone[1] in UNITY_HUMAN_BONES
        assert np.linalg.norm(bone[5:9]) == pytest.approx(1.0, abs=1e-6)
    elbow = next(b for b in bones if b[1] == "RightLowerArm")
    x, y, z, w = elbow[5:9]
    angle_deg = np.degrees(2 * np.arccos(abs(w)))
    assert angle_deg == pytest.approx(90.0, abs=1e-4)
    axis = np.sign(w) * np.array([x, y, z]) / np.linalg.norm([x, y, z])
    np.testing.assert_allclose(axis, [0, -1, 0], atol=1e-6)  # forearm swings forward (+Z) from T-pose
    blink_r = [m[2] for m in received if m[0] == "/VMC/Ext/Blend/Val" and m[1] == "Blink_R"]
    np.testing.assert_allclose(blink_r, blinks, atol=1e-6)
