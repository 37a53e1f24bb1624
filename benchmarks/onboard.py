"""Onboard pipeline speed on this machine: the sustainable frame rate and the latency of
the whole runtime (capture → enhancement + stereo VO → MAVLink, with AMCD and its crop
classifier in ONNX Runtime at 5 Hz, as ``aeroinspect onboard --detect`` runs them, and
the recording off; ``--no-classifier``: AMCD alone), against its anchor — the same
odometry run serially over the same frames in the same process, with no detector and no
threads.

For each sequence (frames held in memory, as a camera driver delivers them):
1. anchor: serial odometry frames per second;
2. real time (the sequence's own 20 Hz): drops, tracking losses, end-to-end latency median
   and p95, and issue 21's bound: p95 ≤ the serial odometry's p95 frame time + one frame
   period;
3. the sustainable rate: the frames processed per second while a replay faster than both
   the camera and the serial odometry (1.5 × the anchor's rate) has the rest dropped (at
   the camera's own rate it cannot show more than the camera gives);
   the ``--reps`` floods (3) alternate with serial passes, one before the first and one
   after each, and each flood's ratio is to the mean of the passes either side of it; the
   ratio is the median of those (this shared 2-core machine's speed moves by ±20 % within
   minutes: a ratio of a block of serial passes to a later block of floods carried that
   drift, and until session 29 each flood was paired with the pass before it only);
4. 0.9 × the sustainable rate: the drops, which should be none.
"""

import argparse
import itertools
import json
import tempfile
import threading
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from aeroinspect.datasets.base import Frame, Sequence
from aeroinspect.datasets.detect import open_dataset
from aeroinspect.datasets.room import Room, RoomSequence, default_textures, loop_path
from aeroinspect.detect import BUILTIN_CLASSIFIER_ONNX
from aeroinspect.detect.deploy import OnnxDetector, export_onnx
from aeroinspect.detect.train import load_model
from aeroinspect.onboard.pipeline import Onboard, OnboardConfig
from aeroinspect.onboard.sources import ReplaySource
from aeroinspect.slam.system import VisualOdometry

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
WEIGHTS = Path(__file__).resolve().parents[1] / "src/aeroinspect/detect/weights/amcd_synth.pt"


class InMemory(Sequence):
    """Frames decoded once, replayed from memory; ``repeat`` plays them several times."""

    kind = "memory"

    def __init__(self, source: Sequence, repeat: int = 1, name: str = "") -> None:
        self.frames = [source.frame(i) for i in range(len(source))]
        t = source.timestamps
        step = float(np.median(np.diff(t)))
        stamps = np.concatenate([t - t[0] + k * (t[-1] - t[0] + step) for k in range(repeat)])
        super().__init__(Path(name or str(source.path)), source.rig, stamps)

    def _load(self, index: int) -> Frame:
        f = self.frames[index % len(self.frames)]
        return Frame(index, float(self.timestamps[index]), f.image, f.right)


def anchor(seq: Sequence, frontend: str) -> tuple[float, float]:
    """Serial odometry over the frames: frames per second and the p95 frame time (ms)."""
    import time

    times = []
    with VisualOdometry(seq.rig, frontend) as vo:
        # the pipeline's warm-up (until session 28 a throwaway odometry's first frame: the
        # timed one then started its right-image process and built tracking's kernels
        # inside the clock, a slower anchor that flattered the ratio)
        vo.warm_up()
        start = time.perf_counter()
        for i in range(len(seq)):
            t0 = time.perf_counter()
            vo.process(seq.frame(i))
            times.append(time.perf_counter() - t0)
        total = time.perf_counter() - start
    return len(seq) / total, 1e3 * float(np.percentile(times, 95))


def pipeline(
    seq: Sequence, speed: float, frontend: str, detector: OnnxDetector, pipelined: bool = True
) -> dict:
    config = OnboardConfig(frontend=frontend, detect_rate=5.0, pipelined=pipelined)
    return Onboard(ReplaySource(seq, speed), config, detector=detector).run(threading.Event())


def sequences(data: Path) -> dict[str, Sequence]:
    out = {"EuRoC V1_01 micro ×4 (still)": InMemory(open_dataset(data / "euroc_v101_micro"), 4)}
    t, poses = loop_path(frames=300, rate=20.0, yaw_total=np.pi)
    from aeroinspect.camera import PinholeCamera

    cam = PinholeCamera(376.0, 376.0, 376.0, 240.0, (752, 480))
    room = RoomSequence(Room(default_textures(data)), cam, 0.05, t, poses)
    out["rendered room, 300 frames (moving)"] = InMemory(room, 1, "room")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frontend", default="afe")
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--reps", type=int, default=3,
                        help="serial passes and floods per sequence (medians)")  # fmt: skip
    parser.add_argument("--json", type=Path, help="write the results here")
    parser.add_argument("--odometry", choices=("pipelined", "one-thread"), default="pipelined",
                        help="the runtime's odometry: features and tracking in two threads, "
                        "or one after the other in one (OnboardConfig.pipelined)")  # fmt: skip
    parser.add_argument("--no-classifier", action="store_true",
                        help="AMCD alone, without its second stage")  # fmt: skip
    args = parser.parse_args()
    piped = args.odometry == "pipelined"
    console = Console(width=160)
    with tempfile.TemporaryDirectory() as tmp:
        onnx = Path(tmp) / "amcd.onnx"
        export_onnx(load_model(WEIGHTS), onnx)
        second = None if args.no_classifier else BUILTIN_CLASSIFIER_ONNX
        detector = OnnxDetector(onnx, threads=1, classifier=second)
        amcd = "AMCD" if args.no_classifier else "AMCD + classifier"
        table = Table(title=f"onboard pipeline ({args.frontend}, {amcd} at 5 Hz, {args.odometry} "
                            "odometry), 2 cores")  # fmt: skip
        for col in ("sequence", "anchor: serial VO fps", "sustainable fps", "ratio",
                    "real time: drops", "losses", "e2e median / p95 ms", "bound ms",
                    "drops at 0.9× sustainable", "losses "):  # fmt: skip
            table.add_column(col, justify="left" if col == "sequence" else "right")
        results: dict[str, dict] = {}
        for name, seq in sequences(args.data).items():
            rate = 1.0 / float(np.median(np.diff(seq.timestamps)))
            passes, floods = [anchor(seq, args.frontend)], []
            for _ in range(args.reps):  # each flood between two serial passes
                speed = max(1.0, 1.5 * passes[-1][0] / rate)
                floods.append(pipeline(seq, speed, args.frontend, detector, piped))
                passes.append(anchor(seq, args.frontend))
            around = [(a + b) / 2 for (a, _), (b, _) in itertools.pairwise(passes)]
            fps = float(np.median(around))
            p95 = float(np.median([q for _, q in passes]))
            rates = [f["processed_fps"] for f in floods]
            ratios = [r / f for r, f in zip(rates, around, strict=True)]
            flood = floods[int(np.argsort(rates)[len(rates) // 2])]  # the median flood
            sustainable = flood["processed_fps"]
            slow = pipeline(seq, 0.9 * sustainable / rate, args.frontend, detector, piped)
            real = pipeline(seq, 1.0, args.frontend, detector, piped)
            e2e = real["latency_ms"]["end_to_end"]
            bound = p95 + 1e3 / rate
            results[name] = {
                "odometry": args.odometry,
                "anchor_fps": round(fps, 2),
                "anchor_p95_ms": round(p95, 1),
                "sustainable_fps": round(sustainable, 2),
                "flood_fps_each": [round(r, 2) for r in rates],
                "anchor_fps_each": [round(f, 2) for f, _ in passes],
                "anchor_fps_around_each": [round(f, 2) for f in around],
                "ratio": round(float(np.median(ratios)), 3),
                "ratio_each": [round(r, 3) for r in ratios],
                "flood_fps_in": round(flood["frames_in"] / flood["seconds"], 2),
                "flood_dropped": flood["dropped"],
                "real_time_dropped": real["dropped"],
                "real_time_dropped_frames": real["dropped_frames"],
                "frames": real["frames_in"],
                "e2e_median_ms": round(e2e["median"], 1),
                "e2e_p95_ms": round(e2e["p95"], 1),
                "bound_ms": round(bound, 1),
                "within_bound": e2e["p95"] <= bound,
                "dropped_at_0.9x": slow["dropped"],
                "dropped_at_0.9x_frames": slow["dropped_frames"],
            }
            table.add_row(
                name, f"{fps:.1f}", f"{sustainable:.1f}", f"{np.median(ratios):.2f}",
                f"{real['dropped']}/{real['frames_in']}", str(len(real["losses"])),
                f"{e2e['median']:.0f} / {e2e['p95']:.0f}", f"{bound:.0f}",
                f"{slow['dropped']}/{slow['frames_in']}", str(len(slow["losses"])),
            )  # fmt: skip
        console.print(table)
        for name, row in results.items():
            console.print(f"{name}: {json.dumps(row)}")
        if args.json:
            args.json.write_text(json.dumps(results, indent=2))
        console.print(
            "ratio = sustainable pipeline rate / serial odometry rate (anchor); issue 21: "
            "ratio ≥ 0.9, no drops at 0.9× sustainable, e2e p95 ≤ bound = the anchor's p95 "
            "frame time + one frame period"
        )


if __name__ == "__main__":
    main()
