"""``retarget send`` to ``retarget receive`` on loopback: only animation parameters travel."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from receiver_helpers import ReceiverThread

from retarget import cli
from retarget.avatar import load_avatar
from retarget.exceptions import RetargetError
from retarget.fba import read_bap
from retarget.net import FbaDecoder, FbaReceiver
from retarget.net.codec import BAP_QUANT_STEP
from retarget.run import run
from retarget.streaming import FrameStreamer, parse_address

#: The issue's target for BAP plus FAP (UDP payload; scripts/bench_bandwidth.py reports the clips).
TARGET_BITS_PER_S = 2000


def _assert_within_half_step(folder, quant_scale: int) -> None:
    """The received BAPs equal the sent file's within half a quantiser step, where animated."""
    ours = read_bap(folder / "sent" / "animation.bap")
    theirs = read_bap(folder / "received" / "animation.bap")
    half_step = BAP_QUANT_STEP * quant_scale / 2
    animated = ours.mask[0]
    assert np.all(np.abs(ours.values - theirs.values)[:, animated] <= half_step[animated])


def _stream_head_nodding(streamer: FrameStreamer, shared_data, tmp_path, frames: int):
    """Run the pipeline on head_nodding.mp4 into tmp_path/sent, each frame through ``streamer``."""
    try:
        return run(
            shared_data / "video/head_nodding.mp4",
            tmp_path / "sent",
            render=False,
            max_frames=frames,
            on_frame=streamer,
        )
    finally:
        streamer.close()  # WebSocket: close 1001, the receiver ends without its idle timeout


def test_sent_and_received_animation_agree_within_the_quantisation_step(tmp_path, shared_data):
    avatar = load_avatar()
    receiver = ReceiverThread(("127.0.0.1", 0), tmp_path / "received", idle_timeout_s=1.5, render=False)
    streamer = FrameStreamer(avatar, ("127.0.0.1", receiver.port), None)
    sent = _stream_head_nodding(streamer, shared_data, tmp_path, 120)
    result = receiver.join()
    assert result.frames == sent.frames == 120 and result.stats.lost == 0
    assert streamer.sender is not None
    _assert_within_half_step(tmp_path, streamer.encoder.quant_scale)
    bits_per_s = streamer.bytes * 8 / (sent.frames / sent.fps)
    assert bits_per_s < TARGET_BITS_PER_S


def test_addresses_are_checked():
    assert parse_address(":9000") == ("127.0.0.1", 9000)
    with pytest.raises(RetargetError, match="HOST:PORT"):
        parse_address("localhost")


def test_receive_refuses_a_remote_bind_without_the_flag(tmp_path, capsys):
    assert cli.main(["receive", "--listen", "0.0.0.0:0", "--duration", "0.1", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("retarget: error: refusing to listen on '0.0.0.0': only loopback")
    assert "Traceback" not in "".join(err)


@pytest.mark.parametrize("listen", ["127.0.0.2:0", "[::1]:0", "localhost:0"])
def test_receive_listens_on_any_loopback_address(tmp_path, capsys, listen):
    if "::1" in listen and not socket.has_ipv6:
        pytest.skip("no IPv6 here")
    code = cli.main(
        ["receive", "--listen", listen, "--duration", "0.2", "--no-render", "--out", str(tmp_path)]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and err[-1].startswith("retarget: error: no FBA frames arrived from "), err


def test_send_refuses_a_malformed_allowed_origin_in_one_line(tmp_path, capsys):
    args = ["send", str(tmp_path / "clip.mp4"), "--ws", "127.0.0.1:0", "--ws-allow-origin", "evil.example"]
    assert cli.main([*args, "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'evil.example' is not a browser origin" in err[0], err


def test_streamer_hands_its_allowed_origins_to_the_broadcaster():
    streamer = FrameStreamer(
        load_avatar(), None, None, ws_listen=("127.0.0.1", 0), ws_allowed_origins=["http://10.1.2.3:8000"]
    )
    try:
        assert streamer.websocket is not None
        assert streamer.websocket.allowed_origins == {"http://10.1.2.3:8000"}
    finally:
        streamer.close()


def test_websocket_stream_reaches_a_client_joining_before_the_first_frame(tmp_path, shared_data):
    avatar = load_avatar()
    streamer = FrameStreamer(avatar, None, None, ws_listen=("127.0.0.1", 0))
    assert streamer.websocket is not None
    receiver = ReceiverThread(
        streamer.websocket.url,
        tmp_path / "received",
        idle_timeout_s=3.0,
        render=False,
        png_dir=tmp_path / "png",
    )
    assert streamer.websocket.wait_for_client(10)
    assert streamer.websocket.clients == 1
    sent = _stream_head_nodding(streamer, shared_data, tmp_path, 60)
    result = receiver.join()
    assert result.frames == sent.frames == 60 and result.stats.dropped_total == 0
    assert len(list((tmp_path / "png").glob("frame_*.png"))) == 60
    _assert_within_half_step(tmp_path, streamer.encoder.quant_scale)


@pytest.mark.parametrize("udp_too", [False, True], ids=["websocket", "websocket+udp"])
def test_websocket_client_joining_mid_stream_decodes_from_its_first_frame(tmp_path, request, udp_too):
    """A browser that joins after the stream started gets an intra frame at once, not P frames it
    cannot decode until the next periodic intra frame (frame 50 at the default interval: the
    client joins after frame 10).

    With UDP as well, both transports carry the same packets from one encoder: the intra frame
    forced at the join reaches the UDP receiver too.
    """
    avatar = load_avatar()
    udp = FbaReceiver("127.0.0.1", 0) if udp_too else None
    if udp is not None:
        request.addfinalizer(udp.close)
    fba_to = ("127.0.0.1", udp.port) if udp is not None else None
    streamer = FrameStreamer(avatar, fba_to, None, ws_listen=("127.0.0.1", 0))
    assert streamer.websocket is not None
    joint = avatar.joint("r_shoulder_flexion").qpos_index

    def send(k: int) -> None:
        qpos = avatar.rest_qpos.copy()
        qpos[joint] = 0.3 * np.sin(0.2 * k)
        streamer(k / 25.0, qpos)

    for k in range(10):  # nobody listens yet
        send(k)
    bytes_before_join = streamer.bytes
    receiver = ReceiverThread(streamer.websocket.url, tmp_path / "received", idle_timeout_s=3.0, render=False)
    assert streamer.websocket.wait_for_client(10)
    try:
        for k in range(10, 30):
            send(k)
    finally:
        streamer.close()
    result = receiver.join()
    assert receiver.error is None, receiver.error  # e.g. nothing decodable arrived
    assert result.frames == 20 and result.stats.dropped_total == 0
    # the WebSocket client got exactly the packets counted from the join on
    assert result.stats.bytes == streamer.bytes - bytes_before_join
    if udp is None:
        return
    frames = []
    deadline = time.monotonic() + 10
    while len(frames) < 30 and time.monotonic() < deadline:
        frames += udp.poll(0.05)
    frames += udp.flush()
    assert udp.stats.lost == 0 and udp.stats.dropped_total == 0
    assert [f.timestamp_ms for f in frames] == [k * 40 for k in range(30)]
    assert frames[10].intra is True  # the intra frame forced by the join reached UDP too
    assert [k for k, f in enumerate(frames) if f.intra] == [0, 10]
    assert streamer.sender is not None
    assert streamer.bytes == streamer.sender.bytes_sent == udp.stats.bytes  # one encoder: each packet once


def test_send_cli_with_a_file_waits_for_its_websocket_client(tmp_path, shared_data):
    """``retarget send FILE --ws`` waits for its first client; ``--ws-allow-origin`` lets that page in."""
    import socket
    import time

    from websockets.exceptions import ConnectionClosedOK, InvalidStatus
    from websockets.sync.client import connect

    with socket.socket() as probe:  # a free port
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    env = {**os.environ, "MUJOCO_GL": "egl"}
    video = str(shared_data / "video/head_nodding.mp4")
    page = "http://viewer.example:8000"
    args = ["send", video, "--ws", f"127.0.0.1:{port}", "--no-render", "--max-frames", "40"]
    sender = subprocess.Popen(
        [sys.executable, "-m", "retarget", *args, "--ws-allow-origin", page, "--out", str(tmp_path / "sent")],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    url = f"ws://127.0.0.1:{port}/fba"
    packets: list[bytes] = []
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                with pytest.raises(InvalidStatus, match="403"):  # another web page: refused
                    connect(url, origin="http://other.example:8000", proxy=None, open_timeout=5).close()
                break
            except OSError:  # not listening yet
                if time.monotonic() > deadline or sender.poll() is not None:
                    raise
                time.sleep(0.2)
        with connect(url, origin=page, proxy=None, open_timeout=5) as client:
            with pytest.raises(ConnectionClosedOK):
                while True:
                    packets.append(client.recv(timeout=30))
        out, err = sender.communicate(timeout=60)
    finally:
        sender.kill()
    assert sender.returncode == 0, err
    assert len(packets) == 40 and packets[0][0] & 1  # an intra frame first
    decoder = FbaDecoder()
    assert [decoder.decode(p).seq for p in packets] == list(range(40))
    assert "waiting up to" in err and "sent 40 frames" in out
