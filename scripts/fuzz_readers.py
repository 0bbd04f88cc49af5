"""A seeded mutation fuzzer for the file readers: ``.bap``, ``.fap`` (``retarget inspect``), BVH, WAV.

BVH has two readers: the tests' oracle (``bvh``) and the package's, which reads a user's
``--bvh-skeleton FILE.bvh`` at run time (``bvh-skeleton``: :func:`read_target_skeleton`, which also
recognises the joint names and poses the reference skeleton).

Seeds are the real files in ``../shared/data`` (``fba/**/*.bap``, ``fba/**/*.fap``, ``bvh/*.bvh``,
the speech WAVs), the project's own gesture files (``src/retarget/gestures``) and, for BVH, a file
the project's writer makes from a gesture. Each case takes one seed and stacks 1-3 mutations: bit flips, byte
insertions and deletions, duplicated, deleted, swapped or truncated lines, numbers beyond int64
(``1e400``, 400- and 5,000-digit integers, ``nan``), long whitespace runs (up to 100,000
characters, aimed at the header line), a file joined into one line, unicode digits (``²``,
``٣``, ``３``), deep JOINT nesting (up to 20,000 levels), huge frame counts, a splice of two seeds.
A case is fully determined by (seed, reader, case number): ``--replay bap:1234`` writes it out.

Per case the reader must return or raise the project's own error (:class:`RetargetError`);
anything else, a case slower than the time limit (it is interrupted) or one over the memory limit
(the address space is capped at its size before the case plus the limit, so a big allocation
fails), counts as "other". Memory is measured per case as the rise of the process' peak resident
set (``VmHWM``, reset before each case through ``/proc/self/clear_refs``; Linux): what the case
touched, Python, numpy and C alike, at no cost to its time (``tracemalloc`` made BVH cases 5x
slower); heap that earlier cases freed but the allocator kept is reused uncounted.

Usage::

    python scripts/fuzz_readers.py --cases 20000 --seed 1 [--readers bap fap bvh wav bvh-skeleton] \\
        [--time-limit 5]

Prints one row per reader: cases, accepted (read without error), project errors, other
exceptions, slowest case [ms], peak memory of one case [MiB]; then each kind of other exception
with a case to replay. Exit status 1 when a reader had any other exception.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import re
import resource
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO.parent / "shared" / "data"
GESTURES = REPO / "src" / "retarget" / "gestures"
sys.path.insert(0, str(REPO / "tests"))  # the BVH reader is a test oracle (tests/bvh_oracle.py)

from bvh_oracle import read_bvh  # noqa: E402

from retarget.behaviours.audio import read_wav  # noqa: E402
from retarget.exceptions import RetargetError  # noqa: E402
from retarget.export.bvh_target import read_target_skeleton  # noqa: E402
from retarget.fba import describe  # noqa: E402

MAX_MUTANT_BYTES = 4 << 20
"""Mutants are kept below this size [bytes] (a duplicated line is repeated fewer times)."""
TIME_LIMIT_S = 5.0
"""A case slower than this is interrupted and counted as other [s]."""
MEMORY_LIMIT_BYTES = 1 << 30
"""A case's allocations above this fail: the address space is capped at this much above start [bytes]."""
TRIM_FRAMES = 12
"""Frames kept per seed in the quick (``trim=True``) corpus of the test suite."""

HUGE_NUMBERS = (
    "9223372036854775808",  # int64 max + 1
    "-9223372036854775809",
    "99999999999999999999",
    "1" * 400,
    "7" * 4301,  # past Python's int-string limit (4,300 digits)
    "1" * 5000 + "x",
    "1e400",
    "-1e400",
    "1e-400",
    "nan",
    "inf",
    "-inf",
    "1e18",
    "2147483648",
    "0x10",
    "1_000",
    "1.5e308",
    "9" * 30 + ".5",
)
UNICODE_DIGITS = ("²", "³", "¹", "٣", "３", "߂", "𝟗", "½", "Ⅻ", "〇")
INTERESTING_BYTES = b"\x00\xff\x7f\t\n\r -+.eE#{}:0123456789"
WHITESPACE_RUNS = (1_000, 30_000, 100_000)
NESTING_DEPTHS = (50, 1_200, 5_000, 20_000)
QUICK_NESTING_DEPTHS = (50, 1_200, 2_000)
"""The depths of the quick (``trim=True``) run: past Python's recursion limit (1,000), and fast."""
HUGE_COUNTS = ("1000000000", "100000000000", "9" * 18, "9" * 19, "1" * 30, "1" * 400, "9" * 5000)


# -- mutations ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Context:
    """What a mutation may need besides the bytes: the reader, a second seed, the nesting depths."""

    kind: str
    other: bytes
    depths: tuple[int, ...] = NESTING_DEPTHS


def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


_NUMBER = re.compile(rb"[-+.eE]*[0-9][-+.eE0-9]*")


def _numeric_spans(data: bytes) -> list[tuple[int, int]]:
    """(start, stop) of the maximal runs of ``[0-9.+-eE]`` that hold a digit (numbers, roughly)."""
    return [m.span() for m in _NUMBER.finditer(data)]


def _header_position(rng: np.random.Generator, data: bytes) -> int:
    """A position in the first line that is not a comment (the FBA header, or BVH's HIERARCHY)."""
    offset = 0
    for line in _lines(data):
        if line.strip() and not line.lstrip().startswith(b"#"):
            return offset + int(rng.integers(0, len(line) + 1))
        offset += len(line) + 1
    return int(rng.integers(0, len(data) + 1))


def flip_bits(rng: np.random.Generator, data: bytes, ctx: Context) -> bytes:
    out = bytearray(data)
    for _ in range(int(rng.integers(1, 9))):
        if out:
            out[int(rng.integers(0, len(out)))] ^= 1 << int(rng.integers(0, 8))
    return bytes(out)


def set_bytes(rng: np.random.Generator, data: bytes, ctx: Context) -> bytes:
    out = bytearray(data)
    for _ in range(int(rng.integers(1, 9))):
        if out:
            out[int(rng.integers(0, len(out)))] = INTERESTING_BYTES[
                int(rng.integers(0, len(INTERESTING_BYTES)))
            ]
    return bytes(out)


def insert_bytes(rng: np.random.Generator, data: bytes, ctx: Context) -> bytes:
    n = int(rng.integers(1, 17))
    if rng.random() < 0.5:
        piece = bytes(rng.integers(0, 256, n, dtype=np.uint8))
    else:
        piece = bytes(INTERESTING_BYTES[int(i)] for i in rng.integers(0, len(INTERESTING_BYTES), n))
    at = int(rng.integers(0, len(data) + 1))
    return data[:at] + piece + data[at:]


def delete_bytes(rng: np.random.Generator, data: bytes, ctx: Context) -> bytes:
    if not data:
        return data
    n = int(rng.integers(1, 65)) if rng.random() < 0.8 else int(rng.integers(1, max(2, len(data) // 10)))
    at = int(rng.integers(0, len(data)))
    return data[:at] + data[at + n :]


def duplicate_lines(rng: np.random.Generator, data: bytes, ctx: Context) -> bytes:
    lines = _lines(data)
    i = int(rng.integers(0, len(lines)))
    times = int(rng.choice([1, 2, 3, 10, 200, 5000]))
    times = max(1, min(times, (MAX_MUTANT_BYTES - len(data)) // (len(lines[i]) + 1)))
    return b"\n".join(lines[: i + 1] + [lines[i]] * times + lines[i + 1 :])


def delete_lines(rng: np.random.Generator, data: bytes, ctx: Context) -> bytes:
    lines = _lines(data)
    i = int(rng.integers(0, len(lines)))
    n = int(rng.choice([1, 1, 2, 5, 50]))
    return b"\n".join(lines[:i] + lines[i + n :])


def swap_lines(rng: np.random.Generator, data: bytes, ctx: Context) -> bytes:
    lines = _lines(data)
    i, j = (int(v) for v in rng.integers(0, len(lines), 2))
    lines[i], lines[j] = lines[j], lines[i]
    return b"\n".join(lines)


def truncate(rng: np.random.Generator, data: bytes, ctx: Context) -> bytes:
    at = int(rng.integers(0, len(data) + 1))
    if rng.random() < 0.5:  # at a line end
        at = data.rfind(b"\n", 0, at) + 1
    return data[:at]


def huge_number(rng: np.random.Generator, data: bytes, ctx: Context) -> bytes:
    spans = _numeric_spans(data)
    if not spans:
        return data
    start, stop = spans[int(rng.integers(0, len(spans)))]
    number = HUGE_NUMBERS[int(rng.integers(0, len(HUGE_NUMBERS)))]
    return data[:start] + number.encode() + data[stop:]


def whitespace_run(rng: np.random.Generator, data: bytes, ctx: Context) -> bytes:
    n = int(rng.choice(WHITESPACE_RUNS))
    run = (b" " if rng.random() < 0.7 else b"\t") * n
    at = _header_position(rng, data) if rng.random() < 0.6 else int(rng.integers(0, len(data) + 1))
    return data[:at] + run + data[at:]


def join_lines(rng: np.random.Generator, data: bytes, ctx: Context) -> bytes:
    if rng.random() < 0.5:
        return data.replace(b"\r", b"").replace(b"\n", b" ")
    start = int(rng.integers(0, len(data) + 1))
    stop = min(len(data), start + int(rng.integers(1, 20_000)))
    return data[:start] + data[start:stop].replace(b"\n", b" ") + data[stop:]


def unicode_digit(rng: np.random.Generator, data: bytes, ctx: Context) -> bytes:
    spans = _numeric_spans(data)
    if not spans:
        return data
    start, stop = spans[int(rng.integers(0, len(spans)))]
    digits = [i for i in range(start, stop) if data[i : i + 1].isdigit()]
    at = digits[int(rng.integers(0, len(digits)))]
    digit = UNICODE_DIGITS[int(rng.integers(0, len(UNICODE_DIGITS)))].encode()
    return data[:at] + digit + data[at + 1 :]


def huge_count(rng: np.random.Generator, data: bytes, ctx: Context) -> bytes:
    """The frame count: BVH's ``Frames:`` line, or the last token of the FBA header."""
    count = HUGE_COUNTS[int(rng.integers(0, len(HUGE_COUNTS)))].encode()
    lines = _lines(data)
    for i, line in enumerate(lines):
        tokens = line.split()
        if ctx.kind == "bvh" and tokens[:1] == [b"Frames:"]:
            lines[i] = b"Frames: " + count
            return b"\n".join(lines)
        if ctx.kind != "bvh" and tokens and not tokens[0].startswith(b"#"):
            lines[i] = b" ".join(tokens[:-1] + [count])
            return b"\n".join(lines)
    return data


def deep_nesting(rng: np.random.Generator, data: bytes, ctx: Context) -> bytes:
    """BVH: a chain of nested JOINTs after the ROOT's CHANNELS (0 channels keeps the frames valid)."""
    if ctx.kind != "bvh":
        return duplicate_lines(rng, data, ctx)
    lines = _lines(data)
    at = next((i + 1 for i, line in enumerate(lines) if line.strip().upper().startswith(b"CHANNELS")), None)
    if at is None:
        return data
    depth = int(rng.choice(ctx.depths))
    channels = b"CHANNELS 0" if rng.random() < 0.7 else b"CHANNELS 3 Zrotation Xrotation Yrotation"
    opening = [b"JOINT j%d\n{\nOFFSET 0 1 0\n%s" % (k, channels) for k in range(depth)]
    closing = [b"End Site\n{\nOFFSET 0 1 0\n}"] + [b"}"] * depth
    return b"\n".join(lines[:at] + opening + closing + lines[at:])


def splice(rng: np.random.Generator, data: bytes, ctx: Context) -> bytes:
    other = ctx.other
    return data[: int(rng.integers(0, len(data) + 1))] + other[int(rng.integers(0, len(other) + 1)) :]


MUTATIONS: tuple[Callable[[np.random.Generator, bytes, Context], bytes], ...] = (
    flip_bits,
    set_bytes,
    insert_bytes,
    delete_bytes,
    duplicate_lines,
    delete_lines,
    swap_lines,
    truncate,
    huge_number,
    whitespace_run,
    join_lines,
    unicode_digit,
    huge_count,
    deep_nesting,
    splice,
)


# -- readers and seeds -------------------------------------------------------------------------


def _read_fba(path: Path) -> object:
    return describe(path)  # what `retarget inspect FILE` prints: reads the file, then reports


@dataclass(frozen=True)
class Reader:
    """A reader under test: its name, how to call it, where its seed files are, and their format."""

    name: str
    read: Callable[[Path], object]
    patterns: tuple[str, ...]
    kind: str  # "bap", "fap", "bvh" or "wav": what the mutations and the trimming know of the bytes


READERS = {
    "bap": Reader("bap", _read_fba, ("fba/**/*.bap",), "bap"),
    "fap": Reader("fap", _read_fba, ("fba/**/*.fap",), "fap"),
    "bvh": Reader("bvh", read_bvh, ("bvh/*.bvh",), "bvh"),
    "wav": Reader("wav", read_wav, ("speech/*.wav", "fba/xface/*.wav"), "wav"),
    # last: a case's random stream depends on its reader's place here
    "bvh-skeleton": Reader("bvh-skeleton", read_target_skeleton, ("bvh/*.bvh",), "bvh"),
}


def _trim(data: bytes, kind: str, frames: int) -> bytes:
    """The seed with only its first ``frames`` frames (and the count fixed): quick to read."""
    if kind == "wav":
        return data  # binary, and quick to read whole
    lines = data.split(b"\n")
    if kind == "bvh":
        motion = next((i for i, line in enumerate(lines) if line.strip() == b"MOTION"), None)
        if motion is None:
            return data
        kept = lines[: motion + 1] + [b"Frames: %d" % frames] + lines[motion + 2 : motion + 3 + frames]
        return b"\n".join(kept) + b"\n"
    body = [i for i, line in enumerate(lines) if line.strip() and not line.lstrip().startswith(b"#")]
    if len(body) < 1 + 2 * frames:
        return data
    header = body[0]
    tokens = lines[header].split()
    lines[header] = b" ".join(tokens[:-1] + [b"%d" % frames])
    return b"\n".join(lines[: body[2 * frames] + 1]) + b"\n"


def _project_bvh(folder: Path) -> Path:
    """A BVH the project's writer makes from the shipped greeting gesture."""
    from retarget.avatar import load_avatar
    from retarget.behaviours.gestures import load_gesture
    from retarget.export import write_bvh

    avatar = load_avatar()
    gesture = load_gesture("greeting", avatar=avatar)
    return write_bvh(avatar, gesture.poses, folder / "greeting.bvh", fps=gesture.fps)


def seeds(reader: Reader, data_dir: Path, work: Path, *, trim: bool = False) -> list[tuple[str, bytes]]:
    """(name, bytes) of the reader's seed files, sorted by name."""
    paths = sorted({p for pattern in reader.patterns for p in data_dir.glob(pattern) if p.is_file()})
    if reader.kind in ("bap", "fap"):
        paths += sorted(GESTURES.glob(f"*.{reader.kind}"))
    elif reader.kind == "bvh":
        paths.append(_project_bvh(work))
    out = []
    for path in paths:
        data = path.read_bytes()
        out.append((path.name, _trim(data, reader.kind, TRIM_FRAMES) if trim else data))
    return out


def mutant(
    seed: int,
    reader_name: str,
    case: int,
    corpus: list[tuple[str, bytes]],
    *,
    depths: tuple[int, ...] = NESTING_DEPTHS,
) -> tuple[str, bytes, list[str]]:
    """Case ``case``: (seed file name, mutated bytes, mutations applied), a function of its arguments.

    ``depths`` are the JOINT nesting depths to draw from.
    """
    rng = np.random.default_rng([seed, list(READERS).index(reader_name), case])
    name, data = corpus[int(rng.integers(0, len(corpus)))]
    ctx = Context(READERS[reader_name].kind, corpus[int(rng.integers(0, len(corpus)))][1], depths)
    applied = []
    for _ in range(int(rng.choice([1, 1, 1, 2, 3]))):
        mutation = MUTATIONS[int(rng.integers(0, len(MUTATIONS)))]
        data = mutation(rng, data, ctx)[:MAX_MUTANT_BYTES]
        applied.append(mutation.__name__)
    return name, data, applied


# -- running -----------------------------------------------------------------------------------


PEAK_RSS_RESETTABLE = Path("/proc/self/clear_refs").exists()


def _status_bytes(field: str) -> int:
    """A ``kB`` field of ``/proc/self/status`` (``VmRSS``, ``VmHWM``) [bytes]."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith(field + ":"):
                return int(line.split()[1]) * 1024
    raise KeyError(field)


def reset_peak_rss() -> int:
    """Set the peak resident set (``VmHWM``) to the current one; returns that [bytes]."""
    with open("/proc/self/clear_refs", "w") as clear_refs:
        clear_refs.write("5")
    return _status_bytes("VmRSS")


class CaseTimeout(BaseException):
    """Raised in a case that runs past the time limit (a BaseException: no reader catches it)."""


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Interrupt the block with :class:`CaseTimeout` after ``seconds`` (main thread, POSIX)."""

    def expire(signum: int, frame: object) -> None:
        raise CaseTimeout(f"over {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


@dataclass
class Outcome:
    """One case: what happened, how long it took [s] and its peak resident-set rise [bytes]."""

    case: int
    seed_file: str
    mutations: list[str]
    kind: str  # "accepted", "project", "other"
    error: str
    seconds: float
    peak_bytes: int


@dataclass
class Summary:
    """The outcomes of one reader."""

    reader: str
    outcomes: list[Outcome] = field(default_factory=list)

    def count(self, kind: str) -> int:
        return sum(o.kind == kind for o in self.outcomes)

    @property
    def slowest(self) -> Outcome:
        return max(self.outcomes, key=lambda o: o.seconds)

    @property
    def peak(self) -> Outcome:
        return max(self.outcomes, key=lambda o: o.peak_bytes)

    def others(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.kind == "other"]


def run_case(
    reader: Reader,
    path: Path,
    *,
    time_limit_s: float,
    measure_memory: bool,
    memory_limit_bytes: int | None = None,
) -> tuple[str, str, float, int]:
    """Read ``path``: (kind, error text, seconds, peak resident-set rise [bytes]).

    ``memory_limit_bytes`` caps the address space at its size before the case plus this much.
    """
    if measure_memory:
        base = reset_peak_rss()
    start = time.perf_counter()
    try:
        cap = memory_cap(memory_limit_bytes) if memory_limit_bytes else contextlib.nullcontext()
        with cap, time_limit(time_limit_s):
            reader.read(path)
        kind, error = "accepted", ""
    except RetargetError as err:
        kind, error = "project", f"{type(err).__name__}: {err}"
    except (Exception, CaseTimeout, RecursionError, MemoryError) as err:  # noqa: BLE001 - what we count
        kind, error = "other", f"{type(err).__name__}: {err}"
    seconds = time.perf_counter() - start
    peak = max(0, _status_bytes("VmHWM") - base) if measure_memory else 0
    return kind, error, seconds, peak


def fuzz(
    reader_name: str,
    cases: int,
    *,
    seed: int,
    data_dir: Path = DEFAULT_DATA,
    time_limit_s: float = TIME_LIMIT_S,
    measure_memory: bool = True,
    trim: bool = False,
    first_case: int = 0,
    memory_limit_bytes: int | None = None,
) -> Summary:
    """Run ``cases`` mutants of the reader's seeds; every case is recorded.

    ``memory_limit_bytes``: each case's address space may grow by this much (None: no cap).
    """
    reader = READERS[reader_name]
    summary = Summary(reader_name)
    memory_disk = Path("/dev/shm")  # the case files need no disk
    with tempfile.TemporaryDirectory(
        prefix=f"fuzz_{reader_name}_", dir=memory_disk if memory_disk.is_dir() else None
    ) as tmp:
        work = Path(tmp)
        corpus = seeds(reader, data_dir, work, trim=trim)
        measure_memory = measure_memory and PEAK_RSS_RESETTABLE
        logging.disable(logging.WARNING)  # the readers log quirks (frame counts) for every case
        try:
            for case in range(first_case, first_case + cases):
                name, data, applied = mutant(
                    seed, reader_name, case, corpus, depths=QUICK_NESTING_DEPTHS if trim else NESTING_DEPTHS
                )
                path = work / f"case{Path(name).suffix}"
                path.write_bytes(data)
                kind, error, seconds, peak = run_case(
                    reader,
                    path,
                    time_limit_s=time_limit_s,
                    measure_memory=measure_memory,
                    memory_limit_bytes=memory_limit_bytes,
                )
                summary.outcomes.append(Outcome(case, name, applied, kind, error, seconds, peak))
        finally:
            logging.disable(logging.NOTSET)
    return summary


@contextlib.contextmanager
def memory_cap(limit_bytes: int) -> Iterator[None]:
    """Cap this process' address space at its current size + ``limit_bytes`` (Linux), then restore it."""
    with open("/proc/self/statm") as statm:
        size = int(statm.read().split()[0]) * resource.getpagesize()
    previous = resource.getrlimit(resource.RLIMIT_AS)
    wanted = size + limit_bytes
    if previous[1] == resource.RLIM_INFINITY or wanted <= previous[1]:
        resource.setrlimit(resource.RLIMIT_AS, (wanted, previous[1]))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, previous)


def _recipe(outcome: Outcome) -> str:
    return f"{outcome.case}, {outcome.seed_file}, {'+'.join(outcome.mutations)}"


def table(summaries: list[Summary]) -> str:
    """The results as a text table, then the other exceptions by kind with a case to replay."""
    rows = [
        f"{'reader':<12} {'cases':>7} {'accepted':>9} {'project errors':>15} {'other exceptions':>17} "
        f"{'slowest case [ms]':>18} {'peak memory [MiB]':>18}"
    ]
    for s in summaries:
        rows.append(
            f"{s.reader:<12} {len(s.outcomes):>7} {s.count('accepted'):>9} {s.count('project'):>15} "
            f"{s.count('other'):>17} {1e3 * s.slowest.seconds:>18.1f} {s.peak.peak_bytes / 2**20:>18.1f}"
        )
    for s in summaries:
        rows.append(f"{s.reader}: slowest case {_recipe(s.slowest)} ({s.slowest.kind})")
        rows.append(f"{s.reader}: largest case {_recipe(s.peak)} ({s.peak.kind})")
        by_kind: dict[str, list[Outcome]] = {}
        for o in s.others():
            # The kind of error: its type and message, without the case file's path.
            by_kind.setdefault(o.error.replace(str(Path(tempfile.gettempdir())), "")[:100], []).append(o)
        for kind, outcomes in sorted(by_kind.items(), key=lambda item: -len(item[1])):
            rows.append(f"  {len(outcomes):>6} x {kind}")
            rows.append(f"           e.g. --replay {s.reader}:{_recipe(outcomes[0])}")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases", type=int, default=20_000, help="mutants per reader [default: 20000]")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--readers", nargs="+", choices=list(READERS), default=list(READERS))
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the shared data folder")
    parser.add_argument("--time-limit", type=float, default=TIME_LIMIT_S, help="per case [s]")
    parser.add_argument("--memory-limit-mib", type=float, default=MEMORY_LIMIT_BYTES / 2**20)
    parser.add_argument("--no-memory", action="store_true", help="no memory column")
    parser.add_argument(
        "--trim", action="store_true", help=f"seeds cut to {TRIM_FRAMES} frames (the test's corpus)"
    )
    parser.add_argument(
        "--replay", metavar="READER:CASE", help="write case CASE to the current folder and read it"
    )
    args = parser.parse_args(argv)
    if not args.data.is_dir():
        print(f"fuzz_readers: no shared data at {args.data}", file=sys.stderr)
        return 2
    if args.replay:
        reader_name, case = args.replay.split(":")
        with tempfile.TemporaryDirectory() as tmp:
            corpus = seeds(READERS[reader_name], args.data, Path(tmp), trim=args.trim)
            depths = QUICK_NESTING_DEPTHS if args.trim else NESTING_DEPTHS
            name, data, applied = mutant(args.seed, reader_name, int(case), corpus, depths=depths)
        path = Path(f"fuzz_{reader_name}_{case}{Path(name).suffix}")
        path.write_bytes(data)
        print(f"{path}: {len(data)} bytes from {name} by {'+'.join(applied)}")
        print(run_case(READERS[reader_name], path, time_limit_s=args.time_limit, measure_memory=False))
        return 0
    summaries = []
    for name in args.readers:
        start = time.perf_counter()
        summaries.append(
            fuzz(
                name,
                args.cases,
                seed=args.seed,
                data_dir=args.data,
                time_limit_s=args.time_limit,
                measure_memory=not args.no_memory,
                trim=args.trim,
                memory_limit_bytes=int(args.memory_limit_mib * 2**20),
            )
        )
        elapsed = time.perf_counter() - start
        print(f"{name}: {args.cases} cases in {elapsed:.0f} s", file=sys.stderr, flush=True)
    print(f"seed {args.seed}, time limit {args.time_limit:g} s, memory limit {args.memory_limit_mib:g} MiB")
    print(table(summaries))
    return 1 if any(s.count("other") for s in summaries) else 0


if __name__ == "__main__":
    sys.exit(main())
