"""Shared fixtures: the real data in ../shared/data (skipped with a reason when absent), and the
synthetic operator clip, rendered once per session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("RETARGET_SHARED_DATA", REPO_ROOT.parent / "shared" / "data"))
SHARED_REFERENCE = SHARED_DATA.parent / "reference" / "mpeg4"
SHARED_AVATARS = SHARED_DATA.parent / "avatars" / "dm_control"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The ../shared/data folder; the test is skipped when it is not there."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real test data not found at {SHARED_DATA} (a fresh clone has no ../shared)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def mpeg4_reference() -> Path:
    """The ../shared/reference/mpeg4 folder with the FAP/BAP tables and NOTES.md."""
    if not SHARED_REFERENCE.is_dir():
        pytest.skip(f"MPEG-4 reference tables not found at {SHARED_REFERENCE}")
    return SHARED_REFERENCE


@pytest.fixture(scope="session")
def dm_control_avatars() -> Path:
    """The ../shared/avatars/dm_control folder (dm_control's humanoids, Apache-2.0); skipped when absent."""
    for name in ("humanoid_CMU_V2020.xml", "humanoid.xml"):
        if not (SHARED_AVATARS / name).is_file():
            pytest.skip(f"dm_control's {name} not found in {SHARED_AVATARS} (a fresh clone has no ../shared)")
    return SHARED_AVATARS


@pytest.fixture(scope="session")
def synthetic_clip(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201 - a SyntheticClip
    """The synthetic operator clip and its ground truth (``render_synthetic_operator``'s defaults),
    rendered once for every test that uses it (it takes ~10 s)."""
    from retarget.synthetic import render_synthetic_operator

    return render_synthetic_operator(tmp_path_factory.mktemp("synthetic_operator"))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Every test that uses the synthetic clip runs on one test worker (``make test`` passes
    ``--dist loadgroup`` to pytest-xdist), so that the clip and the runs made from it are rendered
    once per session instead of once per worker."""
    for item in items:
        if "synthetic_clip" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("synthetic_clip"))
