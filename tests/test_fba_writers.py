"""The .bap/.fap writers frame by frame: the same bytes as the whole-file writers, nothing under
the name (nor any temporary name) until closed, nothing at all when discarded."""

from __future__ import annotations

import numpy as np
import pytest

from retarget.exceptions import FbaError
from retarget.fba import BapWriter, FapWriter, read_bap, read_fap, write_bap, write_fap
from retarget.fba.tables import NUM_BAPS


@pytest.fixture(scope="module")
def recorded(shared_data):
    """A real BAP file (comprendpas, 186 flags) and a real FAP file (Xface's joy)."""
    return read_bap(shared_data / "video/comprendpas.bap"), read_fap(shared_data / "fba/xface/joy.fap")


def test_frame_by_frame_gives_the_bytes_of_the_whole_file_writers(recorded, tmp_path):
    bap, fap = recorded
    for version in ("3.1", "3.2"):
        whole = write_bap(bap, tmp_path / f"whole_{version}.bap", version=version)
        with BapWriter(tmp_path / f"frames_{version}.bap", name=bap.name, fps=bap.fps, version=version) as w:
            for number, mask, values in zip(bap.frame_numbers, bap.mask, bap.values, strict=True):
                w.write(values, mask, number=int(number))
        assert w.path.read_bytes() == whole.read_bytes()
    whole = write_fap(fap, tmp_path / "whole.fap")
    with FapWriter(tmp_path / "frames.fap", name=fap.name, fps=fap.fps) as writer:
        for k in range(fap.n_frames):
            writer.write(
                fap.values[k],
                fap.mask[k],
                viseme=fap.viseme[k],
                expression=fap.expression[k],
                number=int(fap.frame_numbers[k]),
            )
    assert writer.path.read_bytes() == whole.read_bytes()


def test_visemes_and_expressions_are_written_as_fap_1_and_2(tmp_path):
    mask = np.zeros(68, bool)
    mask[[0, 1, 2]] = True
    with FapWriter(tmp_path / "v.fap", name="v", fps=25.0) as writer:
        for k in range(3):
            writer.write(np.full(68, 7 * k), mask, viseme=[k, 2, 30, 0], expression=[1, 40 + k, 0, 0, 0, 1])
    fap = read_fap(writer.path)
    assert fap.viseme.tolist() == [[k, 2, 30, 0] for k in range(3)]
    assert fap.expression[:, 1].tolist() == [40, 41, 42] and fap.values[:, 2].tolist() == [0, 7, 14]


def test_nothing_shows_in_the_folder_until_the_file_is_closed(tmp_path):
    writer = BapWriter(tmp_path / "live.bap", name="live", fps=25.0)
    mask = np.zeros(NUM_BAPS, bool)
    mask[[47, 48, 49]] = True
    for k in range(50):
        writer.write(np.full(NUM_BAPS, k), mask)
        assert list(tmp_path.iterdir()) == []  # the frames go to an unnamed temporary file
    assert writer.close() == tmp_path / "live.bap"
    anim = read_bap(tmp_path / "live.bap")
    assert anim.n_frames == 50 and not anim.quirks  # the header counts the frames
    assert anim.values[49, 48] == 49 and list(tmp_path.iterdir()) == [tmp_path / "live.bap"]


def test_a_discarded_or_failed_file_leaves_nothing(tmp_path):
    mask = np.ones(NUM_BAPS, bool)
    writer = BapWriter(tmp_path / "a.bap", name="a", fps=25.0)
    writer.write(np.zeros(NUM_BAPS), mask)
    writer.discard()
    writer.discard()  # idempotent
    with pytest.raises(RuntimeError), FapWriter(tmp_path / "b.fap", name="b", fps=25.0) as fap:
        fap.write(np.zeros(68), np.ones(68, bool))
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []


def test_bad_frames_and_settings_are_refused(tmp_path):
    with pytest.raises(FbaError, match=r"BAP version must be one of \['3.1', '3.2'\]"):
        BapWriter(tmp_path / "x.bap", name="x", fps=25.0, version="3.3")
    with pytest.raises(FbaError, match="positive frame rate"):
        FapWriter(tmp_path / "x.fap", name="x", fps=0.0)
    with BapWriter(tmp_path / "x.bap", name="x", fps=25.0, version="3.1") as writer:
        mask = np.zeros(NUM_BAPS, bool)
        mask[200] = True
        with pytest.raises(FbaError, match=r"version 3.1 holds BAPs 1-186, but BAPs \[201\] are masked"):
            writer.write(np.zeros(NUM_BAPS), mask)
        with pytest.raises(FbaError, match="296 values and mask flags"):
            writer.write(np.zeros(186), np.zeros(186, bool))
        writer.discard()
    assert list(tmp_path.iterdir()) == []
