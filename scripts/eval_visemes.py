"""Evaluate retarget.behaviours.visemes on the shared speech files and print a table.

1. ``speech/the_north_wind_and_the_sun.wav`` against its hand-aligned TextGrid phoneme tier:
   per-frame viseme agreement (exact class and 7 coarse groups), speech-onset error and the
   median error of the coarse-group boundaries.
2. ``fba/xface/sample.wav`` against the real Xface FAP files of the same utterance: correlation
   of our open_jaw (FAP 3) with theirs, at lag 0 and at the best lag within +-5 frames.

Usage: python scripts/eval_visemes.py [--data ../shared/data] [--fps 25]
The functions are imported by tests/test_visemes.py, which asserts the figures printed here.
"""

from __future__ import annotations

import argparse
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retarget.behaviours.visemes import visemes_from_wav
from retarget.fba import VISEMES, read_fap

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO.parent / "shared" / "data"

#: IPA and SAMPA phoneme labels -> MPEG-4 viseme (0-14). Diphthongs take their first vowel.
PHONEME_VISEMES: dict[str, int] = {
    **dict.fromkeys(["", "sil", "sp", "pau", "_", "#"], 0),
    **dict.fromkeys(["p", "b", "m"], 1),
    **dict.fromkeys(["f", "v"], 2),
    **dict.fromkeys(["θ", "ð", "T", "D"], 3),
    **dict.fromkeys(["t", "d"], 4),
    **dict.fromkeys(["k", "g", "ɡ", "ŋ", "N", "h"], 5),
    **dict.fromkeys(["ʃ", "ʒ", "tʃ", "dʒ", "S", "Z", "tS", "dZ"], 6),
    **dict.fromkeys(["s", "z"], 7),
    **dict.fromkeys(["n", "l", "ɫ", "j"], 8),
    **dict.fromkeys(["r", "ɹ", "ɾ"], 9),
    **dict.fromkeys(["ɑ", "ɑː", "a", "aː", "A", "A:", "ʌ", "V", "æ", "{", "aɪ", "aʊ"], 10),
    **dict.fromkeys(["e", "ɛ", "E", "ə", "@", "ɜ", "ɜː", "3", "3:", "eɪ", "eə"], 11),
    **dict.fromkeys(["ɪ", "I", "i", "iː", "i:", "ɪə"], 12),
    **dict.fromkeys(["ɒ", "Q", "ɔ", "ɔː", "O", "O:", "ɔɪ", "əʊ", "oʊ", "o"], 13),
    **dict.fromkeys(["ʊ", "U", "u", "uː", "u:", "w", "ʊə"], 14),
}

#: Coarse groups of the 15 visemes.
GROUPS = ("silence", "closed", "fricative", "other consonant", "open vowel", "spread vowel", "rounded vowel")
VISEME_GROUP = (0, 1, 2, 2, 3, 3, 2, 2, 3, 3, 4, 5, 5, 6, 6)


@dataclass(frozen=True)
class Interval:
    """One labelled interval of a TextGrid tier [s]."""

    start_s: float
    end_s: float
    label: str


def read_textgrid(path: Path) -> dict[str, list[Interval]]:
    """The interval tiers of a Praat TextGrid (long or short text format), by tier name."""
    text = path.read_text(encoding="utf-8-sig" if path.read_bytes()[:3] == b"\xef\xbb\xbf" else "utf-8")
    if "ooTextFile" not in text[:200]:
        text = path.read_text(encoding="utf-16")
    # Tokens: quoted strings (with "" escapes), numbers, and <exists>-style flags; keys dropped.
    tokens = re.findall(r'"((?:[^"]|"")*)"|(-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)(?![\w\]])', text)
    values: list[str | float] = [s.replace('""', '"') if s or not n else float(n) for s, n in tokens]
    # values: "ooTextFile" "TextGrid" xmin xmax n_tiers then per tier: class name xmin xmax n ...
    tiers: dict[str, list[Interval]] = {}
    i = 2 + 3
    n_tiers = int(values[4])
    for _ in range(n_tiers):
        kind, name = str(values[i]), str(values[i + 1])
        count = int(values[i + 4])
        i += 5
        if kind == "IntervalTier":
            tiers[name] = [
                Interval(float(values[i + 3 * j]), float(values[i + 3 * j + 1]), str(values[i + 3 * j + 2]))
                for j in range(count)
            ]
            i += 3 * count
        else:  # TextTier: time, mark
            i += 2 * count
    return tiers


def phoneme_tier(tiers: dict[str, list[Interval]]) -> list[Interval]:
    """The tier named like phones/phonemes/segments, else the tier with the most intervals."""
    for name, tier in tiers.items():
        if re.search(r"phon|segment", name, re.IGNORECASE):
            return tier
    return max(tiers.values(), key=len)


def viseme_of(label: str) -> int:
    """The viseme of a phoneme label (stress marks and length marks stripped)."""
    clean = label.strip().strip("ˈˌ'\"0123456789")
    if clean in PHONEME_VISEMES:
        return PHONEME_VISEMES[clean]
    if clean.rstrip("ː:") in PHONEME_VISEMES:
        return PHONEME_VISEMES[clean.rstrip("ː:")]
    raise KeyError(f"no viseme for phoneme label {label!r}; add it to PHONEME_VISEMES")


def truth_at(tier: list[Interval], times_s: np.ndarray) -> np.ndarray:
    """The true viseme at each time (0 outside the tier)."""
    out = np.zeros(times_s.size, dtype=np.int64)
    for iv in tier:
        out[(times_s >= iv.start_s) & (times_s < iv.end_s)] = viseme_of(iv.label)
    return out


def _changes(groups: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    k = np.flatnonzero(groups[1:] != groups[:-1]) + 1
    return (times_s[k] + times_s[k - 1]) / 2


def evaluate_north_wind(data: Path, fps: float) -> dict[str, float]:
    """Agreement and timing against the TextGrid at ``fps``."""
    wav = data / "speech" / "the_north_wind_and_the_sun.wav"
    tier = phoneme_tier(read_textgrid(wav.with_suffix(".TextGrid")))
    track = visemes_from_wav(wav, fps=fps)
    times = track.times_s
    truth = truth_at(tier, times)
    ours = track.current
    group = np.array(VISEME_GROUP)
    true_onset = min(iv.start_s for iv in tier if viseme_of(iv.label))
    detected = np.flatnonzero(ours > 0)
    onset = float(times[detected[0]] - 0.5 / fps) if detected.size else float("nan")
    true_changes = _changes(group[truth], times)
    our_changes = _changes(group[ours], times)
    errors = [np.min(np.abs(our_changes - t)) for t in true_changes] if our_changes.size else [np.inf]
    return {
        "frames": float(times.size),
        "exact": float(np.mean(ours == truth)),
        "coarse": float(np.mean(group[ours] == group[truth])),
        "speech_frames_exact": float(np.mean((ours == truth)[truth > 0])),
        "onset_error_s": onset - true_onset,
        "boundary_median_s": float(np.median(errors)),
        "boundaries": float(len(true_changes)),
    }


def evaluate_xface(data: Path, fps: float = 25.0, max_lag: int = 5) -> dict[str, dict[str, float]]:
    """Per Xface FAP file: open_jaw correlation ``r`` at lag 0, ``lag`` [frames] and ``r_best``
    at the best lag within +-``max_lag``, and ``r_speech`` at lag 0 over our speech frames only.

    A positive lag means our open_jaw leads theirs (theirs[k + lag] pairs with ours[k]).
    """
    folder = data / "fba" / "xface"
    track = visemes_from_wav(folder / "sample.wav", fps=fps)
    ours = track.faps[:, 2].astype(np.float64)
    results = {}
    for path in sorted(folder.glob("*.fap")):
        theirs = read_fap(path).values[:, 2].astype(np.float64)
        n = min(ours.size, theirs.size)

        def corr(lag: int, theirs: np.ndarray = theirs, n: int = n) -> float:
            a = ours[max(0, -lag) : n - max(0, lag)]
            b = theirs[max(0, lag) : n - max(0, -lag)]
            return float(np.corrcoef(a, b)[0, 1])

        best = max(range(-max_lag, max_lag + 1), key=corr)
        speech = track.speech[:n]
        results[path.stem] = {
            "r": corr(0),
            "lag": float(best),
            "r_best": corr(best),
            "r_speech": float(np.corrcoef(ours[:n][speech], theirs[:n][speech])[0, 1]),
        }
    return results


def xface_baselines(data: Path, fps: float = 25.0) -> dict[str, float]:
    """Mean correlation (lag 0, over the Xface files) of two trivial jaw signals, for scale.

    "speech on/off": 1 in our speech frames, 0 elsewhere; "loudness": our frame energy above
    the speech threshold [dB] (0 below).
    """
    folder = data / "fba" / "xface"
    track = visemes_from_wav(folder / "sample.wav", fps=fps)
    signals = {
        "speech on/off": track.speech.astype(np.float64),
        "loudness": np.maximum(track.energy_db - track.threshold_db, 0.0),
    }
    out = {}
    for name, signal in signals.items():
        rs = []
        for path in sorted(folder.glob("*.fap")):
            theirs = read_fap(path).values[:, 2].astype(np.float64)
            n = min(signal.size, theirs.size)
            rs.append(np.corrcoef(signal[:n], theirs[:n])[0, 1])
        out[name] = float(np.mean(rs))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--fps", type=float, default=25.0)
    args = parser.parse_args(argv)
    if not args.data.is_dir():
        print(f"shared data not found at {args.data}", file=sys.stderr)
        return 1
    print(f"North Wind and the Sun vs TextGrid ({len(VISEMES)} visemes, {len(GROUPS)} groups)")
    print(
        f"{'fps':>6} {'frames':>6} {'exact':>6} {'coarse':>6} {'sp.exact':>8} {'onset ms':>8} {'bound ms':>8}"
    )
    for fps in sorted({args.fps, 100.0}):
        r = evaluate_north_wind(args.data, fps)
        onset_ms, boundary_ms = 1000 * r["onset_error_s"], 1000 * r["boundary_median_s"]
        print(
            f"{fps:6.0f} {r['frames']:6.0f} {r['exact']:6.2f} {r['coarse']:6.2f} "
            f"{r['speech_frames_exact']:8.2f} {onset_ms:8.0f} {boundary_ms:8.0f}"
        )
    print("\nXface sample.wav: open_jaw (FAP 3) correlation with the real FAP files (25 fps)")
    print(f"{'file':>10} {'r lag 0':>8} {'best lag':>8} {'r best':>7} {'r speech':>8}")
    for name, r in evaluate_xface(args.data).items():
        print(f"{name:>10} {r['r']:8.2f} {r['lag']:8.0f} {r['r_best']:7.2f} {r['r_speech']:8.2f}")
    for name, r in xface_baselines(args.data).items():
        print(f"{'baseline':>10} {r:8.2f}   (mean over the files of a {name} jaw)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
