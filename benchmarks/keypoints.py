"""Learned keypoint network cost at 240×320: parameters, FLOPs (torch.utils.flop_counter,
deformable convolutions included) and ONNX Runtime frames per second with 2 threads —
ours against SuperPoint's architecture (the anchor), exported and timed in the same run.
Times are the median of ``--runs`` single-image runs after 3 warm-up runs."""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch
from rich.console import Console
from rich.table import Table

from aeroinspect.features.learned import LightKeypointNet, SuperPointNet, flops, parameters


def onnx_fps(model: torch.nn.Module, path: Path, runs: int, threads: int) -> float:
    x = torch.rand(1, 1, 240, 320, generator=torch.Generator().manual_seed(0))
    torch.onnx.export(model.eval(), (x,), str(path), input_names=["image"],
                      output_names=["semi", "desc"], opset_version=19, dynamo=True,
                      external_data=False)  # fmt: skip
    opts = ort.SessionOptions()
    opts.intra_op_num_threads, opts.inter_op_num_threads = threads, 1
    session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    feed = {"image": x.numpy()}
    for _ in range(3):
        session.run(None, feed)
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        session.run(None, feed)
        times.append(time.perf_counter() - start)
    return 1.0 / float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, net in (("ours", LightKeypointNet()), ("SuperPoint arch.", SuperPointNet())):
            f, _ = flops(net)
            fps = onnx_fps(net, Path(tmp) / f"{len(rows)}.onnx", args.runs, args.threads)
            rows[name] = (parameters(net), f / 1e9, fps)
    table = Table(title=f"keypoint networks at 240×320, ONNX Runtime, {args.threads} threads")
    for col in ("network", "parameters", "GFLOPs", "FPS"):
        table.add_column(col, justify="left" if col == "network" else "right")
    for name, (p, g, fps) in rows.items():
        table.add_row(name, f"{p:,}", f"{g:.2f}", f"{fps:.1f}")
    (p0, g0, f0), (p1, g1, f1) = rows.values()
    Console().print(table)
    Console().print(f"ours / SuperPoint: parameters {p0 / p1:.3f}, FLOPs {g0 / g1:.3f} "
                    f"(gate ≤ 0.25), speed {f0 / f1:.2f}× (ours ≥ 30 fps: "
                    f"{'holds' if f0 >= 30 else 'not met'})")  # fmt: skip


if __name__ == "__main__":
    main()
