"""The browser client's own checks: ESLint and its Node unit tests (``web/``), run from pytest so
``make test`` runs them. Skipped with a reason where npm or ``web/node_modules`` is missing."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

WEB = Path(__file__).resolve().parents[1] / "web"
NPM = shutil.which("npm")
NPX = shutil.which("npx")
pytestmark = pytest.mark.skipif(
    NPM is None or NPX is None or not (WEB / "node_modules").is_dir(),
    reason="npm or web/node_modules missing (install Node.js >= 20 with npm, then `make web`)",
)


def _run(*command: str, stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        command, cwd=WEB, input=stdin, capture_output=True, text=True, timeout=300, check=False
    )


def test_the_javascript_is_lint_clean() -> None:
    result = _run(NPM, "run", "--silent", "lint")  # type: ignore[arg-type]
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_linter_refuses_html_from_strings_and_eval() -> None:
    bad = "export function show(el, text) { el.innerHTML = text; eval(text); }\n"
    result = _run(NPX, "eslint", "--stdin", "--stdin-filename", "src/bad.js", stdin=bad)  # type: ignore[arg-type]
    assert result.returncode == 1, result.stdout + result.stderr
    assert "innerHTML" in result.stdout and "no-eval" in result.stdout


def test_the_node_unit_tests_pass() -> None:
    result = _run(NPM, "test", "--silent")  # type: ignore[arg-type]
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    assert "# fail 0" in result.stdout and "# pass " in result.stdout
