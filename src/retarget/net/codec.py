"""A compact binary packet format for one MPEG-4 FBA frame (BAP and/or FAP), with its codec.

In the spirit of the standard's FBA stream (quantised values, masks, intra and predictive frames,
adaptive arithmetic coding), not bit-exact with it. One packet carries one frame: the BAP and the
FAP of that frame share it. Format version 3. Version 1 spent 17 bytes a frame on its header and
CRC; version 2 had a 1-byte stream id, so a restarted sender drew its old id again once in 256
restarts and its receiver dropped the new stream's frames as stale ones of the old stream.

Byte layout (big-endian)::

    byte 0       bits 7-5 magic 0b101, bits 4-3 version (= 3), bit 2 FAP section, bit 1 BAP
                 section, bit 0 intra (1: absolute values; 0: predictive, differences to the
                 previous frame)
    intra frame  4 stream id (u32, random per encoder; a new id on an intra frame = a sender
                   restart, which draws its old id again once in 2**32 restarts)
                 4 sequence number (u32, wraps)
                 4 timestamp [ms] (u32, wraps)
                 ... arithmetic-coded payload
                 4 CRC-32 (zlib.crc32) of every byte before it
    P frame      1 sequence number, low 8 bits (the decoder extends it next to the last one)
                 ... arithmetic-coded payload
                 1 check byte: the low byte of the CRC-32 of (u32 stream id, full u32 sequence
                   number, every byte before it), so it also fails for a frame of another stream
                   or one more than 128 frames from where the decoder is

An intra frame's header and CRC are 17 bytes (13 + 4), a P frame's 3 (2 + 1).

The payload (:mod:`retarget.net.arithmetic`: adaptive binary arithmetic coding, contexts reset at
every intra frame and carried along the chain of predictive frames, which needs that chain
unbroken anyway) holds, in order:

- P frames: the timestamp's difference to the reference's timestamp plus the reference's own
  frame interval [ms] (0 for a steady frame rate). Intra frames: that interval (unsigned).
- per section (BAP, then FAP, those the flags announce): intra frames code the quantiser scale
  (1-31) and the mask as runs (count, then per run its gap from the previous run's end and its
  length - 1); P frames a "mask changed" flag, and the runs only when it is set. Then one signed
  integer per masked parameter in id order: the quantised value ``q`` (intra) or ``q - q_ref``
  (P, with contexts chosen by the size of that parameter's previous difference: still parameters
  cost a fraction of a bit). FAP section only, when FAP 1 (viseme) / FAP 2 (expression) is
  masked: P frames a "same as the reference" flag, then where needed the raw fields (viseme
  select1, select2 4 bits each, blend 7, def 1; expression select1, select2 3 bits each,
  intensity1, intensity2 8 bits each, init_face 1, def 1).

The value of parameter i is ``q * quant_step_i * scale`` with ``quant_step`` from
:data:`retarget.fba.BAPS` / :data:`retarget.fba.FAPS`, so it differs from the input by at most
``quant_step * scale / 2`` and is exact where that is 1. The reference of a P frame is the previous
frame, whose held values stay for parameters that leave and re-enter the mask. The encoder keeps
the decoder's state, so quantisation errors never accumulate.

The decoder checks length (limit ``max_packet_bytes``, default 1400), magic, version, flags, the
CRC, every field range, and that the code bytes are exactly an encoder's termination of what they
decode to; it raises :class:`PacketError` with a ``reason`` code. A P frame whose reference is not
the decoder's last decoded frame raises :class:`MissingReferenceError`; the decoder then skips P
frames until the next intra one. Parsing uses only :mod:`struct` and integer arithmetic (no
pickle, no eval).
"""

from __future__ import annotations

import secrets
import struct
import zlib
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from retarget.fba.tables import BAPS, FAPS, NUM_BAPS, NUM_FAPS
from retarget.net.arithmetic import BinaryDecoder, BinaryEncoder, CodeError, ContextSet
from retarget.net.defaults import DEFAULT_INTRA_INTERVAL, DEFAULT_MAX_PACKET_BYTES, DEFAULT_QUANT_SCALE
from retarget.net.frame import SEQ_MODULO, FbaFrame, MissingReferenceError, PacketError

__all__ = [
    "FbaDecoder",
    "FbaEncoder",
    "PacketHeader",
    "parse_header",
    "seq_delta",
]

MAGIC = 0b101
VERSION = 3
INTRA_HEADER = struct.Struct(">BIII")
INTRA_HEADER_BYTES = INTRA_HEADER.size
INTRA_CRC_BYTES = 4
P_HEADER_BYTES = 2
P_CHECK_BYTES = 1
#: Stream ids are u32 [-].
STREAM_ID_MODULO = 1 << 32
MAX_QUANT_SCALE = 31
#: Largest |parameter value| a packet may carry [parameter units].
MAX_ABS_VALUE = (1 << 31) - 1

FLAG_INTRA = 0x1
FLAG_BAP = 0x2
FLAG_FAP = 0x4

BAP_QUANT_STEP = np.array([b.quant_step for b in BAPS], dtype=np.int64)
FAP_QUANT_STEP = np.array([f.quant_step for f in FAPS], dtype=np.int64)

# Initial probabilities that a difference is 0, after a previous difference of 0, +1..2, -1..2,
# above +2, below -2 (the sign context of each learns that motion goes on in its direction).
_P_ZERO_BY_BUCKET = (0.9, 0.5, 0.5, 0.2, 0.2)


def _ids(table: tuple, names: tuple[str, ...]) -> tuple[int, ...]:  # type: ignore[type-arg]
    index = {p.name: p.id - 1 for p in table}
    return tuple(index[name] for name in names)


#: Head rotation FAPs (pitch, yaw, roll: 48-50) and the neck BAPs whose sum they equal (vc4 and
#: skullbase tilt, torsion, roll; both in 1e-5 rad): a frame with both sends the FAPs as their
#: difference to the decoded BAP sum, so head motion is not paid for twice.
LINKED_FAPS = _ids(FAPS, ("head_pitch", "head_yaw", "head_roll"))
LINKED_BAPS = tuple(_ids(BAPS, (f"vc4_{axis}", f"skullbase_{axis}")) for axis in ("tilt", "torsion", "roll"))


def seq_delta(a: int, b: int) -> int:
    """Signed wrap-aware difference ``a - b`` of two u32 sequence numbers."""
    return ((a - b + (1 << 31)) % SEQ_MODULO) - (1 << 31)


def _bucket(difference: int) -> int:
    if difference == 0:
        return 0
    return (1 if -2 <= difference <= 2 else 3) + (difference < 0)


class _Models:
    """Where each adaptive context of a stream lives in its probability list (fresh at every intra)."""

    def __init__(self, contexts: ContextSet) -> None:
        self.time = contexts.int_model(0.9)
        self.misc = contexts.int_model(0.5)
        self.mask_changed = contexts.context(0.95)
        self.fap12_same = contexts.context(0.8)
        self.intra = {kind: contexts.int_model(0.3) for kind in ("bap", "fap")}
        self.linked = contexts.int_model(0.8)
        self.residual = {kind: [contexts.int_model(p) for p in _P_ZERO_BY_BUCKET] for kind in ("bap", "fap")}


_CONTEXTS = ContextSet()
_MODELS = _Models(_CONTEXTS)


@dataclass
class _Section:
    """Decoded state of one section kind: held quantised values and the last differences."""

    q: npt.NDArray[np.int64]
    mask: npt.NDArray[np.bool_]
    scale: int
    bucket: npt.NDArray[np.int64]


@dataclass
class _State:
    """Everything a P frame is predicted from (identical in encoder and decoder)."""

    stream_id: int
    seq: int
    timestamp_ms: int
    interval_ms: int
    probs: list[int] = field(default_factory=_CONTEXTS.initial)
    sections: dict[str, _Section] = field(default_factory=dict)
    viseme: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros(4, np.int64))
    expression: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros(6, np.int64))


_KINDS = (("bap", NUM_BAPS, BAP_QUANT_STEP, FLAG_BAP), ("fap", NUM_FAPS, FAP_QUANT_STEP, FLAG_FAP))


def _linked_predictions(state: _State, scale: int) -> dict[int, int]:
    """FAP index -> predicted quantised value from this frame's decoded neck BAPs (where masked)."""
    bap = state.sections.get("bap")
    if bap is None:
        return {}
    predictions = {}
    for fap_index, bap_indices in zip(LINKED_FAPS, LINKED_BAPS, strict=True):
        used = [i for i in bap_indices if bap.mask[i]]
        if used:
            radians_e5 = sum(int(bap.q[i] * BAP_QUANT_STEP[i]) for i in used) * bap.scale
            step = int(FAP_QUANT_STEP[fap_index]) * scale
            predictions[fap_index] = (2 * radians_e5 + step) // (2 * step)  # round half up
    return predictions


def _runs(mask: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return list(zip(starts.tolist(), (ends - starts).tolist(), strict=True))


def _p_check(stream_id: int, seq: int, body: bytes | memoryview) -> int:
    return zlib.crc32(body, zlib.crc32(struct.pack(">II", stream_id, seq))) & 0xFF


# ---------------------------------------------------------------- encoder


class FbaEncoder:
    """Turns :class:`FbaFrame` s into packets, keeping the predictive reference.

    Args:
        intra_interval: an intra frame every this many frames (1 = intra only) [frames].
        quant_scale: multiplier (1-31) of every quant step, the standard's quantiser [-].
        stream_id: 0 to 2**32 - 1; default random (a restarted sender gets a new one).
        first_seq: sequence number of the first packet.
        max_packet_bytes: packets above this raise :class:`PacketError` ("oversized").
    """

    def __init__(
        self,
        *,
        intra_interval: int = DEFAULT_INTRA_INTERVAL,
        quant_scale: int = DEFAULT_QUANT_SCALE,
        stream_id: int | None = None,
        first_seq: int = 0,
        max_packet_bytes: int = DEFAULT_MAX_PACKET_BYTES,
    ) -> None:
        if intra_interval < 1:
            raise PacketError("bad_field", f"intra_interval must be >= 1 frame, got {intra_interval}")
        if not 1 <= quant_scale <= MAX_QUANT_SCALE:
            raise PacketError("bad_field", f"quant_scale must be 1-{MAX_QUANT_SCALE}, got {quant_scale}")
        if stream_id is not None and not 0 <= stream_id < STREAM_ID_MODULO:
            raise PacketError("bad_field", f"stream_id must be 0 to 2**32 - 1, got {stream_id}")
        if max_packet_bytes < INTRA_HEADER_BYTES + INTRA_CRC_BYTES:
            raise PacketError(
                "bad_field", f"max_packet_bytes must be >= {INTRA_HEADER_BYTES + INTRA_CRC_BYTES}"
            )
        self.intra_interval = intra_interval
        self.quant_scale = quant_scale
        self.stream_id = secrets.randbelow(STREAM_ID_MODULO) if stream_id is None else stream_id
        self.seq = first_seq % SEQ_MODULO
        self.max_packet_bytes = max_packet_bytes
        self._since_intra = 0
        self._state: _State | None = None
        self._force_intra = True

    def force_intra(self) -> None:
        """Make the next frame an intra frame."""
        self._force_intra = True

    def encode(self, frame: FbaFrame) -> bytes:
        """The packet for ``frame`` (its ``seq``/``stream_id``/``intra`` fields are ignored)."""
        kinds = [k for k in _KINDS if getattr(frame, f"{k[0]}_values") is not None]
        if not kinds:
            raise PacketError("bad_flags", "a frame needs BAP or FAP values")
        state = self._state
        intra = (
            self._force_intra
            or self._since_intra >= self.intra_interval
            or state is None
            or set(state.sections) != {k[0] for k in kinds}  # a P frame keeps its reference's sections
        )
        timestamp = int(frame.timestamp_ms) % SEQ_MODULO
        flags = (FLAG_INTRA if intra else 0) | sum(k[3] for k in kinds)
        if intra or state is None:
            interval = 0 if state is None else seq_delta(timestamp, state.timestamp_ms)
            state = _State(self.stream_id, self.seq, timestamp, max(interval, 0))
            coder = BinaryEncoder(state.probs)
            coder.uint(state.interval_ms, _MODELS.misc)
        else:
            predicted = (state.timestamp_ms + state.interval_ms) % SEQ_MODULO
            state = _copy_for_next(state, self.seq, timestamp)
            coder = BinaryEncoder(state.probs)
            coder.sint(seq_delta(timestamp, predicted), _MODELS.time)
        try:
            for kind, _n, steps, _flag in kinds:
                _encode_section(coder, state, kind, steps, frame, intra, self.quant_scale)
        except PacketError:
            self._force_intra = True  # the shared contexts may have adapted to a frame never sent
            raise
        payload = coder.finish()
        byte0 = (MAGIC << 5) | (VERSION << 3) | flags
        if intra:
            body = INTRA_HEADER.pack(byte0, self.stream_id, self.seq, timestamp) + payload
            packet = body + struct.pack(">I", zlib.crc32(body))
        else:
            body = bytes((byte0, self.seq & 0xFF)) + payload
            packet = body + bytes((_p_check(self.stream_id, self.seq, body),))
        if len(packet) > self.max_packet_bytes:
            self._force_intra = True
            raise PacketError(
                "oversized",
                f"encoded packet is {len(packet)} bytes, limit max_packet_bytes={self.max_packet_bytes}",
            )
        self._state = state
        self.seq = (self.seq + 1) % SEQ_MODULO
        self._since_intra = 1 if intra else self._since_intra + 1
        self._force_intra = False
        return packet


def _copy_for_next(state: _State, seq: int, timestamp_ms: int) -> _State:
    """The state after a P frame: sections copied, the contexts shared (the caller may clone them)."""
    interval = seq_delta(timestamp_ms, state.timestamp_ms)
    return _State(
        stream_id=state.stream_id,
        seq=seq,
        timestamp_ms=timestamp_ms,
        interval_ms=interval,
        probs=state.probs,
        sections={
            k: _Section(s.q.copy(), s.mask, s.scale, s.bucket.copy()) for k, s in state.sections.items()
        },
        viseme=state.viseme,
        expression=state.expression,
    )


def _encode_mask(coder: BinaryEncoder, models: _Models, mask: npt.NDArray[np.bool_]) -> None:
    runs = _runs(mask)
    coder.uint(len(runs), models.misc)
    end = 0
    for start, length in runs:
        coder.uint(start - end, models.misc)
        coder.uint(length - 1, models.misc)
        end = start + length


def _encode_section(
    coder: BinaryEncoder,
    state: _State,
    kind: str,
    steps: npt.NDArray[np.int64],
    frame: FbaFrame,
    intra: bool,
    scale: int,
) -> None:
    values = getattr(frame, f"{kind}_values")
    mask = getattr(frame, f"{kind}_mask")
    q = np.rint(values / (steps * scale)).astype(np.int64)
    if np.abs(q * steps * scale).max(initial=0) > MAX_ABS_VALUE:
        raise PacketError("bad_field", f"a {kind.upper()} value exceeds |{MAX_ABS_VALUE}|")
    models = _MODELS
    if intra:
        section = _Section(np.zeros(len(mask), np.int64), mask.copy(), scale, np.ones(len(mask), np.int64))
        coder.uint(scale, models.misc)
        _encode_mask(coder, models, mask)
        linked = _linked_predictions(state, scale) if kind == "fap" else {}
        for i in np.flatnonzero(mask).tolist():
            if i in linked:
                coder.sint(int(q[i]) - linked[i], models.linked)
            else:
                coder.sint(int(q[i]), models.intra[kind])
            section.q[i] = q[i]
    else:
        section = state.sections[kind]
        changed = not np.array_equal(section.mask, mask)
        coder.bit(int(changed), models.mask_changed)
        if changed:
            _encode_mask(coder, models, mask)
            section.mask = mask.copy()
        residual_models = models.residual[kind]
        linked = _linked_predictions(state, scale) if kind == "fap" else {}
        for i in np.flatnonzero(mask).tolist():
            if i in linked:
                coder.sint(int(q[i]) - linked[i], models.linked)
            else:
                difference = int(q[i] - section.q[i])
                coder.sint(difference, residual_models[section.bucket[i]])
                section.bucket[i] = _bucket(difference)
            section.q[i] = q[i]
    state.sections[kind] = section
    if kind == "fap":
        _encode_fap12(coder, state, mask, frame, intra)


def _encode_fap12(
    coder: BinaryEncoder, state: _State, mask: npt.NDArray[np.bool_], frame: FbaFrame, intra: bool
) -> None:
    viseme, expression = np.asarray(frame.viseme), np.asarray(frame.expression)
    if mask[0]:
        s1, s2, blend, vdef = (int(x) for x in viseme)
        if not (0 <= s1 <= 15 and 0 <= s2 <= 15 and 0 <= blend <= 127 and vdef in (0, 1)):
            raise PacketError(
                "bad_field", f"viseme {viseme.tolist()} out of range (selects 0-15, blend 0-127)"
            )
        same = not intra and np.array_equal(viseme, state.viseme)
        if not intra:
            coder.bit(int(not same), _MODELS.fap12_same)
        if not same:
            coder.bits((s1 << 12) | (s2 << 8) | (blend << 1) | vdef, 16)
        state.viseme = viseme.astype(np.int64)  # a copy
    if mask[1]:
        e1, i1, e2, i2, init, edef = (int(x) for x in expression)
        if not (0 <= e1 <= 7 and 0 <= e2 <= 7 and 0 <= i1 <= 255 and 0 <= i2 <= 255 and init in (0, 1)):
            raise PacketError("bad_field", f"expression {expression.tolist()} out of range")
        if edef not in (0, 1):
            raise PacketError("bad_field", f"expression_def must be 0/1, got {edef}")
        same = not intra and np.array_equal(expression, state.expression)
        if not intra:
            coder.bit(int(not same), _MODELS.fap12_same)
        if not same:
            coder.bits((e1 << 21) | (e2 << 18) | (i1 << 10) | (i2 << 2) | (init << 1) | edef, 24)
        state.expression = expression.astype(np.int64)  # a copy


# ---------------------------------------------------------------- decoder


@dataclass(frozen=True)
class PacketHeader:
    """The header of a packet that passed the length, magic, version, flag and CRC checks.

    Attributes:
        flags: intra / BAP / FAP bits.
        stream_id: the sender's stream id (for a P frame: the one it was checked against).
        seq: full u32 sequence number (for a P frame: extended next to the given one).
        ref_seq: the frame it is predicted from (``seq`` for an intra frame).
        timestamp_ms: [ms], ``None`` for a P frame (it is in the payload).
    """

    flags: int
    stream_id: int
    seq: int
    ref_seq: int
    timestamp_ms: int | None

    @property
    def intra(self) -> bool:
        """True for an intra frame."""
        return bool(self.flags & FLAG_INTRA)


def _check_byte0(packet: bytes | memoryview, max_packet_bytes: int) -> int:
    n = len(packet)
    if n > max_packet_bytes:
        raise PacketError("oversized", f"{n} bytes, limit max_packet_bytes={max_packet_bytes}")
    if n < P_HEADER_BYTES + P_CHECK_BYTES:
        raise PacketError("truncated", f"{n} bytes, a packet has at least {P_HEADER_BYTES + P_CHECK_BYTES}")
    byte0 = packet[0]
    if byte0 >> 5 != MAGIC:
        raise PacketError("bad_magic", f"first byte {byte0:#04x}: its top 3 bits are not 0b101")
    if (byte0 >> 3) & 0x3 != VERSION:
        raise PacketError(
            "bad_version", f"version {(byte0 >> 3) & 0x3}, this decoder reads version {VERSION}"
        )
    if not byte0 & (FLAG_BAP | FLAG_FAP):
        raise PacketError("bad_flags", f"flags {byte0 & 0x7:#x}: no BAP or FAP section")
    return byte0


def parse_header(
    packet: bytes | memoryview,
    *,
    max_packet_bytes: int = DEFAULT_MAX_PACKET_BYTES,
    stream_id: int | None = None,
    near_seq: int | None = None,
) -> PacketHeader:
    """Check a packet's size, magic, version, flags and CRC; return its header.

    Args:
        packet: the datagram.
        max_packet_bytes: size limit.
        stream_id: the stream a P frame must belong to (the last intra frame's).
        near_seq: a sequence number close to the P frame's (the last one received), to extend
            its 8 bits.

    Raises:
        PacketError: reason oversized, truncated, bad_magic, bad_version, bad_flags, bad_crc.
        MissingReferenceError: a P frame and no ``stream_id``/``near_seq`` (no intra frame yet).
    """
    byte0 = _check_byte0(packet, max_packet_bytes)
    n = len(packet)
    if byte0 & FLAG_INTRA:
        if n < INTRA_HEADER_BYTES + INTRA_CRC_BYTES:
            raise PacketError(
                "truncated", f"{n} bytes, an intra frame has at least {INTRA_HEADER_BYTES + INTRA_CRC_BYTES}"
            )
        (crc,) = struct.unpack_from(">I", packet, n - INTRA_CRC_BYTES)
        if zlib.crc32(packet[: n - INTRA_CRC_BYTES]) != crc:
            raise PacketError("bad_crc", "CRC-32 does not match the packet's bytes")
        _, sid, seq, timestamp = INTRA_HEADER.unpack_from(packet, 0)
        return PacketHeader(byte0 & 0x7, sid, seq, seq, timestamp)
    if stream_id is None or near_seq is None:
        raise MissingReferenceError("predictive frame before any intra frame of its stream")
    seq = (near_seq + ((packet[1] - near_seq + 128) % 256) - 128) % SEQ_MODULO
    if _p_check(stream_id, seq, packet[: n - P_CHECK_BYTES]) != packet[n - 1]:
        raise PacketError(
            "bad_crc", f"check byte does not match (corrupt, or not frame ~{near_seq} of stream {stream_id})"
        )
    return PacketHeader(byte0 & 0x7, stream_id, seq, (seq - 1) % SEQ_MODULO, None)


class FbaDecoder:
    """Turns packets back into :class:`FbaFrame` s, keeping the predictive reference.

    Args:
        max_packet_bytes: larger packets are rejected ("oversized").
    """

    def __init__(self, *, max_packet_bytes: int = DEFAULT_MAX_PACKET_BYTES) -> None:
        self.max_packet_bytes = max_packet_bytes
        self._state: _State | None = None

    def reset(self) -> None:
        """Forget the reference (the next predictive frame raises MissingReferenceError)."""
        self._state = None

    def decode(self, packet: bytes | memoryview) -> FbaFrame:
        """Decode one packet.

        Raises:
            PacketError: malformed (see :data:`retarget.net.frame.REASONS`); the reference is kept.
            MissingReferenceError: P frame whose reference was not the last decoded frame.
        """
        last = self._state
        header = parse_header(
            packet,
            max_packet_bytes=self.max_packet_bytes,
            stream_id=None if last is None else last.stream_id,
            near_seq=None if last is None else (last.seq + 1) % SEQ_MODULO,
        )
        # parse_header refuses a P frame when there is no reference at all (last is None)
        if not header.intra and last is not None and last.seq != header.ref_seq:
            raise MissingReferenceError(
                f"frame {header.seq} of stream {header.stream_id} refers to frame {header.ref_seq}; "
                f"last decoded: {last.seq}; waiting for an intra frame"
            )
        if header.intra:
            code = packet[INTRA_HEADER_BYTES : len(packet) - INTRA_CRC_BYTES]
        else:
            code = packet[P_HEADER_BYTES : len(packet) - P_CHECK_BYTES]
        # a P frame works on a copy of the contexts: a bad packet must leave the reference as it was
        probs = _CONTEXTS.initial() if header.intra or last is None else last.probs.copy()
        coder = BinaryDecoder(code, probs)
        try:
            state, fields = _decode_payload(coder, header, last)
            coder.finish()
        except CodeError as err:
            raise PacketError("bad_code", str(err)) from err
        self._state = state
        return FbaFrame(
            **fields,  # type: ignore[arg-type]
            timestamp_ms=state.timestamp_ms,
            seq=header.seq,
            stream_id=header.stream_id,
            intra=header.intra,
        )


def _decode_payload(
    coder: BinaryDecoder, header: PacketHeader, last: _State | None
) -> tuple[_State, dict[str, object]]:
    intra = header.intra
    if intra:
        state = _State(header.stream_id, header.seq, int(header.timestamp_ms or 0), 0, probs=coder.probs)
        state.interval_ms = coder.uint(_MODELS.misc)
    else:
        assert last is not None  # parse_header refused a P frame without a reference
        predicted = last.timestamp_ms + last.interval_ms
        timestamp = (predicted + coder.sint(_MODELS.time)) % SEQ_MODULO
        state = _copy_for_next(last, header.seq, timestamp)
        state.probs = coder.probs
    fields: dict[str, object] = {}
    present = {kind for kind, _n, _s, flag in _KINDS if header.flags & flag}
    if not intra and present != set(state.sections):
        raise PacketError("bad_flags", f"P frame sections {sorted(present)} differ from its reference's")
    for kind, n, steps, flag in _KINDS:
        if header.flags & flag:
            _decode_section(coder, state, kind, n, steps, intra, fields)
    return state, fields


def _decode_mask(coder: BinaryDecoder, models: _Models, n: int, kind: str) -> npt.NDArray[np.bool_]:
    mask = np.zeros(n, bool)
    end = 0
    n_runs = coder.uint(models.misc)
    if n_runs > n:
        raise PacketError("bad_field", f"{kind} mask of {n_runs} runs over {n} parameters")
    for _ in range(n_runs):
        start = end + coder.uint(models.misc)
        end = start + coder.uint(models.misc) + 1
        if end > n:
            raise PacketError("bad_field", f"{kind} mask run ends at {end} > {n} parameters")
        mask[start:end] = True
    return mask


def _decode_section(
    coder: BinaryDecoder,
    state: _State,
    kind: str,
    n: int,
    steps: npt.NDArray[np.int64],
    intra: bool,
    fields: dict[str, object],
) -> None:
    models = _MODELS
    if intra:
        scale = coder.uint(models.misc)
        if not 1 <= scale <= MAX_QUANT_SCALE:
            raise PacketError("bad_field", f"{kind} quantiser scale {scale} (must be 1-{MAX_QUANT_SCALE})")
        mask = _decode_mask(coder, models, n, kind)
        section = _Section(np.zeros(n, np.int64), mask, scale, np.ones(n, np.int64))
        linked = _linked_predictions(state, scale) if kind == "fap" else {}
        for i in np.flatnonzero(mask).tolist():
            if i in linked:
                section.q[i] = linked[i] + coder.sint(models.linked)
            else:
                section.q[i] = coder.sint(models.intra[kind])
    else:
        section = state.sections[kind]
        if coder.bit(models.mask_changed):
            section.mask = _decode_mask(coder, models, n, kind)
        residual_models = models.residual[kind]
        linked = _linked_predictions(state, section.scale) if kind == "fap" else {}
        for i in np.flatnonzero(section.mask).tolist():
            if i in linked:
                section.q[i] = linked[i] + coder.sint(models.linked)
            else:
                difference = coder.sint(residual_models[section.bucket[i]])
                section.bucket[i] = _bucket(difference)
                section.q[i] += difference
    values = np.where(section.mask, section.q * steps * section.scale, 0)
    if np.abs(values).max(initial=0) > MAX_ABS_VALUE:
        raise PacketError("bad_field", f"a decoded {kind} value exceeds |{MAX_ABS_VALUE}|")
    state.sections[kind] = section
    fields[f"{kind}_values"], fields[f"{kind}_mask"] = values, section.mask.copy()
    if kind == "fap":
        viseme, expression = np.zeros(4, np.int64), np.zeros(6, np.int64)
        if section.mask[0]:
            if intra or coder.bit(models.fap12_same):
                v = coder.bits(16)
                viseme[:] = (v >> 12, (v >> 8) & 0xF, (v >> 1) & 0x7F, v & 1)
            else:
                viseme[:] = state.viseme
            state.viseme = viseme
        if section.mask[1]:
            if intra or coder.bit(models.fap12_same):
                e = coder.bits(24)
                expression[:] = (
                    e >> 21,
                    (e >> 10) & 0xFF,
                    (e >> 18) & 0x7,
                    (e >> 2) & 0xFF,
                    (e >> 1) & 1,
                    e & 1,
                )
            else:
                expression[:] = state.expression
            state.expression = expression
        fields["viseme"], fields["expression"] = viseme.copy(), expression.copy()
