"""The wheel carries everything the installed package needs (model, gestures, tables)."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    result = subprocess.run(
        [sys.executable, "-m", "hatchling", "build", "-t", "wheel", "-d", str(out)],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    (path,) = out.glob("retarget-*.whl")
    return path


def test_wheel_contains_both_packages_and_the_data(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for required in (
        "retarget/avatar_model/avatar.xml",
        "retarget/avatar_model/avatar.toml",
        "retarget/gestures/greeting.bap",
        "retarget/fba/data/baps.csv",
        "retarget/fba/data/faps.csv",
        "retarget/cli.py",
        "tracking/__init__.py",
    ):
        assert required in names, required


def test_installed_wheel_finds_its_model(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "--quiet",
            "--target",
            str(target),
            str(wheel),
        ],
        check=True,
        timeout=300,
    )
    code = (
        "import retarget.resources as r, retarget.avatar as a;"
        "d = r.avatar_model_dir(); assert 'site' in str(d), d;"
        "print(len(a.load_avatar().joints))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env={"PYTHONPATH": str(target), "MUJOCO_GL": "egl", "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert int(result.stdout.strip()) == 47
