"""Onboard soak test: a long real-time replay (the rendered room, a closed loop flown over
and over at 20 Hz, AMCD at 5 Hz, recording off) through the onboard runtime, to show
whether it holds over a flight: resident memory (this process and its workers) after the
warm-up against the end, and the end-to-end latency and drops per window, first against
last. Its anchor is the same run's first window after the warm-up.

Issue 26: a 30-minute replay (``--minutes 30``), resident memory growth ≤ 5 % after the
warm-up, no latency creep (the last window's p95 against the first's). Writes a plot of
memory and latency against time (``--plot``) and the numbers (``--json``)."""

import argparse
import itertools
import json
import os
import tempfile
import threading
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from rich.console import Console

from aeroinspect.camera import PinholeCamera
from aeroinspect.datasets.base import Frame, Sequence
from aeroinspect.datasets.room import Room, RoomSequence, default_textures, loop_path
from aeroinspect.detect.deploy import OnnxDetector, export_onnx
from aeroinspect.detect.train import load_model
from aeroinspect.onboard.pipeline import Onboard, OnboardConfig
from aeroinspect.onboard.sources import ReplaySource

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
WEIGHTS = Path(__file__).resolve().parents[1] / "src/aeroinspect/detect/weights/amcd_synth.pt"


class Looped(Sequence):
    """One closed loop of rendered frames, replayed ``laps`` times with running stamps."""

    kind = "memory"

    def __init__(self, loop: Sequence, laps: int) -> None:
        self.loop = [loop.frame(i) for i in range(len(loop))]
        step = float(np.median(np.diff(loop.timestamps)))
        stamps = np.arange(len(self.loop) * laps) * step
        super().__init__(Path("room-loop"), loop.rig, stamps)

    def _load(self, index: int) -> Frame:
        f = self.loop[index % len(self.loop)]
        return Frame(index, float(self.timestamps[index]), f.image, f.right)


def closed_loop(data: Path, frames: int) -> Sequence:
    """The benchmarks' room, once round a full ellipse (the last pose leads to the first
    as every pose to the next, so that laps join without a jump)."""
    t, poses = loop_path(frames=frames + 1, rate=20.0, yaw_total=2 * np.pi)
    cam = PinholeCamera(376.0, 376.0, 376.0, 240.0, (752, 480))
    return RoomSequence(Room(default_textures(data)), cam, 0.05, t[:frames], poses[:frames])


def resident_mb(pid: int) -> float:
    """VmRSS of ``pid`` and of its children (the right-image and detector workers)."""
    total = 0.0
    pids = [pid]
    children = Path(f"/proc/{pid}/task/{pid}/children")
    if children.is_file():
        pids += [int(p) for p in children.read_text().split()]
    for p in pids:
        status = Path(f"/proc/{p}/status")
        if status.is_file():
            for line in status.read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += float(line.split()[1]) / 1024
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--warm-up", type=float, default=60.0, help="seconds left out")
    parser.add_argument("--window", type=float, default=60.0, help="seconds a window")
    parser.add_argument("--frontend", default="afe")
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--plot", type=Path, default=Path("out/soak.png"))
    args = parser.parse_args()
    console = Console(width=120)
    loop = closed_loop(args.data, 600)  # 30 s a lap at 20 Hz
    laps = int(np.ceil(args.minutes * 60 / 30.0))
    seq = Looped(loop, laps)
    memory: list[tuple[float, float]] = []
    began = time.monotonic()

    def sample(status: dict) -> None:
        memory.append((time.monotonic() - began, resident_mb(os.getpid())))
        console.log(f"{memory[-1][0]:7.0f} s  {memory[-1][1]:7.1f} MB  "
                    f"frames {status['frames_in']}  dropped {status['dropped']}")  # fmt: skip

    with tempfile.TemporaryDirectory() as tmp:
        onnx = Path(tmp) / "amcd.onnx"
        export_onnx(load_model(WEIGHTS), onnx)
        config = OnboardConfig(frontend=args.frontend, detect_rate=5.0,
                               duration=args.minutes * 60)  # fmt: skip
        onboard = Onboard(ReplaySource(seq, 1.0), config, detector=OnnxDetector(onnx, 1))
        began = time.monotonic()
        summary = onboard.run(threading.Event(), sample, status_every=10.0)
    stats = onboard.stats
    t = np.array([r["timestamp"] for r in stats])
    e2e = np.array([r["ms_e2e"] for r in stats])
    edges = np.arange(args.warm_up, t[-1] + 1e-9, args.window)
    windows = []
    for a, b in itertools.pairwise(edges):
        inside = (t >= a) & (t < b)
        if inside.sum() >= 10:
            windows.append({"from_s": float(a), "processed": int(inside.sum()),
                            "e2e_median_ms": float(np.median(e2e[inside])),
                            "e2e_p95_ms": float(np.percentile(e2e[inside], 95))})  # fmt: skip
    after = [m for s, m in memory if s >= args.warm_up]
    growth = (after[-1] / after[0] - 1.0) if len(after) >= 2 else None
    creep = windows[-1]["e2e_p95_ms"] / windows[0]["e2e_p95_ms"] if len(windows) >= 2 else None
    result = {
        "minutes": args.minutes, "frames_in": summary["frames_in"],
        "processed": summary["processed"], "dropped": summary["dropped"],
        "losses": summary["losses"], "resets": summary["resets"],
        "events": summary["events"], "detector_runs": summary["detector_runs"],
        "resident_mb_after_warm_up": after[0] if after else None,
        "resident_mb_end": after[-1] if after else None,
        "resident_growth": growth,
        "e2e_p95_first_window_ms": windows[0]["e2e_p95_ms"] if windows else None,
        "e2e_p95_last_window_ms": windows[-1]["e2e_p95_ms"] if windows else None,
        "e2e_p95_last_over_first": creep, "windows": windows, "memory": memory,
    }  # fmt: skip
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ax1.plot([s for s, _ in memory], [m for _, m in memory], "C0")
    ax1.axvline(args.warm_up, color="k", lw=0.8, ls="--")
    ax1.set_ylabel("resident memory [MB]")
    ax1.grid(alpha=0.3)
    mids = [w["from_s"] + args.window / 2 for w in windows]
    ax2.plot(mids, [w["e2e_p95_ms"] for w in windows], "C1o-", label="p95")
    ax2.plot(mids, [w["e2e_median_ms"] for w in windows], "C2o-", label="median")
    ax2.set_ylabel("end-to-end latency [ms]")
    ax2.set_xlabel("time [s]")
    ax2.legend()
    ax2.grid(alpha=0.3)
    fig.suptitle(f"onboard soak: {args.minutes:g} min at 20 Hz, {args.frontend}, AMCD at 5 Hz")
    fig.tight_layout()
    args.plot.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.plot, dpi=100)
    console.print({k: v for k, v in result.items() if k not in ("windows", "memory")})
    if growth is not None and creep is not None:
        console.print(
            f"issue 26: resident memory growth after the warm-up {100 * growth:+.1f} % "
            f"({'holds' if growth <= 0.05 else 'NOT met'}, ≤ 5 %); e2e p95 last / first "
            f"window {creep:.2f}× ({windows[0]['e2e_p95_ms']:.1f} → "
            f"{windows[-1]['e2e_p95_ms']:.1f} ms); drops {summary['dropped']} / "
            f"{summary['frames_in']}; plot {args.plot}"
        )
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
