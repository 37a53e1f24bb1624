"""Visual-odometry speed: frames per second, time per stage, ratio to cv2.ORB.

Monocular tracking over 120 frames of the rendered room (752×480, moving camera, frames
rendered beforehand and held in memory) and stereo tracking over the 50 EuRoC V1_01 pairs
from ../shared/data (752×480), for the ``orb`` and ``afe`` front ends, repeated ``--reps``
times (medians). The anchor, ``cv2.ORB_create(1000).detectAndCompute`` on the same left
frames, is timed in the same run. Stages: rectification (stereo); features (front end,
and stereo matching); tracking (search, pose, keyframes, local bundle adjustment).

Gates (issue 5): ≥ 20 fps monocular end to end with ``afe``; ``afe``'s overhead ≤ 10 % of
the frame time over ``orb``.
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

from aeroinspect.camera import CameraRig, PinholeCamera
from aeroinspect.datasets.base import Frame, Sequence
from aeroinspect.datasets.detect import open_dataset
from aeroinspect.datasets.room import Room, loop_path
from aeroinspect.enhance import to_grey
from aeroinspect.slam.system import run_mono, run_stereo

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
console = Console(width=120)


class FrameList(Sequence):
    """Frames held in memory, so that timing excludes reading or rendering them."""

    kind = "memory"

    def __init__(self, frames: list[Frame], camera: PinholeCamera) -> None:
        super().__init__(
            Path("<memory>"), CameraRig(camera), np.array([f.timestamp for f in frames])
        )
        self.frames = frames

    def _load(self, index: int) -> Frame:
        return self.frames[index]


def room_frames(data: Path, n: int = 120) -> tuple[list[Frame], PinholeCamera]:
    names = (
        "lowlight_lime_real/images",
        "tum_rgbd_snippets/fr2_desk_10hz_20f/rgb",
        "kitti_odom_snippets/KITTI_sequence_1/image_l",
        "euroc_v101_micro/mav0/cam0/data",
    )
    textures = [
        cv2.equalizeHist(cv2.imread(str(sorted((data / d).glob("*.png"))[0]), 0)) for d in names
    ]
    camera = PinholeCamera(376.0, 376.0, 376.0, 240.0, (752, 480))
    room = Room(textures)
    t, poses = loop_path(frames=n, yaw_total=np.pi * n / 300)
    return [
        Frame(i, float(t[i]), room.render(camera.K, camera.size, poses[i])) for i in range(n)
    ], camera


def timed(run, sequence, frontend: str, reps: int) -> dict[str, float]:
    totals: list[float] = []
    stages: dict[str, list[float]] = {}
    for _ in range(reps):
        start = time.perf_counter()
        result = run(sequence, frontend)
        totals.append((time.perf_counter() - start) / result.frames)
        for key in (k for k in result.stats[0] if k.startswith("ms_")):
            stages.setdefault(key, []).append(float(np.mean([r[key] for r in result.stats])))
    ms = 1e3 * float(np.median(totals))
    return {
        "fps": 1e3 / ms,
        "ms_per_frame": ms,
        "tracked": len(result.trajectory),
        **{k: float(np.median(v)) for k, v in stages.items()},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    frames, camera = room_frames(args.data)
    cases = {
        "mono (rendered room)": (run_mono, FrameList(frames, camera), [f.image for f in frames]),
        "stereo (EuRoC)": (run_stereo, open_dataset(args.data / "euroc_v101_micro"), None),
    }
    orb = cv2.ORB_create(1000)
    results: dict[str, dict] = {}
    table = Table(title=f"visual odometry at 752×480, median of {args.reps} runs")
    for col in ("case", "front end", "fps", "ms/frame", "× cv2.ORB", "stage shares (%)", "tracked"):
        table.add_column(
            col, justify="left" if col in ("case", "front end", "stage shares (%)") else "right"
        )
    for case, (run, sequence, lefts) in cases.items():
        lefts = lefts or [to_grey(f.image) for f in sequence]
        anchor = []
        for _ in range(args.reps):
            start = time.perf_counter()
            for image in lefts:
                orb.detectAndCompute(image, None)
            anchor.append((time.perf_counter() - start) / len(lefts))
        anchor_ms = 1e3 * float(np.median(anchor))
        results[case] = {"anchor_ms": anchor_ms}
        for frontend in ("orb", "afe"):
            r = timed(run, sequence, frontend, args.reps)
            r["ratio_to_cv2_orb"] = r["ms_per_frame"] / anchor_ms
            results[case][frontend] = r
            stages = {k: v for k, v in r.items() if k.startswith("ms_") and k != "ms_per_frame"}
            total = sum(stages.values())
            shares = ", ".join(f"{k[3:]} {100 * v / total:.0f}" for k, v in stages.items())
            table.add_row(
                case,
                frontend,
                f"{r['fps']:.1f}",
                f"{r['ms_per_frame']:.1f}",
                f"{r['ratio_to_cv2_orb']:.1f}",
                shares,
                f"{r['tracked']}/{len(sequence)}",
            )
        results[case]["afe_overhead"] = (
            results[case]["afe"]["ms_per_frame"] / results[case]["orb"]["ms_per_frame"] - 1
        )
    console.print(table)
    for case, r in results.items():
        console.print(
            f"{case}: cv2.ORB anchor {r['anchor_ms']:.2f} ms/frame; afe overhead over "
            f"orb {100 * r['afe_overhead']:+.1f} % of frame time"
        )
    mono = results["mono (rendered room)"]
    console.print(
        f"gate ≥ 20 fps monocular with afe: {mono['afe']['fps']:.1f} fps → "
        + ("holds" if mono["afe"]["fps"] >= 20 else "NOT met")
    )
    console.print(
        f"gate afe overhead ≤ 10 %: {100 * mono['afe_overhead']:+.1f} % → "
        + ("holds" if mono["afe_overhead"] <= 0.10 else "NOT met")
    )
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
