"""Atomic file writing: the usual file mode under any umask, and files written bit by bit."""

from __future__ import annotations

import stat
import subprocess
import sys

import pytest

from retarget.atomic import AtomicFile

_MODES_UNDER_UMASKS = """
import os, stat, sys
from tracking.atomic import write_text_atomic
folder = sys.argv[1]
for umask in (0o077, 0o002, 0o022):
    os.umask(umask)  # after the import: the mode must follow the umask of the moment
    path = write_text_atomic(os.path.join(folder, f"{umask:o}.txt"), "x")
    print(oct(stat.S_IMODE(os.stat(path).st_mode)))
"""


def test_written_files_follow_the_umask_of_the_moment(tmp_path):
    """0666 less the current umask, as open() gives; the umask is never frozen at import."""
    result = subprocess.run(
        [sys.executable, "-c", _MODES_UNDER_UMASKS, str(tmp_path)], capture_output=True, text=True, check=True
    )
    assert result.stdout.split() == ["0o600", "0o664", "0o644"]
    assert not list(tmp_path.glob(".*"))


def test_an_atomic_file_appears_only_when_committed(tmp_path):
    target = tmp_path / "out.txt"
    with AtomicFile(target) as out:
        out.file.write("first line\n")
        assert not target.exists() and len(list(tmp_path.iterdir())) == 1  # the temporary file
        out.file.write("second line\n")
        assert out.commit() == target
    assert target.read_text() == "first line\nsecond line\n"
    reference = tmp_path / "reference"
    reference.write_text("")
    assert stat.S_IMODE(target.stat().st_mode) == stat.S_IMODE(reference.stat().st_mode)
    with pytest.raises(ValueError, match="already committed"):
        out.commit()


def test_an_atomic_file_left_without_a_commit_leaves_nothing(tmp_path):
    with pytest.raises(KeyError), AtomicFile(tmp_path / "a.txt") as out:
        out.file.write("partial")
        raise KeyError("interrupted")
    out = AtomicFile(tmp_path / "b.txt", binary=True)
    out.file.write(b"partial")
    out.discard()
    out.discard()
    assert list(tmp_path.iterdir()) == []
