"""Visual-odometry speed: frames per second, time per stage, ratio to cv2.ORB.

Stereo tracking (monocular does not exist yet) over the 50 EuRoC V1_01 pairs from
../shared/data at 752×480, for the ``orb`` and ``afe`` front ends, repeated ``--reps``
times (medians). The anchor, ``cv2.ORB_create(1000).detectAndCompute`` on the same left
frames, is timed in the same run. Stages: rectification; features (both images, front
end, stereo matching); tracking (search, pose, keyframes, local bundle adjustment).

Issue 5's gates (≥ 20 fps monocular with ``afe``; ``afe`` overhead ≤ 10 % over ``orb``)
are for monocular tracking; this script reports the stereo numbers beside them.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from rich.console import Console
from rich.table import Table

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.enhance import to_grey
from aeroinspect.slam.system import run_stereo

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
console = Console(width=120)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    sequence = open_dataset(args.data / "euroc_v101_micro")
    lefts = [to_grey(f.image) for f in sequence]
    orb = cv2.ORB_create(1000)
    results: dict[str, dict[str, float]] = {}
    anchor = []
    for _ in range(args.reps):
        start = time.perf_counter()
        for image in lefts:
            orb.detectAndCompute(image, None)
        anchor.append((time.perf_counter() - start) / len(lefts))
    anchor_ms = 1e3 * float(np.median(anchor))
    for frontend in ("orb", "afe"):
        totals, stages = [], {"ms_rectify": [], "ms_features": [], "ms_tracking": []}
        for _ in range(args.reps):
            start = time.perf_counter()
            result = run_stereo(sequence, frontend)
            totals.append((time.perf_counter() - start) / result.frames)
            for key in stages:
                stages[key].append(np.mean([row[key] for row in result.stats]))
        ms = 1e3 * float(np.median(totals))
        results[frontend] = {
            "fps": 1e3 / ms,
            "ms_per_frame": ms,
            "ratio_to_cv2_orb": ms / anchor_ms,
            **{k: float(np.median(v)) for k, v in stages.items()},
        }
    table = Table(
        title=f"stereo tracking, EuRoC V1_01 752×480, median of {args.reps}; "
        f"cv2.ORB anchor {anchor_ms:.2f} ms/frame"
    )
    for col in (
        "front end",
        "fps",
        "ms/frame",
        "× cv2.ORB",
        "rectify %",
        "features %",
        "tracking %",
    ):
        table.add_column(col, justify="left" if col == "front end" else "right")
    for name, r in results.items():
        total = r["ms_rectify"] + r["ms_features"] + r["ms_tracking"]
        table.add_row(
            name,
            f"{r['fps']:.1f}",
            f"{r['ms_per_frame']:.1f}",
            f"{r['ratio_to_cv2_orb']:.1f}",
            f"{100 * r['ms_rectify'] / total:.0f}",
            f"{100 * r['ms_features'] / total:.0f}",
            f"{100 * r['ms_tracking'] / total:.0f}",
        )
    console.print(table)
    overhead = results["afe"]["ms_per_frame"] / results["orb"]["ms_per_frame"] - 1
    console.print(f"afe overhead over orb: {100 * overhead:+.1f} % of frame time")
    if args.json:
        args.json.write_text(
            json.dumps(
                {"anchor_ms": anchor_ms, "frontends": results, "afe_overhead": overhead}, indent=2
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
