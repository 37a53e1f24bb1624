"""Speed of every enhancement method, and of the temporal curve reuse, against anchors.

1. Milliseconds per 752×480 grey frame for each method, single-threaded OpenCV, median
   over ``--reps`` repetitions (methods interleaved, so machine noise hits all alike), each
   as a ratio to ``cv2.equalizeHist`` timed in the same loop. Two frames: a real EuRoC
   V1_01 frame from ../shared/data (when present) and a generated dark vessel frame.
2. ``VideoEnhancer`` (AGCWD, entropy gate 0.05 nats) on a defined 300-frame sequence —
   the frame's mean brightness drifts linearly from 100 to 20, Gaussian noise σ = 2,
   seed 0 (``aeroinspect.datasets.synthetic.darkening_sequence``) — against AGCWD
   recomputed on every frame: recompute rate, the fraction of pixels within 3 grey levels
   of per-frame AGCWD, and the time ratio (median over passes) in two regimes:
   *pipeline* (gated) — each frame is first written into a camera buffer, as a driver or
   decoder does, so it is in cache when enhanced, and both methods run on it in
   alternating order; *memory-bound* (reported) — the 300 frames (108 MB) are streamed from
   a list, so every frame comes from far memory and the one unavoidable read-and-write pass
   of the lookup dominates both methods. The thesis-literal reuse (no brightness
   compensation) is reported beside it.

Gates (issue 2): AFE ≤ 5× and AGCWD ≤ 2× equalizeHist; VideoEnhancer recomputes on
≤ 15 % of frames, takes ≤ 0.8× the time, and is within 3 grey levels on ≥ 99 % of pixels.
``--check`` exits 1 when one fails.
"""

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
from rich.console import Console
from rich.progress import track
from rich.table import Table

from aeroinspect.datasets.synthetic import dark_frame, darkening_sequence, inspection_scene
from aeroinspect.enhance import METHODS, VideoEnhancer, agcwd

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
GATES = {"afe": 5.0, "agcwd": 2.0}
console = Console(width=120)


def load_frames(data: Path) -> dict[str, np.ndarray]:
    frames = {"synthetic dark": dark_frame(inspection_scene(480, 752, seed=0), seed=0)}
    euroc = sorted((data / "euroc_v101_micro/mav0/cam0/data").glob("*.png"))
    if euroc:
        frames["EuRoC V1_01 cam0"] = cv2.imread(str(euroc[0]), cv2.IMREAD_GRAYSCALE)
    else:
        console.print(f"[yellow]no EuRoC frames under {data}: real-frame timing skipped")
    return frames


def time_methods(frame: np.ndarray, reps: int) -> dict[str, float]:
    """Median seconds per call of every method and of cv2.equalizeHist, interleaved."""
    calls = {"equalizeHist": cv2.equalizeHist}
    for name, entry in METHODS.items():
        config = entry.config_type()
        calls[name] = lambda img, fn=entry.fn, cfg=config: fn(img, cfg)
    samples: dict[str, list[float]] = {name: [] for name in calls}
    for _ in track(range(reps), description="timing methods", transient=True):
        for name, call in calls.items():
            start = time.perf_counter()
            call(frame)
            samples[name].append(time.perf_counter() - start)
    return {name: float(np.median(s)) for name, s in samples.items()}


def stream_seconds(frames: list[np.ndarray], enhancer: Callable[[np.ndarray], object]) -> float:
    """Memory-bound regime: enhance a 108 MB list of frames in order, dropping each output."""
    start = time.perf_counter()
    for frame in frames:
        enhancer(frame)
    return time.perf_counter() - start


def pipeline_seconds(frames: list[np.ndarray], video: VideoEnhancer) -> tuple[float, float]:
    """Pipeline regime: each frame is first written into a camera buffer (as a driver or
    decoder does), then enhanced by per-frame AGCWD and by ``video``, in alternating order.
    Returns the total seconds of (per-frame AGCWD, video)."""
    buffer = np.empty_like(frames[0])
    totals = [0.0, 0.0]
    calls = (agcwd, video)
    for i, frame in enumerate(frames):
        np.copyto(buffer, frame)
        for which in (0, 1) if i % 2 else (1, 0):
            start = time.perf_counter()
            calls[which](buffer)
            totals[which] += time.perf_counter() - start
    return totals[0], totals[1]


def within3(frames: list[np.ndarray], compensate: bool) -> tuple[float, int]:
    """Fraction of pixels within 3 grey levels of per-frame AGCWD, and the recompute count."""
    video = VideoEnhancer("agcwd", compensate=compensate)
    close = [float(np.mean(np.abs(video(f).astype(np.int16) - agcwd(f)) <= 3)) for f in frames]
    return float(np.mean(close)), video.recomputes


def video_benchmark(base: np.ndarray, passes: int) -> dict[str, float]:
    frames = list(
        darkening_sequence(base, frames=300, start_mean=100, end_mean=20, noise_sigma=2.0, seed=0)
    )
    pipeline, literal, memory = [], [], []
    for _ in track(range(passes), description="video passes", transient=True):
        per_frame, reuse = pipeline_seconds(frames, VideoEnhancer("agcwd"))
        pipeline.append(reuse / per_frame)
        per_frame, reuse = pipeline_seconds(frames, VideoEnhancer("agcwd", compensate=False))
        literal.append(reuse / per_frame)
        memory.append(
            stream_seconds(frames, VideoEnhancer("agcwd")) / stream_seconds(frames, agcwd)
        )
    close, recomputes = within3(frames, compensate=True)
    literal_close, literal_recomputes = within3(frames, compensate=False)
    n = len(frames)
    return {
        "frames": n,
        "time_ratio": float(np.median(pipeline)),
        "memory_bound_time_ratio": float(np.median(memory)),
        "recompute_rate": recomputes / n,
        "within3": close,
        "literal_time_ratio": float(np.median(literal)),
        "literal_recompute_rate": literal_recomputes / n,
        "literal_within3": literal_close,
    }


def video_gates(v: dict[str, float]) -> list[str]:
    failures = []
    if v["recompute_rate"] > 0.15:
        failures.append(f"recompute rate {v['recompute_rate']:.3f} > 0.15")
    if v["time_ratio"] > 0.8:
        failures.append(f"time ratio {v['time_ratio']:.3f} > 0.8")
    if v["within3"] < 0.99:
        failures.append(f"within-3 fraction {v['within3']:.4f} < 0.99")
    return failures


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="shared data root")
    parser.add_argument("--reps", type=int, default=300, help="timing repetitions (>= 200)")
    parser.add_argument("--passes", type=int, default=9, help="passes over the video")
    parser.add_argument("--json", type=Path, help="write the numbers as JSON")
    parser.add_argument("--check", action="store_true", help="exit 1 if a gate fails")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    failures: list[str] = []
    results: dict[str, object] = {"threads": 1, "reps": args.reps, "frames": {}, "video": {}}

    for label, frame in load_frames(args.data).items():
        times = time_methods(frame, args.reps)
        anchor = times["equalizeHist"]
        table = Table(title=f"{label} {frame.shape[1]}×{frame.shape[0]}: median of {args.reps}")
        for col in ("method", "ms / frame", "× equalizeHist", "gate"):
            table.add_column(col, justify="left" if col == "method" else "right")
        for name, seconds in times.items():
            ratio = seconds / anchor
            gate = GATES.get(name)
            verdict = "" if gate is None else ("ok" if ratio <= gate else "FAIL") + f" ≤ {gate}"
            if gate is not None and ratio > gate:
                failures.append(f"{label}: {name} {ratio:.2f}× > {gate}×")
            table.add_row(name, f"{1e3 * seconds:.3f}", f"{ratio:.2f}", verdict)
        console.print(table)
        results["frames"][label] = {
            n: {"ms": 1e3 * s, "ratio": s / anchor} for n, s in times.items()
        }

    bases = {"generated scene": inspection_scene(480, 752, seed=0)}
    euroc = sorted((args.data / "euroc_v101_micro/mav0/cam0/data").glob("*.png"))
    if euroc:
        bases["EuRoC V1_01 cam0"] = cv2.imread(str(euroc[0]), cv2.IMREAD_GRAYSCALE)
    table = Table(title="VideoEnhancer (AGCWD) vs per-frame AGCWD: 300 frames, mean 100 → 20")
    for col in ("base", "variant", "recomputes", "× time", "× time mem-bound", "within 3"):
        table.add_column(col, justify="left" if col in ("base", "variant") else "right")
    for label, base in bases.items():
        v = video_benchmark(base, args.passes)
        results["video"][label] = v
        failures += [f"video on {label}: {f}" for f in video_gates(v)]
        table.add_row(
            label,
            "reuse, compensated",
            f"{100 * v['recompute_rate']:.1f} %",
            f"{v['time_ratio']:.2f}",
            f"{v['memory_bound_time_ratio']:.2f}",
            f"{100 * v['within3']:.2f} %",
        )
        table.add_row(
            "",
            "thesis-literal",
            f"{100 * v['literal_recompute_rate']:.1f} %",
            f"{v['literal_time_ratio']:.2f}",
            "",
            f"{100 * v['literal_within3']:.2f} %",
        )
    console.print(table)

    results["failures"] = failures
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    for failure in failures:
        console.print(f"[red]gate failed: {failure}")
    if not failures:
        console.print("all gates hold")
    return 1 if failures and args.check else 0


if __name__ == "__main__":
    sys.exit(main())
