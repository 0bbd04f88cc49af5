"""Blender's BVH import, run headless on a file: the bones and their world positions it reads back.

``scripts/check_bvh_blender.py`` (run inside Blender) imports the file with Blender's own importer
and dumps the armature; the tests compare that dump with their own forward kinematics.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest

BLENDER_SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "check_bvh_blender.py"

needs_blender = pytest.mark.skipif(
    shutil.which("blender") is None, reason="blender is not on PATH (apt-get install blender)"
)


def blender_import(path: Path, out: Path, frames: list[int], *, scale: float = 0.01) -> dict[str, Any]:
    """Import ``path`` in ``blender -b`` and return the dump written to ``out`` (bones, fps, frames).

    Fails the test with Blender's output when it exits non-zero or writes nothing.
    """
    cmd = ["blender", "-b", "--factory-startup", "--python-exit-code", "1", "--python", str(BLENDER_SCRIPT)]
    cmd += ["--", str(path), str(out), "--scale", str(scale), "--frames", *map(str, frames)]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0 and out.is_file(), result.stdout[-3000:] + result.stderr[-3000:]
    return json.loads(out.read_text())
