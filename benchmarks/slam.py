"""Visual-odometry speed: frames per second, time per stage, ratio to cv2.ORB.

Cases, all 752×480 with the frames held in memory (so that reading PNGs or rendering is
not timed): monocular tracking over 120 frames of the rendered room; stereo tracking over
the 50 EuRoC V1_01 pairs from ../shared/data and over 120 pairs of the rendered stereo
room (`photo_room`, 5 cm baseline); ``orb`` and ``afe`` everywhere and ``learned`` on
stereo, each repeated ``--reps`` times (medians). Each run builds its odometry and warms
it up (as onboard does before the camera starts: JIT kernels, the network's first
inference) before the frames are timed; that start-up is reported beside (``startup_s``;
until session 25 it was in the frame rate: a third of ``learned``'s 50 EuRoC frames).
The anchor,
``cv2.ORB_create(1000).detectAndCompute`` on the same left frames (single-threaded), is
timed in the same run, over the same frames right before and right after each run of the
odometry, so that a change of the machine's speed (this shared 2-core machine's anchor
time moves between 5.4 and 10.7 ms within minutes) reaches both alike; each ratio is the
run's mean VO frame time over the mean of the two anchor passes around it (median over
the runs; until session 26's last run, the pass before only), and the
``learned``/``afe`` fps share is taken on those anchor-relative times. (Interleaving the
anchor frame by frame was tried: local BA, still running from the odometry's last
keyframe, then slows the anchor and flatters the ratio.) Stages:
rectification (stereo); features (front end, both images on two threads, and stereo
matching); tracking (search, pose, keyframes, local BA). The VO frame time of a gate is
the sum of the stages.

Gates: issue 5, ≥ 20 fps monocular end to end with ``afe`` and ``afe``'s overhead ≤ 10 %
of the frame time over ``orb``; issue 21, the stereo VO frame time with ``afe`` ≤ 4× the
anchor on EuRoC and on the rendered room, monocular ≤ 2.5×, ``learned`` ≥ 0.5× ``afe``'s
fps.
"""

import argparse
import functools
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
from aeroinspect.datasets.room import Room, loop_path, photo_room
from aeroinspect.enhance import to_grey
from aeroinspect.slam.system import run_mono, run_stereo

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
console = Console(width=120)


class FrameList(Sequence):
    """Frames held in memory, so that timing excludes reading or rendering them."""

    kind = "memory"

    def __init__(self, frames: list[Frame], rig: CameraRig | PinholeCamera) -> None:
        rig = rig if isinstance(rig, CameraRig) else CameraRig(rig)
        super().__init__(Path("<memory>"), rig, np.array([f.timestamp for f in frames]))
        self.frames = frames

    @classmethod
    def of(cls, sequence: Sequence, n: int | None = None) -> "FrameList":
        """The first ``n`` frames of a sequence, loaded now."""
        count = len(sequence) if n is None else min(n, len(sequence))
        return cls([sequence.frame(i) for i in range(count)], sequence.rig)

    def _load(self, index: int) -> Frame:
        return self.frames[index]


def anchor_seconds(greys: list[np.ndarray]) -> float:
    """Mean seconds of ``cv2.ORB_create(1000).detectAndCompute`` on the left frames."""
    orb = cv2.ORB_create(1000)
    start = time.perf_counter()
    for grey in greys:
        orb.detectAndCompute(grey, None)
    return (time.perf_counter() - start) / len(greys)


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


def timed(run, sequence: FrameList, frontend: str, reps: int) -> dict[str, float]:
    """Medians over ``reps`` runs of the mean time per frame, of each stage and of the
    anchor timed around each run, and of each run's VO frame time over its anchor."""
    totals: list[float] = []
    stages: dict[str, list[float]] = {}
    startup: list[float] = []
    anchor: list[float] = []
    ratio: list[float] = []
    greys = [to_grey(f.image) for f in sequence.frames]
    for _ in range(reps):
        before = anchor_seconds(greys)
        start = time.perf_counter()
        result = run(sequence, frontend, warm_up=True)
        totals.append(result.seconds / result.frames)  # the frames, after the warm-up
        startup.append(time.perf_counter() - start - result.seconds)
        anchor.append(1e3 * (before + anchor_seconds(greys)) / 2)  # around the run
        means = {
            k: float(np.mean([r[k] for r in result.stats]))
            for k in result.stats[0]
            if k.startswith("ms_")
        }
        for key, value in means.items():
            stages.setdefault(key, []).append(value)
        ratio.append(sum(means.values()) / anchor[-1])
    ms = 1e3 * float(np.median(totals))
    return {
        "fps": 1e3 / ms,
        "ms_per_frame": ms,
        "tracked": len(result.trajectory),
        "startup_s": float(np.median(startup)),
        "anchor_ms": float(np.median(anchor)),
        "vo_ratio_to_cv2_orb": float(np.median(ratio)),
        **{k: float(np.median(v)) for k, v in stages.items()},
    }


def _gate(text: str, ok: bool) -> str:
    return f"{text} → " + ("holds" if ok else "NOT met")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--keypoint-model", type=Path,
                        help="the learned front end's network (default: the shipped one; "
                        "src/aeroinspect/features/learned/weights/vessel-relu.onnx is the "
                        "faster ReLU form)")  # fmt: skip
    args = parser.parse_args()
    cv2.setNumThreads(1)
    frames, camera = room_frames(args.data)
    mono, stereo = ("orb", "afe"), ("orb", "afe", "learned")
    cases = {
        "mono (rendered room)": (run_mono, FrameList(frames, camera), mono),
        "stereo (EuRoC)": (
            run_stereo,
            FrameList.of(open_dataset(args.data / "euroc_v101_micro")),
            stereo,
        ),
        "stereo (rendered room)": (run_stereo, FrameList.of(photo_room(args.data), 120), stereo),
    }
    results: dict[str, dict] = {}
    table = Table(title=f"visual odometry at 752×480, median of {args.reps} runs")
    columns = ("case", "front end", "fps", "ms/frame", "anchor ms", "VO ms (×)",
               "stage shares (%)", "tracked")  # fmt: skip
    for col in columns:
        table.add_column(
            col, justify="left" if col in ("case", "front end", "stage shares (%)") else "right"
        )
    for case, (run, sequence, frontends) in cases.items():
        results[case] = {}
        for frontend in frontends:
            chosen = run
            if frontend == "learned" and args.keypoint_model is not None:
                chosen = functools.partial(run, keypoint_model=args.keypoint_model)
            r = timed(chosen, sequence, frontend, args.reps)
            stages = {k: v for k, v in r.items() if k.startswith("ms_") and k != "ms_per_frame"}
            r["ms_vo"] = sum(stages.values())
            results[case][frontend] = r
            shares = ", ".join(f"{k[3:]} {100 * v / r['ms_vo']:.0f}" for k, v in stages.items())
            table.add_row(
                case,
                frontend,
                f"{r['fps']:.1f}",
                f"{r['ms_per_frame']:.1f}",
                f"{r['anchor_ms']:.2f}",
                f"{r['ms_vo']:.1f} ({r['vo_ratio_to_cv2_orb']:.2f})",
                shares,
                f"{r['tracked']}/{len(sequence)}",
            )
        orb_r, afe_r = results[case]["orb"], results[case]["afe"]
        results[case]["afe_overhead"] = (
            afe_r["vo_ratio_to_cv2_orb"] / orb_r["vo_ratio_to_cv2_orb"] - 1
        )
    console.print(table)
    for case, r in results.items():
        runs = {k: v for k, v in r.items() if isinstance(v, dict)}
        startup = ", ".join(f"{k} {v['startup_s']:.2f} s" for k, v in runs.items())
        console.print(
            f"{case}: afe overhead over orb {100 * r['afe_overhead']:+.1f} % of the "
            f"anchor-relative frame time; start-up (build, warm-up) {startup}"
        )
    m = results["mono (rendered room)"]
    fps, overhead, ratio = m["afe"]["fps"], m["afe_overhead"], m["afe"]["vo_ratio_to_cv2_orb"]
    lines = [
        _gate(f"issue 5, ≥ 20 fps monocular with afe: {fps:.1f} fps", fps >= 20),
        _gate(f"issue 5, afe overhead ≤ 10 %: {100 * overhead:+.1f} %", overhead <= 0.10),
        _gate(f"issue 21, monocular afe ≤ 2.5× cv2.ORB: {ratio:.2f}×", ratio <= 2.5),
    ]
    for case in ("stereo (EuRoC)", "stereo (rendered room)"):
        afe, learned = results[case]["afe"], results[case]["learned"]
        vo = afe["vo_ratio_to_cv2_orb"]
        text = f"issue 21, {case} afe VO frame ≤ 4× cv2.ORB: {vo:.2f}× ({afe['ms_vo']:.1f} ms)"
        lines.append(_gate(text, vo <= 4.0))
        share = afe["vo_ratio_to_cv2_orb"] / learned["vo_ratio_to_cv2_orb"]
        text = (
            f"issue 21, {case} learned ≥ 0.5× afe's fps: {share:.2f}× on anchor-relative "
            f"times ({learned['fps']:.1f} against {afe['fps']:.1f} fps)"
        )
        lines.append(_gate(text, share >= 0.5))
    for line in lines:
        console.print(line)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
