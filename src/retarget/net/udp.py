"""FBA packets over UDP: a sender (one packet per frame) and a receiver with a bounded jitter buffer.

The receiver listens on loopback (``localhost``, 127.0.0.0/8, ``::1``) unless ``allow_remote=True``.
Each :meth:`FbaReceiver.poll` reads the waiting datagrams (at most ``max_packets_per_poll``) into one
fixed buffer, checks them (size, CRC, header) and stores the good ones in a jitter buffer of
``buffer_frames`` slots. Frames leave the buffer in sequence order: at once when they are the next
expected one, otherwise when the buffer is full or the oldest has waited ``max_delay_s``; the
skipped sequence numbers count as lost. Output never goes backwards: a packet behind the last
delivered frame is a duplicate (if seen in the last 64) or late (reordered) and is dropped.

Stream changes: an intra frame with a new stream id (a u32 each sender draws at random) is a sender
restart and resets the stream at once. An intra frame of the current stream more than
:data:`MAX_FORWARD_JUMP` ahead of the highest sequence number received, or more than
:data:`MAX_BACKWARD_JUMP` behind the next one to deliver, is held and dropped ("out_of_window"):
the stream moves there only when the stream's next intra frame follows it within
:data:`MAX_FORWARD_JUMP` before any packet inside the window arrives. So one forged, corrupt or
stale packet costs no frame, and a sender that kept counting through a long outage, or one
restarted with the same fixed stream id, costs one intra interval more. Predictive frames whose
reference is missing are dropped until the next intra frame; a P frame carries 8 bits of its
sequence number and a check byte over the full number and the stream id, so one of an old stream
(or from more than 128 frames away) fails the check and counts as "bad_crc". Memory is fixed: the
receive buffer, the jitter slots, one held header, a 64-bit seen window and counters. Time comes
from a clock the receiver is given (``time.monotonic`` by default), so tests can drive it.
"""

from __future__ import annotations

import builtins
import ipaddress
import logging
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from retarget.exceptions import RetargetError
from retarget.net.codec import FbaDecoder, FbaEncoder, PacketHeader, parse_header, seq_delta
from retarget.net.defaults import DEFAULT_INTRA_INTERVAL, DEFAULT_MAX_PACKET_BYTES, DEFAULT_QUANT_SCALE
from retarget.net.frame import REASONS, SEQ_MODULO, FbaFrame, PacketError

logger = logging.getLogger(__name__)

#: How far ahead of the highest sequence number received an intra frame of the current stream is
#: followed at once [frames]. 256 frames are 10 s at 25 fps and 4 s at 60 fps: a longer gap is an
#: outage, not loss, and twice the +-128 frames within which a P frame's 8-bit sequence number is
#: told apart. Further ahead (a forged or corrupt packet, or a sender that kept counting through an
#: outage), the stream's next intra frame must confirm the jump.
MAX_FORWARD_JUMP = 256
#: An intra frame of the current stream up to this far behind the next frame to deliver is late
#: (dropped); further behind, the stream's next intra frame must confirm it (a sender restarted
#: with the same stream id) [frames].
MAX_BACKWARD_JUMP = 1000
#: What :attr:`StreamStats.dropped` counts beyond the codec's reasons.
RECEIVER_REASONS = ("duplicate", "late", "out_of_window")
_SEEN_WINDOW = 64
_RECV_BUFFER_BYTES = 65536


class StreamError(RetargetError):
    """An FBA stream could not be opened (bad address, port in use, remote bind not allowed)."""


def bare_host(host: str) -> str:
    """``host`` without the brackets of an IPv6 address in a URL or ``[::1]:PORT`` form."""
    return host[1:-1] if host.startswith("[") and host.endswith("]") else host


def is_loopback(host: str) -> bool:
    """True for ``localhost``, an address in 127.0.0.0/8, ``::1`` or ``::ffff:127.x.x.x``.

    Args:
        host: a host name or an IPv4/IPv6 address (IPv6 with or without brackets).
    """
    name = bare_host(host)
    if name.lower() == "localhost":
        return True
    try:
        address = ipaddress.ip_address(name)
    except ValueError:
        return False
    if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped is not None:
        return address.ipv4_mapped.is_loopback
    return address.is_loopback


def check_listen_host(host: str, *, allow_remote: bool) -> None:
    """Refuse to listen on a non-loopback ``host`` unless ``allow_remote`` (both transports).

    Raises:
        StreamError: ``host`` is not loopback and ``allow_remote`` is False.
    """
    if not allow_remote and not is_loopback(host):
        raise StreamError(
            f"refusing to listen on {host!r}: only loopback (localhost, 127.0.0.0/8, ::1) unless "
            "allow_remote=True (CLI: an explicit flag)"
        )


@dataclass
class StreamStats:
    """Counters of one receiver (they only ever grow).

    Attributes:
        received: datagrams read.
        bytes: bytes read.
        decoded: frames decoded and returned.
        dropped: reason -> datagrams dropped: the codec's reasons plus :data:`RECEIVER_REASONS`
            (a P frame of an old stream fails its check byte: "bad_crc"; an intra frame outside
            the window: "out_of_window").
        lost: sequence numbers skipped (never arrived in time, or jumped over).
        duplicates: datagrams whose sequence number was already received.
        reordered: datagrams arriving after a higher sequence number of the same stream.
        restarts: sender restarts followed.
        jumps: jumps out of the window followed (confirmed by a second intra frame).
    """

    received: int = 0
    bytes: int = 0
    decoded: int = 0
    dropped: dict[str, int] = field(default_factory=lambda: dict.fromkeys((*REASONS, *RECEIVER_REASONS), 0))
    lost: int = 0
    duplicates: int = 0
    reordered: int = 0
    restarts: int = 0
    jumps: int = 0

    @property
    def dropped_total(self) -> int:
        """All dropped datagrams."""
        return sum(self.dropped.values())

    def decode(self, decoder: FbaDecoder, packet: builtins.bytes) -> FbaFrame | None:
        """Decode one packet, counting it as decoded or dropped (with the codec's reason)."""
        try:
            frame = decoder.decode(packet)
        except PacketError as err:
            self.dropped[err.reason] += 1
            return None
        self.decoded += 1
        return frame


class FbaSender:
    """Sends one FBA packet per frame to ``host:port`` over UDP.

    Args:
        host: destination host name or IPv4/IPv6 address (resolved once, here).
        port: destination port.
        intra_interval, quant_scale, stream_id, max_packet_bytes: see :class:`FbaEncoder`.

    Raises:
        StreamError: the host cannot be resolved, or no UDP socket could be opened.
    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        intra_interval: int = DEFAULT_INTRA_INTERVAL,
        quant_scale: int = DEFAULT_QUANT_SCALE,
        stream_id: int | None = None,
        max_packet_bytes: int = DEFAULT_MAX_PACKET_BYTES,
    ) -> None:
        self.address = (host, int(port))
        try:
            family, _, _, _, destination = socket.getaddrinfo(
                bare_host(host), int(port), type=socket.SOCK_DGRAM
            )[0]
        except (OSError, OverflowError, UnicodeError) as err:
            raise StreamError(f"cannot send to {host}:{port}: {err}") from err
        self._destination: tuple[str, int] | tuple[str, int, int, int] = destination  # type: ignore[assignment]
        self.encoder = FbaEncoder(
            intra_interval=intra_interval,
            quant_scale=quant_scale,
            stream_id=stream_id,
            max_packet_bytes=max_packet_bytes,
        )
        try:
            self._sock = socket.socket(family, socket.SOCK_DGRAM)
        except OSError as err:
            raise StreamError(f"cannot open a UDP socket: {err}") from err
        self.packets_sent = 0
        self.bytes_sent = 0

    def send(self, frame: FbaFrame) -> int:
        """Encode and send one frame; returns the packet size [bytes]."""
        return self.send_packet(self.encoder.encode(frame))

    def send_packet(self, packet: bytes) -> int:
        """Send one packet already encoded (e.g. by an encoder shared with other transports)."""
        try:
            self._sock.sendto(packet, self._destination)
        except OSError as err:
            raise StreamError(f"cannot send to {self.address[0]}:{self.address[1]}: {err}") from err
        self.packets_sent += 1
        self.bytes_sent += len(packet)
        return len(packet)

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()

    def __enter__(self) -> FbaSender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class FbaReceiver:
    """Receives FBA packets on ``host:port`` and returns decoded frames in order.

    Args:
        host: address to bind; loopback unless ``allow_remote``.
        port: port to bind (0 = any free port, see :attr:`port`).
        allow_remote: allow binding a non-loopback address.
        buffer_frames: jitter buffer slots (>= 1).
        max_delay_s: longest time a frame waits for a missing earlier one [s] (0 = never wait).
        max_packet_bytes: larger datagrams are dropped ("oversized").
        max_packets_per_poll: datagrams read per :meth:`poll` at most.
        clock: the time [s] the jitter buffer measures waits with (monotonic).

    Raises:
        StreamError: bad option, non-loopback host without ``allow_remote``, or the bind failed.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        allow_remote: bool = False,
        buffer_frames: int = 8,
        max_delay_s: float = 0.1,
        max_packet_bytes: int = DEFAULT_MAX_PACKET_BYTES,
        max_packets_per_poll: int = 256,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        check_listen_host(host, allow_remote=allow_remote)
        if buffer_frames < 1 or max_packets_per_poll < 1 or max_delay_s < 0:
            raise StreamError("buffer_frames and max_packets_per_poll must be >= 1, max_delay_s >= 0")
        name = bare_host(host)
        family = socket.AF_INET6 if ":" in name else socket.AF_INET
        try:
            self._sock = socket.socket(family, socket.SOCK_DGRAM)
            self._sock.bind((name, int(port)))
        except (OSError, OverflowError) as err:
            raise StreamError(f"cannot listen on {host}:{port}: {err}") from err
        self._sock.setblocking(False)
        self.port: int = self._sock.getsockname()[1]
        self.buffer_frames = buffer_frames
        self.max_delay_s = max_delay_s
        self.max_packet_bytes = max_packet_bytes
        self.max_packets_per_poll = max_packets_per_poll
        self.stats = StreamStats()
        self._clock = clock
        self._decoder = FbaDecoder(max_packet_bytes=max_packet_bytes)
        self._recv = bytearray(_RECV_BUFFER_BYTES)
        self._view = memoryview(self._recv)
        # jitter buffer: fixed slots of (seq, arrival time, packet bytes) or None
        self._slots: list[tuple[int, float, bytes] | None] = [None] * buffer_frames
        self._stream: int | None = None
        self._next: int | None = None  # next sequence number to deliver
        self._highest: int | None = None  # highest sequence number received
        self._seen = 0  # bit i: seq (highest - i) received
        self._held: PacketHeader | None = None  # an intra frame out of the window, until confirmed

    # ------------------------------------------------------------ public API

    def poll(self, timeout_s: float = 0.0) -> list[FbaFrame]:
        """Read waiting datagrams (waiting up to ``timeout_s`` [s] for the first) and return new frames.

        Never raises for a bad datagram: it is counted in :attr:`stats` and dropped.
        """
        try:
            readable, _, _ = select.select([self._sock], [], [], max(0.0, timeout_s))
        except (OSError, ValueError):
            return []
        frames: list[FbaFrame] = []
        if readable:
            for _ in range(self.max_packets_per_poll):
                try:
                    n = self._sock.recv_into(self._recv)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError as err:  # e.g. ICMP port unreachable surfaced on Linux
                    logger.debug("UDP receive error ignored: %s", err)
                    continue
                self._accept(self._view[:n], frames)
        self._release(self._clock(), frames, force=False)
        return frames

    def flush(self) -> list[FbaFrame]:
        """Deliver every buffered frame now (skipping gaps), e.g. at the end of a stream."""
        frames: list[FbaFrame] = []
        self._release(self._clock(), frames, force=True)
        return frames

    def buffered(self) -> int:
        """Frames waiting in the jitter buffer."""
        return sum(slot is not None for slot in self._slots)

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()

    def __enter__(self) -> FbaReceiver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ internals

    def _drop(self, reason: str) -> None:
        self.stats.dropped[reason] += 1

    def _accept(self, packet: memoryview, frames: list[FbaFrame]) -> None:
        self.stats.received += 1
        self.stats.bytes += len(packet)
        try:
            header = parse_header(
                packet, max_packet_bytes=self.max_packet_bytes, stream_id=self._stream, near_seq=self._highest
            )
        except PacketError as err:
            self._drop(err.reason)
            return
        # a P frame passed its check against the current stream: only intra frames change the stream
        if header.intra:
            if header.stream_id != self._stream or self._next is None:
                self._restart(header, frames)
            elif not self._in_window(header.seq):
                if not self._confirms_held(header):
                    self._held = header
                    self._drop("out_of_window")
                    return
                self._jump(header, frames)
        self._held = None  # the stream goes on inside the window: a held packet was a stray
        self._track(header, bytes(packet), frames)

    def _in_window(self, seq: int) -> bool:
        assert self._next is not None and self._highest is not None  # a stream is being followed
        return (
            seq_delta(seq, self._highest) <= MAX_FORWARD_JUMP
            and seq_delta(seq, self._next) >= -MAX_BACKWARD_JUMP
        )

    def _confirms_held(self, header: PacketHeader) -> bool:
        held = self._held
        return held is not None and 0 < seq_delta(header.seq, held.seq) <= MAX_FORWARD_JUMP

    def _restart(self, header: PacketHeader, frames: list[FbaFrame]) -> None:
        if self._stream is not None:
            self._release(self._clock(), frames, force=True)
            self.stats.restarts += 1
            logger.info("FBA stream restarted: stream id %s -> %s", self._stream, header.stream_id)
        self._follow(header)

    def _jump(self, header: PacketHeader, frames: list[FbaFrame]) -> None:
        """Move to ``header`` (confirmed out of the window): forward counts as lost, back as a restart."""
        assert self._next is not None  # a stream is being followed
        self._release(self._clock(), frames, force=True)
        ahead = seq_delta(header.seq, self._next)
        if ahead > 0:
            self.stats.lost += ahead
            self.stats.jumps += 1
            logger.info("FBA stream jumped %d frames ahead to %d", ahead, header.seq)
        else:
            self.stats.restarts += 1
            logger.info("FBA stream %s restarted at frame %d", header.stream_id, header.seq)
        self._follow(header)

    def _follow(self, header: PacketHeader) -> None:
        self._stream = header.stream_id
        self._next = header.seq
        self._highest = (header.seq - 1) % SEQ_MODULO
        self._seen = 0
        self._slots = [None] * self.buffer_frames
        self._decoder.reset()

    def _track(self, header: PacketHeader, packet: bytes, frames: list[FbaFrame]) -> None:
        if self._next is None or self._highest is None:
            return
        ahead = seq_delta(header.seq, self._highest)
        if ahead > 0:
            self._seen = ((self._seen << min(ahead, _SEEN_WINDOW)) | 1) & ((1 << _SEEN_WINDOW) - 1)
            self._highest = header.seq
        else:
            back = -ahead
            if back < _SEEN_WINDOW and self._seen >> back & 1:
                self.stats.duplicates += 1
                self._drop("duplicate")
                return
            if back < _SEEN_WINDOW:
                self._seen |= 1 << back
            self.stats.reordered += 1
        if seq_delta(header.seq, self._next) < 0:
            self._drop("late")
            return
        if all(slot is not None for slot in self._slots):  # full: give up waiting for the gap
            self._skip_to_oldest()
            self._deliver_in_order(frames)
        free = next(i for i, slot in enumerate(self._slots) if slot is None)
        self._slots[free] = (header.seq, self._clock(), packet)

    def _skip_to_oldest(self) -> None:
        waiting = [slot for slot in self._slots if slot is not None]
        if waiting and self._next is not None:
            oldest = min(waiting, key=lambda s: seq_delta(s[0], self._next))  # type: ignore[arg-type]
            self.stats.lost += seq_delta(oldest[0], self._next)
            self._next = oldest[0]

    def _deliver_in_order(self, frames: list[FbaFrame]) -> None:
        while self._next is not None:
            index = next(
                (i for i, slot in enumerate(self._slots) if slot is not None and slot[0] == self._next), None
            )
            if index is None:
                return
            packet = self._slots[index][2]  # type: ignore[index]
            self._slots[index] = None
            self._decode(packet, frames)
            self._next = (self._next + 1) % (1 << 32)

    def _release(self, now: float, frames: list[FbaFrame], *, force: bool) -> None:
        while True:
            self._deliver_in_order(frames)
            waiting = [slot for slot in self._slots if slot is not None]
            if not waiting:
                return
            oldest_arrival = min(slot[1] for slot in waiting)
            if not (force or now - oldest_arrival >= self.max_delay_s):
                return
            self._skip_to_oldest()

    def _decode(self, packet: bytes, frames: list[FbaFrame]) -> None:
        frame = self.stats.decode(self._decoder, packet)
        if frame is not None:
            frames.append(frame)
