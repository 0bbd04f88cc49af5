"""Running the command line in tests: ``cli.main`` in this process (as fast as a library call), or
``python -m retarget`` as a user runs it; and the one-line error check."""

from __future__ import annotations

import contextlib
import io
import os
import re
import subprocess
import sys

from retarget import cli

ENV = {**os.environ, "MUJOCO_GL": "egl"}


def run_cli(*args: str) -> subprocess.CompletedProcess:
    """``retarget ARGS`` in this process: its exit code, stdout and stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(list(args))
        except SystemExit as exit_:  # argparse's errors and --help
            code = exit_.code if isinstance(exit_.code, int) else 1
    return subprocess.CompletedProcess(list(args), code, out.getvalue(), err.getvalue())


def run_process(*args: str, timeout_s: float = 300) -> subprocess.CompletedProcess:
    """``python -m retarget ARGS`` as a user runs it."""
    return subprocess.run(
        [sys.executable, "-m", "retarget", *args],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=timeout_s,
        check=False,
    )


def cli_error(*args: str, pattern: str = "") -> str:
    """``retarget ARGS`` in this process must exit 1 with one error line (matching ``pattern``);
    returns that line."""
    result = run_cli(*args)
    assert result.returncode == 1, (result.returncode, result.stderr)
    assert_one_line_error(result, pattern)
    return result.stderr.strip()


def assert_one_line_error(result: subprocess.CompletedProcess, pattern: str) -> None:
    """A non-zero exit, no traceback, and one ``retarget ...: error: ...`` line matching ``pattern``."""
    assert result.returncode != 0
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("retarget") and ": error: " in lines[0], lines[0]
    assert re.search(pattern, lines[0]), lines[0]
