"""Good stereo matches on darkened EuRoC pairs, by front end (the thesis' Table 3.1 idea).

Each rectified EuRoC V1_01 pair from ../shared/data is matched as recorded with the plain
ORB-SLAM3 settings (``orb``: no enhancement, FAST 20 then 7); those matches are the
reference. The pair is then darkened to intensity × k plus Gaussian noise σ = 2 (seeded per
pair) and matched again by each front end. A dark match is *good* when its left keypoint
lies within 2 px of a reference left keypoint and its disparity is within 1 px of that
match's. Reported: total good matches per front end and the ratio to ``orb``.

Gate (issue 3): at k = 0.05, ``afe`` ≥ 3× ``orb``. k = 0.15 is reported whatever it is.
``--check`` exits 1 when the gate fails. ``--noise-factor 0`` runs the adaptive thresholds
of Eq. 5.18–5.19 without our noise floor (``th`` and ``afe``; the fixed ones ignore it).
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import track
from rich.table import Table
from scipy.spatial import cKDTree

from aeroinspect.datasets.euroc import EurocStereo
from aeroinspect.features import FRONTENDS, FrontEndRunner, ORBConfig, stereo_match

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
console = Console(width=120)


def darken(image: np.ndarray, k: float, rng: np.random.Generator) -> np.ndarray:
    noisy = image * k + rng.normal(0.0, 2.0, image.shape)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def match(runner: FrontEndRunner, left: np.ndarray, right: np.ndarray):
    (el, fl), (er, fr) = runner(left), runner(right)
    return fl, stereo_match(fl, fr, el, er, runner.extractor)


def good_matches(reference, features, matches) -> int:
    ref_disp, tree = reference
    if len(matches) == 0:
        return 0
    dist, j = tree.query(features.xy[matches.left], distance_upper_bound=2.0)
    near = np.isfinite(dist)
    agree = np.abs(matches.disparity[near] - ref_disp[j[near]]) <= 1.0
    return int(agree.sum())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--frontends", default="orb,th,ie,afe,agcwd,iagc")
    parser.add_argument("--levels", default="0.05,0.15")
    parser.add_argument("--step", type=int, default=1, help="use every step-th pair")
    parser.add_argument("--noise-factor", type=float, default=ORBConfig().noise_factor)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args()
    pairs = EurocStereo.open(args.data / "euroc_v101_micro")
    names = args.frontends.split(",")
    config = ORBConfig(noise_factor=args.noise_factor)
    runners = {name: FrontEndRunner(FRONTENDS[name], config) for name in names}
    plain = FrontEndRunner(FRONTENDS["orb"])
    levels = [float(k) for k in args.levels.split(",")]
    totals = {k: dict.fromkeys(names, 0) for k in levels}
    matched = {k: dict.fromkeys(names, 0) for k in levels}
    reference_count = 0
    for i in track(range(0, len(pairs), args.step), description="pairs"):
        left, right = pairs.pair(i)
        fl, ref = match(plain, left, right)
        reference = (ref.disparity, cKDTree(fl.xy[ref.left]))
        reference_count += len(ref)
        for k in levels:
            rng = np.random.default_rng(i)
            dark_l, dark_r = darken(left, k, rng), darken(right, k, rng)
            for name, runner in runners.items():
                features, matches = match(runner, dark_l, dark_r)
                totals[k][name] += good_matches(reference, features, matches)
                matched[k][name] += len(matches)
    table = Table(
        title=f"good stereo matches on darkened EuRoC pairs ({reference_count} "
        f"reference matches in the undarkened pairs; noise factor {args.noise_factor})"
    )
    table.add_column("front end")
    for k in levels:
        table.add_column(f"×{k}: good", justify="right")
        table.add_column(f"×{k}: all matches", justify="right")
        table.add_column(f"×{k}: / orb", justify="right")
    for name in names:
        row = [name]
        for k in levels:
            base = max(totals[k].get("orb", 0), 1)
            row += [str(totals[k][name]), str(matched[k][name]), f"{totals[k][name] / base:.2f}"]
        table.add_row(*row)
    console.print(table)
    failures = []
    if 0.05 in totals and {"afe", "orb"} <= set(names):
        ratio = totals[0.05]["afe"] / max(totals[0.05]["orb"], 1)
        if ratio < 3.0:
            failures.append(f"afe / orb at ×0.05 is {ratio:.2f} < 3")
    for failure in failures:
        console.print(f"[red]gate failed: {failure}")
    if args.json:
        args.json.write_text(
            json.dumps({"good": totals, "matched": matched, "reference": reference_count}, indent=2)
        )
    return 1 if failures and args.check else 0


if __name__ == "__main__":
    sys.exit(main())
