"""The readers under a seeded mutation fuzzer (scripts/fuzz_readers.py): .bap, .fap, BVH (the oracle
and the package's --bvh-skeleton reader) and WAV.

Each mutant of the real files in ../shared/data (and of the project's own gestures) must be read
or refused with the project's own error, each within a time bound. The suite runs a seeded share
of the cases on seeds cut to a few frames (quick to read); ``scripts/fuzz_readers.py --cases
20000`` runs the whole files.
"""

from __future__ import annotations

import importlib.util
import os
import re
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SEED = int(os.environ.get("RETARGET_FUZZ_SEED", "13"))
CASES = {"bap": 1_500, "fap": 1_500, "bvh": 1_000, "wav": 500, "bvh-skeleton": 500}
"""Cases per reader in the suite (scaled by RETARGET_FUZZ_SCALE, e.g. 10 for a long run)."""
SCALE = float(os.environ.get("RETARGET_FUZZ_SCALE", "1"))
CASE_TIME_LIMIT_S = 5.0  # [s] per case; a slower case is interrupted and fails the test
COVERAGE_CASES = 600  # mutants inspected for the kinds of input that broke the readers

pytestmark = pytest.mark.shared


def load_fuzzer():
    if "fuzz_readers" not in sys.modules:
        spec = importlib.util.spec_from_file_location("fuzz_readers", REPO / "scripts" / "fuzz_readers.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules["fuzz_readers"] = module
        spec.loader.exec_module(module)
    return sys.modules["fuzz_readers"]


@pytest.mark.parametrize("reader", sorted(CASES))
def test_every_mutant_is_read_or_refused_with_the_projects_error(shared_data, reader):
    fuzz = load_fuzzer()
    summary = fuzz.fuzz(
        reader,
        round(CASES[reader] * SCALE),
        seed=SEED,
        data_dir=shared_data,
        time_limit_s=CASE_TIME_LIMIT_S,
        measure_memory=False,
        trim=True,
    )
    assert not summary.others(), fuzz.table([summary])
    assert summary.slowest.seconds < CASE_TIME_LIMIT_S
    assert summary.count("accepted") > 0 and summary.count("project") > 0  # both outcomes exercised


def _mutants(fuzz, reader, shared_data, tmp_path, n):
    corpus = fuzz.seeds(fuzz.READERS[reader], shared_data, tmp_path, trim=True)
    return [fuzz.mutant(SEED, reader, case, corpus)[1] for case in range(n)]


@pytest.mark.parametrize("reader", ["bap", "bvh", "fap", "bvh-skeleton"])
def test_the_mutants_hold_the_inputs_that_broke_the_readers(shared_data, tmp_path, reader):
    """Issue 13's findings: numbers past int64, 1e400, 4,301+ digits, 30,000-space runs, unicode digits."""
    fuzz = load_fuzzer()
    mutants = _mutants(fuzz, reader, shared_data, tmp_path, COVERAGE_CASES)
    found = {
        "beyond int64": any(b"9223372036854775808" in m for m in mutants),
        "1e400": any(b"1e400" in m for m in mutants),
        "4,301 digits": any(re.search(rb"[0-9]{4301}", m) for m in mutants),
        "30,000 spaces": any(b" " * 30_000 in m for m in mutants),
        "unicode digit": any("²".encode() in m or "٣".encode() in m for m in mutants),
        "one line": any(m.count(b"\n") <= 1 and len(m) > 1_000 for m in mutants),
    }
    if reader in ("bvh", "bvh-skeleton"):
        found["1,200 nested JOINTs"] = any(m.count(b"JOINT j") >= 1_200 for m in mutants)
        found["Frames: 100000000000"] = any(b"Frames: 100000000000\n" in m for m in mutants)
    assert all(found.values()), (
        f"missing from {COVERAGE_CASES} mutants: {[k for k, v in found.items() if not v]}"
    )


def test_a_case_is_a_function_of_seed_reader_and_number(shared_data, tmp_path):
    fuzz = load_fuzzer()
    corpus = fuzz.seeds(fuzz.READERS["bap"], shared_data, tmp_path, trim=True)
    assert fuzz.mutant(5, "bap", 17, corpus) == fuzz.mutant(5, "bap", 17, corpus)
    assert fuzz.mutant(5, "bap", 17, corpus) != fuzz.mutant(6, "bap", 17, corpus)
    names = {name for name, _ in corpus}
    assert {"greeting.bap", "1.bap", "welcome.bap"} <= names  # the gestures and the real files


def test_the_script_prints_its_table(shared_data, capsys):
    fuzz = load_fuzzer()
    assert fuzz.main(["--cases", "30", "--trim", "--seed", "3", "--data", str(shared_data)]) == 0
    out = capsys.readouterr().out
    for reader in ("bap", "fap", "bvh", "wav", "bvh-skeleton"):
        row = re.search(rf"^{reader} +30 +(\d+) +(\d+) +0 +[\d.]+ +[\d.]+$", out, re.MULTILINE)
        assert row, out
        assert int(row[1]) + int(row[2]) == 30
