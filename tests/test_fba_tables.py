"""The packaged BAP/FAP tables, name lookups and FAPU, checked against the MPEG-4 reference."""

from __future__ import annotations

import csv
import importlib.util
import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from retarget.exceptions import FbaError
from retarget.fba import (
    BAP_GROUPS,
    BAPS,
    EXPRESSIONS,
    FAP_GROUPS,
    FAPS,
    NUM_BAPS,
    NUM_BAPS_STANDARD,
    NUM_FAPS,
    VISEMES,
    Fapu,
    bap_by_id,
    bap_by_name,
    fap_by_id,
    fap_by_name,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
UNIT_TOL = 1e-15  # [m or rad per unit]: float round-off only


def _reference_rows(reference: Path, name: str) -> list[dict[str, str]]:
    with (reference / name).open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


# --- counts and constants (no shared data needed) ---------------------------------------------


def test_counts_and_ids_are_one_based_in_order():
    assert (NUM_BAPS, NUM_BAPS_STANDARD, NUM_FAPS) == (296, 186, 68)
    assert len(BAPS) == NUM_BAPS and len(FAPS) == NUM_FAPS
    assert [spec.id for spec in BAPS] == list(range(1, 297))
    assert [spec.id for spec in FAPS] == list(range(1, 69))


def test_visemes_and_expressions_follow_the_standard_order():
    assert len(VISEMES) == 15 and len(EXPRESSIONS) == 7
    assert VISEMES[0] == "none" and VISEMES[1] == "p b m" and VISEMES[6] == "tS dZ S"
    assert VISEMES[14] == "U"
    assert EXPRESSIONS == ("neutral", "joy", "sadness", "anger", "fear", "disgust", "surprise")


def test_fap_groups_match_the_standard_ranges():
    expected = {
        1: range(1, 3),
        2: range(3, 19),
        3: range(19, 31),
        4: range(31, 39),
        5: range(39, 43),
        6: range(43, 48),
        7: range(48, 51),
        8: range(51, 61),
        9: range(61, 65),
        10: range(65, 69),
    }
    assert FAP_GROUPS == {group: tuple(ids) for group, ids in expected.items()}


def test_bap_groups_partition_all_296_baps_into_24_groups():
    assert sorted(BAP_GROUPS) == list(range(1, 25))
    assert sorted(i for ids in BAP_GROUPS.values() for i in ids) == list(range(1, 297))


def test_bap_kinds_rotation_translation_extension():
    translations = [spec.id for spec in BAPS if spec.is_translation]
    extensions = [spec.id for spec in BAPS if spec.is_extension]
    rotations = [spec.id for spec in BAPS if spec.is_rotation]
    assert translations == [181, 182, 183]
    assert extensions == list(range(187, 297))
    assert rotations == [*range(1, 181), 184, 185, 186]


def test_angular_faps_are_eyeballs_tongue_roll_and_head():
    assert [spec.id for spec in FAPS if spec.is_angular] == [23, 24, 25, 26, 47, 48, 49, 50]


@pytest.mark.parametrize(
    ("name", "axis"),
    [
        ("r_shoulder_flexion", "X"),
        ("r_shoulder_abduct", "Z"),
        ("r_shoulder_twisting", "Y"),
        ("r_elbow_flexion", "X"),
        ("r_wrist_flexion", "Z"),
        ("r_wrist_pivot", "X"),
        ("r_wrist_twisting", "Y"),
        ("skullbase_tilt", "X"),
        ("sacroiliac_roll", "Z"),
        ("HumanoidRoot_rt_body_turn", "Y"),
    ],
)
def test_axes_follow_the_notes_convention(name, axis):
    assert bap_by_name(name).axis == axis


# --- lookups --------------------------------------------------------------------------------


def test_lookup_by_name_and_id():
    assert bap_by_name("r_shoulder_flexion").id == 33
    assert bap_by_name("r_shoulder_flexion").hanim_joint == "r_shoulder"
    assert bap_by_name("humanoidroot_tr_vertical").id == 181  # case-insensitive fallback
    assert fap_by_name("open_jaw").id == 3
    assert fap_by_name("open_jaw").units == "MNS"
    assert bap_by_id(39).name == "r_elbow_flexion"
    assert fap_by_id(48).name == "head_pitch"


def test_unknown_bap_name_suggests_close_matches():
    with pytest.raises(FbaError, match=r"unknown BAP name 'r_shoulder_flexon'.*'r_shoulder_flexion'"):
        bap_by_name("r_shoulder_flexon")


def test_unknown_fap_name_suggests_close_matches():
    with pytest.raises(FbaError, match=r"unknown FAP name 'open_jw'; did you mean 'open_jaw'"):
        fap_by_name("open_jw")


def test_unknown_name_without_close_match_says_so():
    with pytest.raises(FbaError, match=r"unknown BAP name 'zzz'; no close match"):
        bap_by_name("zzz")


@pytest.mark.parametrize(("lookup", "bad"), [(bap_by_id, 0), (bap_by_id, 297), (fap_by_id, 69)])
def test_id_out_of_range_is_a_clear_error(lookup, bad):
    with pytest.raises(FbaError, match=rf"id {bad} is out of range"):
        lookup(bad)


def test_tables_are_found_as_package_resources():
    data = resources.files("retarget.fba").joinpath("data")
    assert data.joinpath("baps.csv").is_file() and data.joinpath("faps.csv").is_file()


# --- FAPU ------------------------------------------------------------------------------------


def test_fapu_units_are_distance_over_1024_and_au():
    fapu = Fapu(irisd=0.010, es=0.064, ens=0.040, mns=0.030, mw=0.050)
    assert fapu.unit("MNS") == pytest.approx(0.030 / 1024, abs=UNIT_TOL)
    assert fapu.fap_unit(3) == pytest.approx(0.030 / 1024, abs=UNIT_TOL)  # open_jaw [MNS]
    assert fapu.fap_unit(6) == pytest.approx(0.050 / 1024, abs=UNIT_TOL)  # stretch cornerlip [MW]
    assert fapu.fap_unit(19) == pytest.approx(0.010 / 1024, abs=UNIT_TOL)  # eyelid [IRISD]
    assert fapu.fap_unit(48) == pytest.approx(1e-5, abs=UNIT_TOL)  # head_pitch [AU]
    units = fapu.fap_units()
    assert units.shape == (68,) and np.isnan(units[:2]).all() and np.isfinite(units[2:]).all()
    # Eyelids close when top + bottom sum to 1024 IRISD: one iris diameter.
    assert 1024 * fapu.fap_unit(19) == pytest.approx(fapu.irisd, abs=UNIT_TOL)


@pytest.mark.parametrize("bad", [0.0, -0.01, math.nan, "wide"])
def test_fapu_rejects_non_positive_distances(bad):
    with pytest.raises(FbaError, match=r"FAPU reference distance MW must be a positive"):
        Fapu(irisd=0.01, es=0.06, ens=0.04, mns=0.03, mw=bad)


def test_fapu_of_viseme_is_an_error():
    fapu = Fapu(irisd=0.01, es=0.06, ens=0.04, mns=0.03, mw=0.05)
    with pytest.raises(FbaError, match=r"FAP 1 \(viseme\) has no unit"):
        fapu.fap_unit(1)
    with pytest.raises(FbaError, match=r"unknown FAP unit 'XX'"):
        fapu.unit("XX")


# --- against the shared reference tables ---------------------------------------------------


def test_bap_table_matches_reference(mpeg4_reference):
    rows = _reference_rows(mpeg4_reference, "bap_table.csv")
    assert len(rows) == NUM_BAPS
    for row, spec in zip(rows, BAPS, strict=True):
        assert int(row["id"]) == spec.id
        assert row["name"] == spec.name
        assert int(row["group"]) == spec.group and row["group_name"] == spec.group_name
        assert row["hanim_joint"] == spec.hanim_joint
        assert int(row["qstep_std"]) == spec.quant_step
        if row["units"].startswith("translation"):
            assert spec.units == "translation"
        else:
            assert row["units"] == spec.units
        assert row["axis_greta"].replace("(transl)", "") == spec.axis


def test_fap_table_matches_reference(mpeg4_reference):
    rows = _reference_rows(mpeg4_reference, "fap_table.csv")
    assert len(rows) == NUM_FAPS
    for row, spec in zip(rows, FAPS, strict=True):
        assert int(row["id"]) == spec.id
        assert row["name"] == spec.name
        assert row["units"] == spec.units
        assert row["direction"] == spec.direction
        assert int(row["group"]) == spec.group and row["group_name"] == spec.group_name
        assert row["uni_bi"] == spec.uni_bi
        assert int(row["quant_step"]) == spec.quant_step
        low, high = spec.i_range_min, spec.i_range_max
        assert row["i_frame_range"] == (f"+{high}" if low == 0 else f"+-{high}")


def test_packaged_tables_are_what_the_script_generates(mpeg4_reference, tmp_path):
    script = REPO_ROOT / "scripts" / "make_fba_tables.py"
    spec = importlib.util.spec_from_file_location("make_fba_tables", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.write_csv(tmp_path / "baps.csv", module.BAP_COLUMNS, module.bap_rows(mpeg4_reference))
    module.write_csv(tmp_path / "faps.csv", module.FAP_COLUMNS, module.fap_rows(mpeg4_reference))
    packaged = resources.files("retarget.fba").joinpath("data")
    for name in ("baps.csv", "faps.csv"):
        assert (tmp_path / name).read_text(encoding="utf-8") == packaged.joinpath(name).read_text(
            encoding="utf-8"
        )
