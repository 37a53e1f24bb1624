"""ORB extraction speed and spatial coverage against ``cv2.ORB_create(1000)``.

Both run single-threaded (``cv2.setNumThreads(1)``) on the same 752×480 grey frames,
interleaved call by call, ``--reps`` times; the table gives medians. Frames: real ones
from ../shared/data (EuRoC V1_01 cam0 as recorded; a TUM fr2/desk and a KITTI frame
resized to 752×480) and a generated vessel frame. Coverage is the fraction of 32×32 cells
holding at least one keypoint.

Gate (issue 3): our time ≤ 2× cv2.ORB's with coverage at least as high. ``--check``
exits 1 when it fails on any frame.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from rich.console import Console
from rich.progress import track
from rich.table import Table

from aeroinspect.cli.features import coverage
from aeroinspect.datasets.synthetic import inspection_scene
from aeroinspect.features import ORBConfig, ORBExtractor

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
console = Console(width=120)


def frames(data: Path) -> dict[str, np.ndarray]:
    out = {"generated vessel": inspection_scene(480, 752, seed=0)}
    sources = {
        "EuRoC V1_01 #0": ("euroc_v101_micro/mav0/cam0/data", 0),
        "EuRoC V1_01 #40": ("euroc_v101_micro/mav0/cam0/data", 40),
        "TUM fr2/desk": ("tum_rgbd_snippets/fr2_desk_10hz_20f/rgb", 0),
        "KITTI snippet": ("kitti_odom_snippets/KITTI_sequence_1/image_l", 0),
    }
    for name, (folder, index) in sources.items():
        files = sorted((data / folder).glob("*.png"))
        if len(files) > index:
            grey = cv2.imread(str(files[index]), cv2.IMREAD_GRAYSCALE)
            out[name] = cv2.resize(grey, (752, 480)) if grey.shape != (480, 752) else grey
        else:
            console.print(f"[yellow]{data / folder}: missing, frame skipped")
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--reps", type=int, default=30)
    parser.add_argument("--threshold", default="fixed", choices=["fixed", "adaptive"])
    parser.add_argument("--json", type=Path)
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    ours = ORBExtractor(ORBConfig(threshold=args.threshold))
    orb = cv2.ORB_create(1000)
    table = Table(title=f"ORB extraction, 752×480, single thread, median of {args.reps}")
    for col in (
        "frame",
        "ours ms",
        "cv2.ORB ms",
        "ratio",
        "coverage ours",
        "coverage cv2",
        "keypoints ours / cv2",
    ):
        table.add_column(col, justify="left" if col == "frame" else "right")
    results, failures = {}, []
    for name, image in frames(args.data).items():
        ours.extract(image)  # compile the kernels, warm the caches
        t_ours, t_cv = [], []
        for _ in track(range(args.reps), description=name, transient=True):
            start = time.perf_counter()
            feats = ours.extract(image)
            t_ours.append(time.perf_counter() - start)
            start = time.perf_counter()
            kps, _ = orb.detectAndCompute(image, None)
            t_cv.append(time.perf_counter() - start)
        cv_xy = cv2.KeyPoint_convert(kps) if kps else np.zeros((0, 2))
        r = {
            "ours_ms": 1e3 * float(np.median(t_ours)),
            "cv2_ms": 1e3 * float(np.median(t_cv)),
            "coverage_ours": coverage(feats.xy, image.shape),
            "coverage_cv2": coverage(cv_xy, image.shape),
            "keypoints_ours": len(feats),
            "keypoints_cv2": len(kps),
        }
        r["ratio"] = r["ours_ms"] / r["cv2_ms"]
        results[name] = r
        if r["ratio"] > 2.0 or r["coverage_ours"] < r["coverage_cv2"]:
            failures.append(
                f"{name}: {r['ratio']:.2f}× time, coverage {r['coverage_ours']:.3f}"
                f" vs {r['coverage_cv2']:.3f}"
            )
        table.add_row(
            name,
            f"{r['ours_ms']:.2f}",
            f"{r['cv2_ms']:.2f}",
            f"{r['ratio']:.2f}",
            f"{r['coverage_ours']:.3f}",
            f"{r['coverage_cv2']:.3f}",
            f"{r['keypoints_ours']} / {r['keypoints_cv2']}",
        )
    console.print(table)
    ratios = [r["ratio"] for r in results.values()]
    console.print(f"median ratio {np.median(ratios):.2f}×")
    for failure in failures:
        console.print(f"[red]gate failed: {failure}")
    if args.json:
        args.json.write_text(json.dumps({"frames": results, "failures": failures}, indent=2))
    return 1 if failures and args.check else 0


if __name__ == "__main__":
    sys.exit(main())
