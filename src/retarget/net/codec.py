"""A compact binary packet format for one MPEG-4 FBA frame (BAP and/or FAP), with its codec.

In the spirit of the standard's FBA stream (quantised, masked, intra and predictive frames), not
bit-exact with it. One packet carries one frame: the BAP and the FAP of that frame share it.

Byte layout (big-endian; ``varint`` = unsigned LEB128, ``zz`` = zig-zag of a signed integer)::

    offset size  field
    0      2     magic 0xFB 0xA5
    2      1     version (high nibble, = 1) | flags (low nibble):
                   bit 0 intra (1: absolute values, 0: predictive, differences to the reference)
                   bit 1 BAP section present
                   bit 2 FAP section present
                   bit 3 reserved, must be 0
    3      1     stream id (random per encoder; a new id on an intra frame = a sender restart)
    4      4     sequence number (u32, wraps)
    8      1     reference back-distance: reference seq = seq - this (0 for intra, >= 1 else)
    9      4     timestamp [ms] (u32, wraps)
    13     ...   sections: BAP then FAP, those the flags announce
    end-4  4     CRC-32 (zlib.crc32) over every byte before it

Each section::

    1 byte   section header: bits 0-1 mask mode, bits 2-6 quantiser scale (1-31), bit 7 sparse
    mask     mode 0 = same mask as the reference (predictive frames only)
             mode 1 = bitmap over the ids, ceil(n_params / 8) bytes, bit (id-1) % 8 of byte (id-1) // 8
             mode 2 = runs: varint run count, then per run varint gap (from the end of the previous run)
                      and varint length - 1
    sparse   only when bit 7 is set: bitmap over the masked parameters (in id order),
             ceil(k / 8) bytes, set where a value follows; the others are a difference of 0
    values   one zz-varint per masked (and, when sparse, flagged) parameter in id order:
             the quantised value q (intra) or q - q_reference (predictive)
    FAP 1/2  FAP section only, absolute in every frame, when FAP 1 (viseme) / FAP 2 (expression) is
             masked: viseme 2 bytes (select1 << 4 | select2, blend << 1 | def);
             expression 3 bytes (select1 << 5 | select2 << 2 | init_face << 1 | def, intensity1,
             intensity2)

The value of parameter i is ``q * quant_step_i * scale`` with ``quant_step`` from
:data:`retarget.fba.BAPS` / :data:`retarget.fba.FAPS`, so it differs from the input by at most
``quant_step * scale / 2`` and is exact where that is 1. The reference of a predictive frame is the
decoder's previous decoded frame, holding the last value of every parameter (0 before any). The
encoder predicts from its own decoded values, so quantisation errors never accumulate.

The decoder checks length (limit ``max_packet_bytes``, default 1400), CRC, magic, version, flags,
every field range and that the packet is consumed exactly, and raises :class:`PacketError` with a
``reason`` code. A predictive frame whose reference is not the decoder's last decoded frame raises
:class:`MissingReferenceError`; the decoder then skips predictive frames until the next intra one.
Parsing uses only :mod:`struct` and integer arithmetic (no pickle, no eval).
"""

from __future__ import annotations

import secrets
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from retarget.exceptions import RetargetError
from retarget.fba.io import FbaAnimation
from retarget.fba.tables import BAPS, FAPS, NUM_BAPS, NUM_FAPS

MAGIC = b"\xfb\xa5"
VERSION = 1
HEADER = struct.Struct(">2sBBIBI")
HEADER_BYTES = HEADER.size
CRC_BYTES = 4
DEFAULT_MAX_PACKET_BYTES = 1400
MAX_QUANT_SCALE = 31
SEQ_MODULO = 1 << 32
#: Largest |parameter value| a packet may carry [parameter units].
MAX_ABS_VALUE = (1 << 31) - 1

FLAG_INTRA = 0x1
FLAG_BAP = 0x2
FLAG_FAP = 0x4

MASK_SAME, MASK_BITMAP, MASK_RUNS = 0, 1, 2

BAP_QUANT_STEP = np.array([b.quant_step for b in BAPS], dtype=np.int64)
FAP_QUANT_STEP = np.array([f.quant_step for f in FAPS], dtype=np.int64)

#: Every reason a :class:`PacketError` can carry.
REASONS = (
    "oversized",
    "truncated",
    "bad_crc",
    "bad_magic",
    "bad_version",
    "bad_flags",
    "bad_field",
    "trailing_bytes",
    "missing_reference",
)


class PacketError(RetargetError):
    """A packet is malformed, or cannot be decoded.

    Args:
        reason: one of :data:`REASONS`.
        detail: what was wrong, expected and found.
    """

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        super().__init__(f"FBA packet rejected ({reason}): {detail}")


class MissingReferenceError(PacketError):
    """A predictive frame arrived whose reference frame was not decoded (lost or not yet seen)."""

    def __init__(self, detail: str) -> None:
        super().__init__("missing_reference", detail)


@dataclass(frozen=True, eq=False)
class FbaFrame:
    """One frame of BAP and/or FAP values, as given to the encoder or returned by the decoder.

    Attributes:
        bap_values: (296,) BAP values [1e-5 rad, translation units], 0 where not masked; ``None``
            when the frame carries no BAPs.
        bap_mask: (296,) True where the BAP is transmitted (``None`` with ``bap_values``).
        fap_values: (68,) FAP values [FAPU, AU], 0 where not masked; ``None`` without FAPs.
        fap_mask: (68,) True where the FAP is transmitted.
        viseme: (4,) FAP 1 select1, select2, blend, def (zeros when FAP 1 is not masked).
        expression: (6,) FAP 2 select1, intensity1, select2, intensity2, init_face, def.
        timestamp_ms: presentation time [ms] (u32, wraps).
        seq: sequence number (set by the encoder / from the packet).
        stream_id: the encoder's stream id (set by the encoder / from the packet).
        intra: True for an intra (absolute) frame.
    """

    bap_values: npt.NDArray[np.int64] | None = None
    bap_mask: npt.NDArray[np.bool_] | None = None
    fap_values: npt.NDArray[np.int64] | None = None
    fap_mask: npt.NDArray[np.bool_] | None = None
    viseme: npt.NDArray[np.int64] | None = None
    expression: npt.NDArray[np.int64] | None = None
    timestamp_ms: int = 0
    seq: int = 0
    stream_id: int = 0
    intra: bool = False

    def __post_init__(self) -> None:
        for kind, n in (("bap", NUM_BAPS), ("fap", NUM_FAPS)):
            values, mask = getattr(self, f"{kind}_values"), getattr(self, f"{kind}_mask")
            if values is None and mask is None:
                continue
            if values is None or mask is None:
                raise PacketError("bad_field", f"FbaFrame needs both {kind}_values and {kind}_mask")
            v = np.array(values).astype(np.int64)
            m = np.array(mask, dtype=bool)
            if v.shape != (n,) or m.shape != (n,):
                raise PacketError(
                    "bad_field",
                    f"{kind}_values and {kind}_mask must have shape ({n},), got {v.shape}, {m.shape}",
                )
            v = np.where(m, v, 0)
            v.setflags(write=False)
            m.setflags(write=False)
            object.__setattr__(self, f"{kind}_values", v)
            object.__setattr__(self, f"{kind}_mask", m)
        for name, width in (("viseme", 4), ("expression", 6)):
            given = getattr(self, name)
            if self.fap_values is None:
                object.__setattr__(self, name, None)
                continue
            array = np.zeros(width, np.int64) if given is None else np.array(given).astype(np.int64)
            if array.shape != (width,):
                raise PacketError(
                    "bad_field", f"FbaFrame.{name} must have shape ({width},), got {array.shape}"
                )
            array.setflags(write=False)
            object.__setattr__(self, name, array)


def frames_from_animations(
    bap: FbaAnimation | None = None, fap: FbaAnimation | None = None
) -> Iterator[FbaFrame]:
    """Yield one :class:`FbaFrame` per frame of a BAP and/or FAP animation.

    With both, the longer sets the frame count and the shorter stops contributing after its end.
    Timestamps follow the first animation's fps [ms].
    """
    anims = [a for a in (bap, fap) if a is not None]
    if not anims:
        raise PacketError("bad_field", "frames_from_animations needs a BAP or a FAP animation")
    fps = anims[0].fps
    for k in range(max(a.n_frames for a in anims)):
        fields: dict[str, object] = {"timestamp_ms": round(k * 1000.0 / fps) % SEQ_MODULO}
        if bap is not None and k < bap.n_frames:
            fields.update(bap_values=bap.values[k], bap_mask=bap.mask[k])
        if fap is not None and k < fap.n_frames:
            fields.update(fap_values=fap.values[k], fap_mask=fap.mask[k])
            fields.update(viseme=fap.viseme[k], expression=fap.expression[k])  # type: ignore[index]
        yield FbaFrame(**fields)  # type: ignore[arg-type]


def animations_from_frames(
    frames: list[FbaFrame], *, fps: float, name: str = "retarget"
) -> tuple[FbaAnimation | None, FbaAnimation | None]:
    """Build the BAP and FAP animations (``None`` where no frame carried that kind) from frames."""
    out: list[FbaAnimation | None] = []
    for kind, n, version in (("bap", NUM_BAPS, "3.2"), ("fap", NUM_FAPS, "2.1")):
        rows = [f for f in frames if getattr(f, f"{kind}_values") is not None]
        if not rows:
            out.append(None)
            continue
        viseme = expression = None
        if kind == "fap":
            viseme = np.stack([np.asarray(f.viseme) for f in rows])
            expression = np.stack([np.asarray(f.expression) for f in rows])
        out.append(
            FbaAnimation(
                kind=kind,
                version=version,
                name=name,
                fps=fps,
                values=np.stack([getattr(f, f"{kind}_values") for f in rows]).reshape(-1, n),
                mask=np.stack([getattr(f, f"{kind}_mask") for f in rows]).reshape(-1, n),
                viseme=viseme,
                expression=expression,
            )
        )
    return out[0], out[1]


# ---------------------------------------------------------------- varints and bitmaps


def _put_varint(out: bytearray, value: int) -> None:
    while value > 0x7F:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)


def _zigzag(value: int) -> int:
    return (value << 1) ^ (value >> 63) if value < 0 else value << 1


def _unzigzag(value: int) -> int:
    return (value >> 1) ^ -(value & 1)


def _bitmap(bits: npt.NDArray[np.bool_]) -> bytes:
    return np.packbits(bits, bitorder="little").tobytes()


def _runs(mask: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return list(zip(starts.tolist(), (ends - starts).tolist(), strict=True))


class _Reader:
    """Bounds-checked reading from a packet body; every failure is a :class:`PacketError`."""

    def __init__(self, data: bytes | memoryview, start: int, end: int) -> None:
        self.data, self.pos, self.end = data, start, end

    def byte(self, what: str) -> int:
        if self.pos >= self.end:
            raise PacketError("truncated", f"packet ends before {what}")
        value = self.data[self.pos]
        self.pos += 1
        return value

    def take(self, n: int, what: str) -> bytes:
        if self.pos + n > self.end:
            raise PacketError("truncated", f"packet ends inside {what} ({n} bytes needed)")
        chunk = bytes(self.data[self.pos : self.pos + n])
        self.pos += n
        return chunk

    def varint(self, what: str) -> int:
        value = shift = 0
        while True:
            b = self.byte(what)
            value |= (b & 0x7F) << shift
            if not b & 0x80:
                return value
            shift += 7
            if shift > 35:
                raise PacketError("bad_field", f"varint of {what} longer than 5 bytes")


# ---------------------------------------------------------------- shared state


@dataclass
class _Reference:
    """The decoded state a predictive frame refers to: quantised held values of one kind."""

    q: npt.NDArray[np.int64]
    mask: npt.NDArray[np.bool_]
    scale: int


class _Section:
    """Static description of one section kind."""

    def __init__(self, kind: str, n: int, steps: npt.NDArray[np.int64]) -> None:
        self.kind, self.n, self.steps = kind, n, steps
        self.bitmap_bytes = (n + 7) // 8


_SECTIONS = (_Section("bap", NUM_BAPS, BAP_QUANT_STEP), _Section("fap", NUM_FAPS, FAP_QUANT_STEP))


def seq_delta(a: int, b: int) -> int:
    """Signed wrap-aware difference ``a - b`` of two u32 sequence numbers."""
    return ((a - b + (1 << 31)) % SEQ_MODULO) - (1 << 31)


# ---------------------------------------------------------------- encoder


class FbaEncoder:
    """Turns :class:`FbaFrame` s into packets, keeping the predictive reference.

    Args:
        intra_interval: an intra frame every this many frames (1 = intra only).
        quant_scale: multiplier (1-31) of every quant step, the standard's quantiser [-].
        stream_id: 0-255; default random (a restarted sender gets a new one).
        first_seq: sequence number of the first packet.
        max_packet_bytes: packets above this raise :class:`PacketError` ("oversized").
    """

    def __init__(
        self,
        *,
        intra_interval: int = 25,
        quant_scale: int = 1,
        stream_id: int | None = None,
        first_seq: int = 0,
        max_packet_bytes: int = DEFAULT_MAX_PACKET_BYTES,
    ) -> None:
        if intra_interval < 1:
            raise PacketError("bad_field", f"intra_interval must be >= 1 frame, got {intra_interval}")
        if not 1 <= quant_scale <= MAX_QUANT_SCALE:
            raise PacketError("bad_field", f"quant_scale must be 1-{MAX_QUANT_SCALE}, got {quant_scale}")
        if stream_id is not None and not 0 <= stream_id <= 255:
            raise PacketError("bad_field", f"stream_id must be 0-255, got {stream_id}")
        if max_packet_bytes < HEADER_BYTES + CRC_BYTES:
            raise PacketError("bad_field", f"max_packet_bytes must be >= {HEADER_BYTES + CRC_BYTES}")
        self.intra_interval = intra_interval
        self.quant_scale = quant_scale
        self.stream_id = secrets.randbelow(256) if stream_id is None else stream_id
        self.seq = first_seq % SEQ_MODULO
        self.max_packet_bytes = max_packet_bytes
        self._since_intra = 0
        self._refs: dict[str, _Reference] = {}
        self._force_intra = True

    def force_intra(self) -> None:
        """Make the next frame an intra frame."""
        self._force_intra = True

    def encode(self, frame: FbaFrame) -> bytes:
        """The packet for ``frame`` (its ``seq``/``stream_id``/``intra`` fields are ignored)."""
        kinds = [s for s in _SECTIONS if getattr(frame, f"{s.kind}_values") is not None]
        intra = (
            self._force_intra
            or self._since_intra >= self.intra_interval
            or any(s.kind not in self._refs for s in kinds)
        )
        flags = (FLAG_INTRA if intra else 0) | sum(FLAG_BAP if s.kind == "bap" else FLAG_FAP for s in kinds)
        out = bytearray(
            HEADER.pack(
                MAGIC,
                (VERSION << 4) | flags,
                self.stream_id,
                self.seq,
                0 if intra else 1,
                int(frame.timestamp_ms) % SEQ_MODULO,
            )
        )
        new_refs = {}
        for section in kinds:
            new_refs[section.kind] = self._encode_section(out, section, frame, intra)
        out += struct.pack(">I", zlib.crc32(out))
        if len(out) > self.max_packet_bytes:
            raise PacketError(
                "oversized",
                f"encoded packet is {len(out)} bytes, limit max_packet_bytes={self.max_packet_bytes}",
            )
        self._refs = new_refs
        self.seq = (self.seq + 1) % SEQ_MODULO
        self._since_intra = 1 if intra else self._since_intra + 1
        self._force_intra = False
        return bytes(out)

    def _encode_section(self, out: bytearray, section: _Section, frame: FbaFrame, intra: bool) -> _Reference:
        values = getattr(frame, f"{section.kind}_values")
        mask = getattr(frame, f"{section.kind}_mask")
        step = section.steps * self.quant_scale
        q = np.rint(values / step).astype(np.int64)
        ref = self._refs.get(section.kind)
        if np.abs(q * step).max(initial=0) > MAX_ABS_VALUE:
            raise PacketError("bad_field", f"a {section.kind.upper()} value exceeds |{MAX_ABS_VALUE}|")
        # mask: cheapest of same / bitmap / runs
        if not intra and ref is not None and np.array_equal(ref.mask, mask):
            mode, mask_bytes = MASK_SAME, b""
        else:
            bitmap = _bitmap(mask)
            runs = bytearray()
            runs_list = _runs(mask)
            _put_varint(runs, len(runs_list))
            end = 0
            for start, length in runs_list:
                _put_varint(runs, start - end)
                _put_varint(runs, length - 1)
                end = start + length
            mode, mask_bytes = (MASK_RUNS, bytes(runs)) if len(runs) < len(bitmap) else (MASK_BITMAP, bitmap)
        held = ref.q.copy() if ref is not None and not intra else np.zeros(section.n, np.int64)
        code = q[mask] - (held[mask] if not intra else 0)
        nonzero = code != 0
        dense = bytearray()
        for v in code.tolist():
            _put_varint(dense, _zigzag(v))
        sparse_map = _bitmap(nonzero)
        sparse = bytearray(sparse_map)
        for v in code[nonzero].tolist():
            _put_varint(sparse, _zigzag(v))
        use_sparse = len(sparse) < len(dense)
        out.append(mode | (self.quant_scale << 2) | (0x80 if use_sparse else 0))
        out += mask_bytes
        out += sparse if use_sparse else dense
        if section.kind == "fap":
            _put_fap12(out, mask, frame.viseme, frame.expression)  # type: ignore[arg-type]
        held[mask] = q[mask]
        return _Reference(q=held, mask=mask.copy(), scale=self.quant_scale)


def _put_fap12(
    out: bytearray,
    mask: npt.NDArray[np.bool_],
    viseme: npt.NDArray[np.int64],
    expression: npt.NDArray[np.int64],
) -> None:
    if mask[0]:
        s1, s2, blend, vdef = (int(x) for x in viseme)
        if not (0 <= s1 <= 15 and 0 <= s2 <= 15 and 0 <= blend <= 127 and vdef in (0, 1)):
            raise PacketError(
                "bad_field", f"viseme {viseme.tolist()} out of range (selects 0-15, blend 0-127)"
            )
        out += bytes((s1 << 4 | s2, blend << 1 | vdef))
    if mask[1]:
        e1, i1, e2, i2, init, edef = (int(x) for x in expression)
        if not (0 <= e1 <= 7 and 0 <= e2 <= 7 and 0 <= i1 <= 255 and 0 <= i2 <= 255 and init in (0, 1)):
            raise PacketError("bad_field", f"expression {expression.tolist()} out of range")
        if edef not in (0, 1):
            raise PacketError("bad_field", f"expression_def must be 0/1, got {edef}")
        out += bytes((e1 << 5 | e2 << 2 | init << 1 | edef, i1, i2))


# ---------------------------------------------------------------- decoder


@dataclass(frozen=True)
class PacketHeader:
    """The fixed header of a packet (after length, CRC and magic/version checks)."""

    flags: int
    stream_id: int
    seq: int
    ref_seq: int
    timestamp_ms: int

    @property
    def intra(self) -> bool:
        """True for an intra frame."""
        return bool(self.flags & FLAG_INTRA)


def parse_header(
    packet: bytes | memoryview, *, max_packet_bytes: int = DEFAULT_MAX_PACKET_BYTES
) -> PacketHeader:
    """Check a packet's size, CRC, magic, version and flags; return its header.

    Raises:
        PacketError: with reason oversized, truncated, bad_crc, bad_magic, bad_version, bad_flags.
    """
    n = len(packet)
    if n > max_packet_bytes:
        raise PacketError("oversized", f"{n} bytes, limit max_packet_bytes={max_packet_bytes}")
    if n < HEADER_BYTES + CRC_BYTES:
        raise PacketError("truncated", f"{n} bytes, a packet has at least {HEADER_BYTES + CRC_BYTES}")
    magic, ver_flags, stream_id, seq, back, timestamp = HEADER.unpack_from(packet, 0)
    if magic != MAGIC:
        raise PacketError("bad_magic", f"magic {magic.hex()}, expected {MAGIC.hex()}")
    (crc,) = struct.unpack_from(">I", packet, n - CRC_BYTES)
    if zlib.crc32(packet[: n - CRC_BYTES]) != crc:
        raise PacketError("bad_crc", "CRC-32 does not match the packet's bytes")
    if ver_flags >> 4 != VERSION:
        raise PacketError("bad_version", f"version {ver_flags >> 4}, this decoder reads version {VERSION}")
    flags = ver_flags & 0xF
    if flags & 0x8 or not flags & (FLAG_BAP | FLAG_FAP):
        raise PacketError("bad_flags", f"flags {flags:#x}: reserved bit set or no BAP/FAP section")
    intra = bool(flags & FLAG_INTRA)
    if intra != (back == 0):
        raise PacketError(
            "bad_field", f"reference back-distance {back} for an {'intra' if intra else 'P'} frame"
        )
    return PacketHeader(flags, stream_id, seq, (seq - back) % SEQ_MODULO, timestamp)


class FbaDecoder:
    """Turns packets back into :class:`FbaFrame` s, keeping the predictive reference.

    Args:
        max_packet_bytes: larger packets are rejected ("oversized").
    """

    def __init__(self, *, max_packet_bytes: int = DEFAULT_MAX_PACKET_BYTES) -> None:
        self.max_packet_bytes = max_packet_bytes
        self._refs: dict[str, _Reference] = {}
        self._last: tuple[int, int] | None = None  # (stream_id, seq) of the reference

    def reset(self) -> None:
        """Forget the reference (the next predictive frame raises MissingReferenceError)."""
        self._refs, self._last = {}, None

    def decode(self, packet: bytes | memoryview) -> FbaFrame:
        """Decode one packet.

        Raises:
            PacketError: malformed (see :data:`REASONS`); the reference is kept.
            MissingReferenceError: predictive frame whose reference was not the last decoded frame.
        """
        header = parse_header(packet, max_packet_bytes=self.max_packet_bytes)
        if not header.intra:
            if self._last != (header.stream_id, header.ref_seq):
                raise MissingReferenceError(
                    f"frame {header.seq} of stream {header.stream_id} refers to frame {header.ref_seq}; "
                    f"last decoded: {self._last}; waiting for an intra frame"
                )
        reader = _Reader(packet, HEADER_BYTES, len(packet) - CRC_BYTES)
        fields: dict[str, object] = {}
        new_refs = {}
        for section, flag in zip(_SECTIONS, (FLAG_BAP, FLAG_FAP), strict=True):
            if not header.flags & flag:
                continue
            ref = None if header.intra else self._refs.get(section.kind)
            if not header.intra and ref is None:
                raise MissingReferenceError(f"predictive {section.kind.upper()} section without a reference")
            new_refs[section.kind] = self._decode_section(reader, section, ref, fields)
        if reader.pos != reader.end:
            raise PacketError("trailing_bytes", f"{reader.end - reader.pos} bytes after the last section")
        self._refs = new_refs
        self._last = (header.stream_id, header.seq)
        return FbaFrame(
            **fields,  # type: ignore[arg-type]
            timestamp_ms=header.timestamp_ms,
            seq=header.seq,
            stream_id=header.stream_id,
            intra=header.intra,
        )

    def _decode_section(
        self, reader: _Reader, section: _Section, ref: _Reference | None, fields: dict[str, object]
    ) -> _Reference:
        kind = section.kind
        head = reader.byte(f"{kind} section header")
        mode, scale, use_sparse = head & 0x3, (head >> 2) & 0x1F, bool(head & 0x80)
        if scale == 0:
            raise PacketError("bad_field", f"{kind} quantiser scale 0 (must be 1-{MAX_QUANT_SCALE})")
        if ref is not None and scale != ref.scale:
            raise PacketError("bad_field", f"{kind} quantiser scale changed in a predictive frame")
        if mode == MASK_SAME:
            if ref is None:
                raise PacketError("bad_field", f"{kind} mask mode 'same' in an intra frame")
            mask = ref.mask.copy()
        elif mode == MASK_BITMAP:
            raw = np.frombuffer(reader.take(section.bitmap_bytes, f"{kind} mask"), np.uint8)
            bits = np.unpackbits(raw, bitorder="little")
            if bits[section.n :].any():
                raise PacketError("bad_field", f"{kind} mask sets bits beyond id {section.n}")
            mask = bits[: section.n].astype(bool)
        elif mode == MASK_RUNS:
            mask = np.zeros(section.n, bool)
            end = 0
            for _ in range(reader.varint(f"{kind} run count")):
                start = end + reader.varint(f"{kind} run gap")
                end = start + reader.varint(f"{kind} run length") + 1
                if end > section.n:
                    raise PacketError("bad_field", f"{kind} mask run ends at {end} > {section.n} parameters")
                mask[start:end] = True
        else:
            raise PacketError("bad_field", f"{kind} mask mode {mode} (valid: 0 same, 1 bitmap, 2 runs)")
        k = int(mask.sum())
        if use_sparse:
            raw = np.frombuffer(reader.take((k + 7) // 8, f"{kind} sparse map"), np.uint8)
            bits = np.unpackbits(raw, bitorder="little")
            if bits[k:].any():
                raise PacketError("bad_field", f"{kind} sparse map sets bits beyond {k} parameters")
            present = bits[:k].astype(bool)
        else:
            present = np.ones(k, bool)
        code = np.zeros(k, np.int64)
        for i in np.flatnonzero(present).tolist():
            code[i] = _unzigzag(reader.varint(f"{kind} value"))
        held = ref.q.copy() if ref is not None else np.zeros(section.n, np.int64)
        held[mask] = code + (held[mask] if ref is not None else 0)
        values = np.where(mask, held * section.steps * scale, 0)
        if np.abs(values).max(initial=0) > MAX_ABS_VALUE:
            raise PacketError("bad_field", f"a decoded {kind} value exceeds |{MAX_ABS_VALUE}|")
        fields[f"{kind}_values"], fields[f"{kind}_mask"] = values, mask
        if kind == "fap":
            viseme, expression = np.zeros(4, np.int64), np.zeros(6, np.int64)
            if mask[0]:
                a, b = reader.take(2, "viseme")
                viseme[:] = (a >> 4, a & 0xF, b >> 1, b & 1)
            if mask[1]:
                a, i1, i2 = reader.take(3, "expression")
                expression[:] = (a >> 5, i1, (a >> 2) & 0x7, i2, (a >> 1) & 1, a & 1)
            fields["viseme"], fields["expression"] = viseme, expression
        return _Reference(q=held, mask=mask, scale=scale)
