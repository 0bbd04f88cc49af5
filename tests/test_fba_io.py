"""Reading and writing .bap/.fap files: real files from FBA tools, round trips, quirks, errors."""

from __future__ import annotations

import logging
import math
import os
import time
from pathlib import Path

import numpy as np
import pytest

from retarget.exceptions import FbaError, FbaFormatError
from retarget.fba import (
    BAP_UNIT_STANDARD,
    BAP_UNIT_VRENG_DEGREES,
    NUM_BAPS,
    NUM_FAPS,
    FbaAnimation,
    describe,
    read_bap,
    read_fap,
    read_fba,
    write_bap,
    write_fap,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
_SHARED = Path(os.environ.get("RETARGET_SHARED_DATA", REPO_ROOT.parent / "shared" / "data"))
REAL_FILES = sorted(
    str(p.relative_to(_SHARED))
    for p in [*(_SHARED / "fba").rglob("*"), *(_SHARED / "video").glob("*.bap")]
    if p.is_file() and p.suffix != ".wav"
) or ["(no shared data)"]

STEP_10_DEG = 17453  # 10 degrees [1e-5 rad], as VREng's sweep files write it
SWEEP_TOL = 1  # [1e-5 rad]: the sweep files truncate instead of rounding
VRENG_TOL = 3  # [1e-5 rad]: degrees*555.6 keeps ~1/555.6 deg, i.e. pi units after conversion


def mask_line(ids, n_flags):
    flags = ["0"] * n_flags
    for i in ids:
        flags[i - 1] = "1"
    return " ".join(flags)


def bap_text(version, frames, *, n_flags=186, name="clip", fps=25, count=None):
    """A .bap text: frames = [(frame_number, {bap_id: value})]."""
    lines = [f"{version} {name} {fps} {len(frames) if count is None else count}"]
    for number, values in frames:
        lines.append(mask_line(sorted(values), n_flags))
        lines.append(" ".join([str(number), *(str(values[i]) for i in sorted(values))]))
    return "\n".join(lines) + "\n"


def write_text(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8", newline="")
    return path


def random_bap(rng, n_frames, n_ids):
    mask = rng.random((n_frames, NUM_BAPS)) < 0.3
    mask[:, n_ids:] = False
    values = rng.integers(-400_000, 400_000, (n_frames, NUM_BAPS)) * mask
    return FbaAnimation(kind="bap", version="3.2", name="random", fps=30.0, values=values, mask=mask)


# --- every real file reads ------------------------------------------------------------------


@pytest.mark.parametrize("relative", REAL_FILES)
def test_real_file_reads_and_round_trips(shared_data, relative, tmp_path):
    anim = read_fba(shared_data / relative)
    is_bap = ".bap" in Path(relative).name
    assert anim.kind == ("bap" if is_bap else "fap")
    assert anim.n_frames >= 1
    assert anim.values.shape == (anim.n_frames, NUM_BAPS if is_bap else NUM_FAPS)
    assert anim.file_mask_length in ((186, 295, 296) if is_bap else (68, 69))
    out = tmp_path / ("copy.bap" if is_bap else "copy.fap")
    if is_bap:
        write_bap(anim, out, version="3.2")
    else:
        write_fap(anim, out)
    back = read_fba(out)
    np.testing.assert_array_equal(back.mask, anim.mask)
    np.testing.assert_array_equal(back.frame_numbers, anim.frame_numbers)
    if is_bap:
        np.testing.assert_array_equal(back.values, anim.values)
    else:
        np.testing.assert_array_equal(back.values[:, 2:], anim.values[:, 2:])
        np.testing.assert_array_equal(back.viseme, anim.viseme)
        np.testing.assert_array_equal(back.expression, anim.expression)


def test_sweep_file_1_bap_steps_10_degrees(shared_data):
    anim = read_bap(shared_data / "fba/vreng/bap_2020/1.bap")
    assert anim.n_frames == 37 and anim.animated_ids() == (1,)
    assert anim.source_unit == BAP_UNIT_STANDARD and anim.source_scale == 1.0
    assert anim.values[1, 0] == -STEP_10_DEG
    # Frame k sits at -10k degrees, wrapped into (-180, 180].
    angles_deg = -10.0 * np.arange(37)
    wrapped = (angles_deg + 180.0) % 360.0 - 180.0
    wrapped[wrapped == -180.0] = 180.0
    expected = np.deg2rad(wrapped) * 1e5
    np.testing.assert_allclose(anim.values[:, 0], expected, atol=SWEEP_TOL)


def test_sweep_files_animate_only_their_own_bap_in_every_frame(shared_data):
    """Their first two masks have 188 and 184 flags; the reader must keep the right id."""
    files = sorted((shared_data / "fba/vreng/bap_2020").glob("[0-9]*.bap"))
    assert len(files) > 100
    for path in files:
        bap_id = int(path.stem)
        anim = read_bap(path)
        assert anim.mask.sum(axis=1).tolist() == [1] * anim.n_frames, path.name
        assert np.flatnonzero(anim.mask.any(axis=0)).tolist() == [bap_id - 1], path.name
        assert abs(abs(anim.values[1, bap_id - 1]) - STEP_10_DEG) <= SWEEP_TOL, path.name


def test_vreng_32_with_186_flags_is_converted_from_degrees(shared_data):
    anim = read_bap(shared_data / "fba/vreng/pivot.bap")
    assert anim.source_unit == BAP_UNIT_VRENG_DEGREES
    assert anim.source_scale == pytest.approx(math.pi)
    assert anim.values[9, 183] == pytest.approx(np.deg2rad(45.0) * 1e5, abs=VRENG_TOL)  # 25000
    sit = read_bap(shared_data / "fba/vreng/sit.bap")
    assert sit.values[9, 3] == pytest.approx(-np.deg2rad(45.0) * 1e5, abs=VRENG_TOL)
    assert sit.values[9, 180:182].tolist() == [-45, 45]  # translations are not angles


def test_comprendpas_v2020_holds_the_same_degree_values(shared_data):
    old = read_bap(shared_data / "video/comprendpas.bap")
    assert old.source_unit == BAP_UNIT_VRENG_DEGREES
    assert old.values[0, 31] == round(-6073 * math.pi)  # raw l_shoulder_flexion of frame 0
    v2020_default = read_bap(shared_data / "video/comprendpas.v2020.bap")
    assert v2020_default.source_unit == BAP_UNIT_STANDARD
    assert v2020_default.values[0, 31] == -6073
    v2020 = read_bap(shared_data / "video/comprendpas.v2020.bap", source_unit=BAP_UNIT_VRENG_DEGREES)
    np.testing.assert_array_equal(v2020.values, old.values)
    np.testing.assert_array_equal(v2020.mask, old.mask)
    assert "source_unit='deg*555.6'" in describe(shared_data / "video/comprendpas.v2020.bap")


def test_vreng_296_flag_file_in_radians_stays_standard(shared_data):
    anim = read_bap(shared_data / "fba/vreng/bap_2020/rightarm.bap.32")
    assert anim.source_unit == BAP_UNIT_STANDARD
    assert anim.values[1, 32] == -STEP_10_DEG and anim.values[18, 32] == 314159


def test_greta_69_flags_and_single_value_viseme(shared_data):
    anim = read_fap(shared_data / "fba/greta/AU Interpolation_2.fap")
    assert anim.name == "AU Interpolation_2.fap" and anim.file_mask_length == 69
    assert anim.values[0, 2] == 73  # open_jaw
    assert anim.values[0, 5] == anim.values[0, 6] == 52  # left/right pair line up
    welcome = read_fap(shared_data / "fba/greta/1-Welcome_1.fap")
    assert welcome.mask[0, 0] and welcome.animated_ids() == (1,)
    assert any("single-value FAP 1" in quirk for quirk in welcome.quirks)
    assert not welcome.viseme.any()


def test_xface_windows_path_name_and_crlf(shared_data):
    anim = read_fap(shared_data / "fba/xface/anger.fap")
    assert anim.name == r"C:\Users\balci\Work\FACE\exml2fap\files\TempFile"
    assert anim.fps == 25.0 and anim.n_frames == 108
    assert set(anim.animated_ids()) >= {3, 26, 48, 49, 50}


def test_eyes_fap_frames_from_one_and_epfl_comments(shared_data):
    eyes = read_fap(shared_data / "fba/vreng/eyes.fap")
    assert eyes.frame_numbers[0] == 1 and eyes.version == "2.0"
    welcome = read_bap(shared_data / "fba/vreng/bap_2020/welcome.bap")
    assert welcome.version == "3.1" and len(welcome.comments) >= 20


# --- round trips (no shared data needed) -----------------------------------------------------


@pytest.mark.parametrize(("version", "n_ids"), [("3.1", 186), ("3.2", 296)])
def test_bap_round_trip_is_exact(tmp_path, version, n_ids):
    anim = random_bap(np.random.default_rng(7), 20, n_ids)
    path = write_bap(anim, tmp_path / "r.bap", version=version)
    back = read_bap(path)
    assert back.version == version and back.file_mask_length == n_ids
    assert back.source_unit == BAP_UNIT_STANDARD
    np.testing.assert_array_equal(back.values, anim.values)
    np.testing.assert_array_equal(back.mask, anim.mask)
    assert back.fps == anim.fps and back.name == anim.name


def test_fap_round_trip_with_viseme_and_expression(tmp_path):
    rng = np.random.default_rng(11)
    n = 15
    mask = rng.random((n, NUM_FAPS)) < 0.4
    mask[::3, 0] = True
    mask[1::3, 1] = True
    values = rng.integers(-1860, 1860, (n, NUM_FAPS)) * mask
    values[:, :2] = 0
    viseme = np.column_stack([rng.integers(0, high, n) for high in (15, 15, 64, 2)])
    viseme *= mask[:, :1]
    expression = np.column_stack([rng.integers(0, high, n) for high in (7, 64, 7, 64, 2, 2)])
    expression *= mask[:, 1:2]
    anim = FbaAnimation(
        kind="fap",
        version="2.1",
        name="face",
        fps=25,
        values=values,
        mask=mask,
        viseme=viseme,
        expression=expression,
        frame_numbers=np.arange(1, n + 1),
    )
    back = read_fap(write_fap(anim, tmp_path / "f.fap"))
    np.testing.assert_array_equal(back.values, anim.values)
    np.testing.assert_array_equal(back.mask, anim.mask)
    np.testing.assert_array_equal(back.viseme, viseme)
    np.testing.assert_array_equal(back.expression, expression)
    np.testing.assert_array_equal(back.frame_numbers, np.arange(1, n + 1))


def test_written_text_is_the_standard_format(tmp_path):
    values = np.zeros((2, NUM_BAPS), np.int64)
    mask = np.zeros((2, NUM_BAPS), bool)
    mask[:, [32, 38]] = True
    values[1, [32, 38]] = [17453, -500]
    anim = FbaAnimation(kind="bap", version="3.2", name="my clip", fps=12.5, values=values, mask=mask)
    text = write_bap(anim, tmp_path / "t.bap", version="3.1").read_text()
    lines = text.split("\n")
    assert lines[0] == "3.1 my_clip 12.5 2"
    assert lines[1] == mask_line([33, 39], 186)
    assert lines[2] == "0 0 0"
    assert lines[4] == "1 17453 -500"
    assert text.endswith("-500\n") and len(lines) == 6


def test_write_31_refuses_extension_baps(tmp_path):
    mask = np.zeros((1, NUM_BAPS), bool)
    mask[0, 199] = True
    anim = FbaAnimation(kind="bap", version="3.2", name="x", fps=25, values=mask * 1, mask=mask)
    with pytest.raises(FbaError, match=r"BAPs \[200\] are masked; write version 3.2"):
        write_bap(anim, tmp_path / "x.bap", version="3.1")
    with pytest.raises(FbaError, match=r"BAP version must be one of \['3.1', '3.2'\]"):
        write_bap(anim, tmp_path / "x.bap", version="3.0")


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = write_text(tmp_path, "keep.bap", bap_text("3.1", [(0, {1: 5})]))
    before = path.read_text()

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        write_bap(random_bap(np.random.default_rng(0), 3, 186), path)
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["keep.bap"]


# --- quirks (no shared data needed) ----------------------------------------------------------


def test_comments_blank_lines_crlf_and_trailing_spaces(tmp_path):
    text = bap_text("3.1", [(0, {33: 100}), (1, {33: 200})], name="C:\\clips\\my wave.bap")
    text = "# made by hand\n#second\n\n" + text.replace("\n", "  \r\n\r\n")
    anim = read_bap(write_text(tmp_path, "q.bap", text))
    assert anim.comments == ("made by hand", "second")
    assert anim.name == "C:\\clips\\my wave.bap"
    assert anim.values[:, 32].tolist() == [100, 200]


def test_header_count_mismatch_warns_and_uses_actual(tmp_path, caplog):
    path = write_text(tmp_path, "c.bap", bap_text("3.1", [(0, {1: 1}), (1, {1: 2})], count=5))
    with caplog.at_level(logging.WARNING, logger="retarget.fba"):
        anim = read_bap(path)
    assert anim.n_frames == 2
    assert "header announces 5 frames, the file holds 2" in caplog.text


def test_vreng_degree_detection_converts_rotations_only(tmp_path):
    path = write_text(tmp_path, "v.bap", bap_text("3.2", [(0, {33: 25000, 181: 45})]))
    anim = read_bap(path)
    assert anim.source_unit == BAP_UNIT_VRENG_DEGREES
    assert anim.values[0, 32] == round(25000 * math.pi)
    assert anim.values[0, 180] == 45
    forced = read_bap(path, source_unit=BAP_UNIT_STANDARD)
    assert forced.values[0, 32] == 25000
    with pytest.raises(FbaError, match=r"source_unit must be None \(detect\)"):
        read_bap(path, source_unit="degrees")
    assert "converted to 1e-5 rad" in describe(path)
    assert "45.00" in describe(path)


def test_greta_masks_295_bap_and_69_fap_with_extra_value(tmp_path):
    bap = read_bap(write_text(tmp_path, "g.bap", bap_text("3.2", [(0, {295: 7})], n_flags=295)))
    assert bap.file_mask_length == 295 and bap.values[0, 294] == 7
    fap_text = f"2.1 greta 25 1\n{mask_line([3, 69], 69)}\n0 120 999\n"
    fap = read_fap(write_text(tmp_path, "g.fap", fap_text))
    assert fap.values[0, 2] == 120 and fap.animated_ids() == (3,)


def test_single_value_fap1_and_fap2_are_told_by_token_count(tmp_path):
    single = f"2.1 s 25 1\n{mask_line([1, 2, 3], 68)}\n0 1 0 55\n"
    anim = read_fap(write_text(tmp_path, "s.fap", single))
    assert anim.values[0, :3].tolist() == [1, 0, 55] and not anim.viseme.any()
    standard = f"2.1 s 25 1\n{mask_line([1, 2, 3], 68)}\n0 3 4 30 1 6 40 2 10 0 0 55\n"
    anim = read_fap(write_text(tmp_path, "t.fap", standard))
    assert anim.viseme[0].tolist() == [3, 4, 30, 1]
    assert anim.expression[0].tolist() == [6, 40, 2, 10, 0, 0]
    assert anim.values[0, 2] == 55 and anim.values[0, 0] == 0


def test_vreng_188_and_184_flag_masks_are_realigned(tmp_path):
    """188 flags: extras dropped; 184: padded where it matches the previous frame."""
    lines = ["3.1 35.bap 5 3", mask_line([35], 188), "0 0", mask_line([33], 184), "1 -17453"]
    lines += [mask_line([35], 186), "2 -34906"]
    anim = read_bap(write_text(tmp_path, "35.bap", "\n".join(lines) + "\n"))
    assert anim.animated_ids() == (35,)
    assert anim.values[:, 34].tolist() == [0, -17453, -34906]


def test_read_fba_sniffs_the_version(tmp_path):
    fap = write_text(tmp_path, "face.txt", f"2.1 f 25 1\n{mask_line([3], 68)}\n0 9\n")
    assert read_fba(fap).kind == "fap"
    bap = write_text(tmp_path, "body.txt", bap_text("3.1", [(0, {1: 9})]))
    assert read_fba(bap).kind == "bap"
    odd = write_text(tmp_path, "odd.txt", bap_text("5.0", [(0, {1: 9})]))
    with pytest.raises(FbaFormatError, match=r"cannot tell BAP from FAP"):
        read_fba(odd)


def test_held_values_keep_the_last_masked_value():
    mask = np.zeros((4, NUM_BAPS), bool)
    values = np.zeros((4, NUM_BAPS), np.int64)
    mask[[1, 3], 0] = True
    values[[1, 3], 0] = [10, 30]
    anim = FbaAnimation(kind="bap", version="3.2", name="h", fps=25, values=values, mask=mask)
    assert anim.held_values()[:, 0].tolist() == [0, 10, 10, 30]
    assert anim.duration_s == pytest.approx(4 / 25)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"values": np.zeros((2, 68))}, r"a BAP animation has 296 parameter columns"),
        ({"values": np.full((2, 296), 0.5)}, r"must hold integers"),
        ({"fps": 0}, r"fps must be a positive frame rate"),
        ({"kind": "xyz"}, r"kind must be 'bap' or 'fap'"),
        ({"source_unit": "FAPU/AU"}, r"BAP source_unit must be"),
    ],
)
def test_animation_validates_on_construction(kwargs, message):
    args = {"kind": "bap", "version": "3.2", "name": "n", "fps": 25, "values": np.zeros((2, 296))}
    args.update(kwargs)
    args.setdefault("mask", np.zeros(np.shape(args["values"]), bool))
    with pytest.raises(FbaError, match=message):
        FbaAnimation(**args)


# --- broken files: FbaFormatError with the line number --------------------------------------

GOOD_MASK = mask_line([33, 39], 186)
BROKEN_CASES = {
    "non_numeric": (f"3.1 b 25 1\n{GOOD_MASK}\n0 12 abc\n", 3, r"value 2 is 'abc'"),
    "too_many_values": (
        f"3.1 b 25 1\n{GOOD_MASK}\n0 1 2 3\n",
        3,
        r"asks for 2 values after the frame number, found 3",
    ),
    "bad_flag": (
        f"3.1 b 25 1\n{GOOD_MASK.replace('0', '2', 1)}\n0 1 2\n",
        2,
        r"found '2' as flag 1",
    ),
    "missing_header": (f"{GOOD_MASK}\n0 1 2\n", 1, r"missing header line"),
    "missing_value_line": (
        f"3.1 b 25 2\n{GOOD_MASK}\n0 1 2\n{GOOD_MASK}\n",
        4,
        r"missing value line",
    ),
    "value_line_skipped": (
        f"3.1 b 25 2\n{GOOD_MASK}\n{GOOD_MASK}\n1 1 2\n",
        3,
        r"looks like a mask line: the value line of frame 0 is missing",
    ),
    "wrong_mask_length": (f"3.1 b 25 1\n{mask_line([1], 100)}\n0 1\n", 2, r"mask has 100 flags"),
    "mixed_mask_lengths": (
        f"3.2 b 25 2\n{GOOD_MASK}\n0 1 2\n{mask_line([33], 296)}\n1 1\n",
        4,
        r"first mask \(line 2\) had 186",
    ),
    "bad_fps": ("3.1 b fast 1\n", 1, r"header fps 'fast' is not a positive number"),
    "bad_frame_number": (f"3.1 b 25 1\n{GOOD_MASK}\nx 1 2\n", 3, r"expected a whole frame number"),
    "no_frames": ("# c\n3.1 b 25 4\n", 2, r"announces 4 frames but nothing follows"),
    "fap_version_in_bap": ("2.1 b 25 0\n", 1, r"'2.1' is not a BAP version"),
    # Numbers Python's int() and round() refuse (OverflowError/ValueError before):
    "value_beyond_int64": (
        f"3.1 b 25 1\n{GOOD_MASK}\n0 1 9223372036854775808\n",
        3,
        r"value 2 is '9223372036854775808': beyond the range \+-2147483647",
    ),
    "value_1e400": (f"3.1 b 25 1\n{GOOD_MASK}\n0 1e400 2\n", 3, r"value 1 is '1e400': beyond the range"),
    "value_5000_digits": (
        f"3.1 b 25 1\n{GOOD_MASK}\n0 1 {'7' * 5000}\n",
        3,
        r"value 2 is '7{30}\.\.\.\(5000 characters\)': beyond the range",
    ),
    "value_nan": (f"3.1 b 25 1\n{GOOD_MASK}\n0 nan 2\n", 3, r"value 1 is 'nan': expected an integer"),
    "frame_number_5000_digits": (
        f"3.1 b 25 1\n{GOOD_MASK}\n{'1' * 5000} 1 2\n",
        3,
        r"expected a whole frame number first \(within \+-2147483647\), found '1{30}\.\.\.",
    ),
    "frame_count_5000_digits": (
        f"3.1 b 25 {'9' * 5000}\n",
        1,
        r"header frame count '9{30}\.\.\.\(5000 characters\)' is not a whole number from 0 to 2147483647",
    ),
    "unicode_digit": (
        f"3.1 b 25 1\n{GOOD_MASK}\n0 1 \u0663\n",
        3,
        r"value 2 is '\u0663': expected an integer",
    ),
    "decimal_5000_digits": (
        f"3.1 b 25 1\n{GOOD_MASK}\n0 1 {'1' * 5000}x\n",
        3,
        r"value 2 is '1{30}\.\.\.\(5001 characters\)': expected an integer",
    ),
}


@pytest.mark.parametrize("case", sorted(BROKEN_CASES))
def test_broken_bap_files_raise_with_line_number(tmp_path, case):
    text, line, message = BROKEN_CASES[case]
    path = write_text(tmp_path, f"{case}.bap", text)
    with pytest.raises(FbaFormatError, match=message) as excinfo:
        read_bap(path)
    assert excinfo.value.line == line
    assert f"{path}:{line}:" in str(excinfo.value)


@pytest.mark.parametrize(
    ("text", "line", "message"),
    [
        (f"2.1 f 25 1\n{mask_line([3], 70)}\n0 1\n", 2, r"mask has 70 flags; a FAP mask has 68"),
        (
            f"2.1 f 25 1\n{mask_line([1, 3], 68)}\n0 1 2 3\n",
            3,
            r"asks for 5 values \(FAP 1 as 4 values, FAP 2 as 6\) or 2",
        ),
        ("3.2 f 25 0\n", 1, r"'3.2' is not a FAP version"),
    ],
)
def test_broken_fap_files_raise_with_line_number(tmp_path, text, line, message):
    with pytest.raises(FbaFormatError, match=message) as excinfo:
        read_fap(write_text(tmp_path, "broken.fap", text))
    assert excinfo.value.line == line


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", r"empty file"),
        (b"# one\n# two\n\n", r"only 2 comment lines"),
        (b"3.1 x 25 1\n\x00\x01", r"not a text file"),
    ],
)
def test_whole_file_problems_have_no_line(tmp_path, content, message):
    path = tmp_path / "whole.bap"
    path.write_bytes(content)
    with pytest.raises(FbaFormatError, match=message) as excinfo:
        read_bap(path)
    assert excinfo.value.line is None


READ_TIME_LIMIT_S = 5.0  # [s] a pathological input must be read or refused within this (it took 12-120 s)


@pytest.mark.parametrize(
    ("header", "name"),
    [
        ("3.1" + " " * 30_000 + "my clip 25 1", "my clip"),
        ("3.1 my" + "\t" * 30_000 + "clip 25 1", "my" + "\t" * 30_000 + "clip"),
        ("3.1 my clip" + " " * 30_000 + "25 1", "my clip"),
        ("3.1 my clip 25" + " " * 30_000 + "1", "my clip"),
    ],
    ids=["after_version", "in_name", "before_fps", "before_count"],
)
def test_a_header_with_a_30000_space_run_is_read_at_once(tmp_path, header, name):
    path = write_text(tmp_path, "spaces.bap", f"{header}\n{GOOD_MASK}\n0 1 2\n")
    start = time.perf_counter()
    anim = read_bap(path)
    assert time.perf_counter() - start < READ_TIME_LIMIT_S
    assert anim.name == name and anim.n_frames == 1


@pytest.mark.parametrize(
    ("header", "name"),
    [
        ("3.2 clip 25 1", "clip"),
        ("3.2   two  words\t 25 1", "two  words"),
        ("3.2 C:\\Users\\Joe Smith\\a.bap 25 1", "C:\\Users\\Joe Smith\\a.bap"),
        ("3.2 25 1", ""),
    ],
)
def test_header_name_keeps_its_inner_spaces(tmp_path, header, name):
    path = write_text(tmp_path, "name.bap", f"{header}\n{GOOD_MASK}\n0 1 2\n")
    assert read_bap(path).name == name


@pytest.mark.parametrize(
    "value_line",
    ["0 1 9223372036854775808", "0 1e400 2", f"0 1 {'7' * 4301}", f"{'1' * 5000} 1 2"],
    ids=["beyond_int64", "1e400", "4301_digits", "5000_digit_frame"],
)
def test_retarget_inspect_reports_a_bad_number_in_one_line(tmp_path, capsys, value_line):
    from retarget import cli

    path = write_text(tmp_path, "bad.bap", f"3.1 b 25 1\n{GOOD_MASK}\n{value_line}\n")
    assert cli.main(["inspect", str(path)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"retarget: error: {path}:3: ")
    assert len(err) < 300  # the number is cut in the message


def test_missing_file_is_a_format_error(tmp_path):
    with pytest.raises(FbaFormatError, match=r"cannot read the file"):
        read_fba(tmp_path / "nope.bap")
