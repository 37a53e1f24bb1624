"""AMCD against Ultralytics YOLOv8n on the same data, the same input size (320) and the
same wall-clock training budget on this CPU, both scored by our evaluator (torchmetrics,
pycocotools backend): mAP@0.5, epochs reached, parameters, ONNX size, and ONNX Runtime FPS
(2 threads, batch 1, 320×320) with and without NMS. The two train at the same time, one
core each (each process pinned to its own CPU), so that the machine's load falls on both
alike; ``--one-at-a-time`` trains them one after the other on two threads each.

YOLOv8n runs in its own virtualenv (Ultralytics replaces opencv-python-headless), built
from ``yolov8n.yaml`` with no pretrained weights; create it with ``make bench-detect-env``.

Datasets: NEU-DET (../shared/data/neu_det_steel; a fixed stratified 80/20 split of our own,
seed 0) and rust_yolo_100 (its own train/val). AMCD's anchors come from k-means on each
dataset's train boxes (``--anchors auto``, the default; YOLOv8n is anchor-free), or are
SPEC's nine (``--anchors default``). Gates (issue 22, at ``--budget 3600``): AMCD's mean
mAP ≥ YOLOv8n's on NEU-DET (and ≥ 0.60), ≥ 2× its FPS without NMS, and an ONNX model
≤ 6.1 MB.

    python benchmarks/detect.py --datasets neu --budget 3600 --seeds 0 --json OUT.json
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from aeroinspect.detect.data import load_dataset, load_sample
from aeroinspect.detect.deploy import export_onnx, session
from aeroinspect.detect.evaluate import Evaluator, postprocess
from aeroinspect.detect.train import Loader, TrainConfig, evaluate, load_model, train

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
console = Console(width=120)


def neu_split(root: Path, work: Path) -> Path:
    """Stratified 80/20 split (seed 0) as list files; an Ultralytics copy of the labels."""
    images = sorted((root / "images").glob("*.jpg"))
    classes = sorted({p.stem.rsplit("_", 1)[0] for p in images})
    rng = np.random.default_rng(0)
    split = {"train": [], "val": []}
    for c in classes:
        files = [p for p in images if p.stem.rsplit("_", 1)[0] == c]
        order = rng.permutation(len(files))
        cut = int(0.8 * len(files))
        split["train"] += [files[i] for i in order[:cut]]
        split["val"] += [files[i] for i in order[cut:]]
    names = tuple(classes)
    yolo = work / "neu_yolo"
    for part, files in split.items():
        (work / f"{part}.txt").write_text("\n".join(str(f) for f in files) + "\n")
        (yolo / "images" / part).mkdir(parents=True, exist_ok=True)
        (yolo / "labels" / part).mkdir(parents=True, exist_ok=True)
    spec_yaml = work / "neu.yaml"
    spec_yaml.write_text(f"path: {work}\ntrain: train.txt\nval: val.txt\nnames: {list(names)}\n")
    spec = load_dataset(spec_yaml)
    for part in ("train", "val"):
        for s in spec.split(part):
            image, boxes = load_sample(s, names)
            h, w = image.shape[:2]
            link = yolo / "images" / part / s.image.name
            if not link.exists():
                link.symlink_to(s.image)
            rows = [
                " ".join(
                    [
                        str(int(c)),
                        *(
                            f"{v:.6f}"
                            for v in (
                                (x1 + x2) / 2 / w,
                                (y1 + y2) / 2 / h,
                                (x2 - x1) / w,
                                (y2 - y1) / h,
                            )
                        ),
                    ]
                )
                for c, x1, y1, x2, y2 in boxes
            ]
            (yolo / "labels" / part / f"{s.image.stem}.txt").write_text("\n".join(rows) + "\n")
    ul = work / "neu_ultralytics.yaml"
    ul.write_text(
        f"path: {yolo}\ntrain: images/train\nval: images/val\nnames: {dict(enumerate(names))}\n"
    )
    (work / "neu_val_images.txt").write_text(
        "\n".join(str(yolo / "images" / "val" / s.image.name) for s in spec.split("val")) + "\n"
    )
    return spec_yaml


def rust_yaml(root: Path, work: Path) -> Path:
    path = work / "rust.yaml"
    path.write_text(f"path: {root}\ntrain: images/train\nval: images/val\nnames: [rust]\n")
    spec = load_dataset(path)
    (work / "rust_val_images.txt").write_text(
        "\n".join(str(s.image) for s in spec.split("val")) + "\n"
    )
    return path


def fps(sess, feed: dict, post=None, runs: int = 50) -> float:
    for _ in range(5):
        sess.run(None, feed)
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        out = sess.run(None, feed)[0]
        if post is not None:
            post(out)
        times.append(time.perf_counter() - t)
    return 1.0 / float(np.median(times))


def amcd_nms(out: np.ndarray) -> None:
    postprocess(torch.from_numpy(out), conf=0.25)


def yolo_nms(out: np.ndarray) -> None:
    """Ultralytics' ONNX output (1, 4 + C, N): cx, cy, w, h, class scores; then NMS."""
    p = torch.from_numpy(out[0].T)
    boxes = torch.cat([p[:, :2] - p[:, 2:4] / 2, p[:, :2] + p[:, 2:4] / 2], 1)
    scores = p[:, 4:]
    decoded = torch.cat([boxes, torch.ones(len(p), 1), scores], 1)[None]
    postprocess(decoded, conf=0.25)


def train_amcd(
    spec_yaml: Path, work: Path, seed: int, budget: float, anchors: str = "auto", threads: int = 2
) -> tuple[Path, dict]:
    """AMCD trained for ``budget`` seconds; its run folder and training summary."""
    spec = load_dataset(spec_yaml)
    out = work / f"amcd_{spec_yaml.stem}_{seed}_{anchors}"
    cfg = TrainConfig(epochs=10_000, batch=16, seed=seed, time_budget_s=budget, anchors=anchors,
                      threads=threads)  # fmt: skip
    return out, train(spec, out, cfg)


def score_amcd(spec_yaml: Path, out: Path, summary: dict, seed: int, cores: int) -> dict:
    """mAP@0.5 of the best checkpoint on the val split, size and ONNX Runtime FPS."""
    spec = load_dataset(spec_yaml)
    model = load_model(out / "best.pt")
    result = evaluate(model, Loader(spec.split("val"), spec.names, 320), spec.names)
    onnx = out / "amcd.onnx"
    onnx_diff = export_onnx(model, onnx, check=False)  # reported: a trained net, not a gate
    sess = session(onnx)
    feed = {"images": np.random.default_rng(0).random((1, 3, 320, 320), np.float32)}
    return {"model": "AMCD", "seed": seed, "map50": result.map50, "epochs": summary["epochs"],
            "seconds": summary["seconds"], "cores": cores,
            "size_mb": onnx.stat().st_size / 1e6,
            "params": sum(p.numel() for p in model.parameters()),
            "fps": fps(sess, feed), "fps_nms": fps(sess, feed, amcd_nms),
            "onnx_diff": onnx_diff}  # fmt: skip


def start_yolo(
    spec_yaml: Path,
    ul_yaml: Path,
    val_list: Path,
    work: Path,
    seed: int,
    budget: float,
    python: Path,
    threads: int = 0,
    core: int | None = None,
) -> tuple[subprocess.Popen, Path]:
    """YOLOv8n's training started in its virtualenv (``threads``: torch's, 0 its default;
    ``core``: the one CPU it may run on); the process and its run folder."""
    out = work / f"yolo_{spec_yaml.stem}_{seed}"
    helper = Path(__file__).with_name("_yolo_helper.py")
    cmd = [str(python), str(helper), str(ul_yaml), str(out), "--budget", str(budget),
           "--seed", str(seed), "--val-list", str(val_list), "--threads", str(threads)]  # fmt: skip
    env = {"YOLO_OFFLINE": "1", "PATH": "/usr/bin:/bin", "HOME": str(work)}
    if threads:
        env["OMP_NUM_THREADS"] = str(threads)
    pin = None if core is None else (lambda: os.sched_setaffinity(0, {core}))
    return subprocess.Popen(cmd, env=env, preexec_fn=pin), out


def score_yolo(
    proc: subprocess.Popen, out: Path, spec_yaml: Path, seed: int, cores: int | None
) -> dict:
    """Waits for YOLOv8n's run; its mAP@0.5 by our evaluator on the predictions it wrote,
    size and ONNX Runtime FPS."""
    if proc.wait() != 0:
        raise subprocess.CalledProcessError(proc.returncode, proc.args)
    res = json.loads((out / "result.json").read_text())
    spec = load_dataset(spec_yaml)
    ev = Evaluator(spec.names)
    for s in spec.split("val"):
        _, boxes = load_sample(s, spec.names)
        key = next((k for k in res["predictions"] if Path(k).name == s.image.name), None)
        pred = torch.tensor(res["predictions"].get(key, []), dtype=torch.float32).reshape(-1, 6)
        ev.update([pred], [torch.from_numpy(boxes).float().reshape(-1, 5)])
    onnx = Path(res["onnx"])
    sess = session(onnx)
    name = sess.get_inputs()[0].name
    feed = {name: np.random.default_rng(0).random((1, 3, 320, 320), np.float32)}
    import onnx as onnx_lib

    params = sum(int(np.prod(t.dims)) for t in onnx_lib.load(str(onnx)).graph.initializer)
    return {"model": "YOLOv8n", "seed": seed, "map50": ev.result().map50,
            "epochs": res.get("epochs"), "seconds": res["seconds"], "cores": cores,
            "size_mb": onnx.stat().st_size / 1e6, "params": params,
            "fps": fps(sess, feed), "fps_nms": fps(sess, feed, yolo_nms)}  # fmt: skip


def both(spec_yaml, ul_yaml, val_list, work, seed, args) -> list[dict]:
    """AMCD and YOLOv8n for one seed: at the same time, one core each (each pinned to its
    own where the machine has two), or with ``--one-at-a-time`` one after the other with
    two threads each; then both scored, one after the other, with the machine to
    themselves."""
    if not args.yolo_python.is_file():
        console.print(f"[yellow]no Ultralytics virtualenv at {args.yolo_python}: YOLOv8n skipped")
        out, summary = train_amcd(spec_yaml, work, seed, args.budget, args.anchors)
        return [score_amcd(spec_yaml, out, summary, seed, 2)]
    yolo_args = (spec_yaml, ul_yaml, val_list, work, seed, args.budget, args.yolo_python)
    if args.one_at_a_time:
        out, summary = train_amcd(spec_yaml, work, seed, args.budget, args.anchors)
        amcd = score_amcd(spec_yaml, out, summary, seed, 2)
        proc, yolo_out = start_yolo(*yolo_args)
        return [amcd, score_yolo(proc, yolo_out, spec_yaml, seed, None)]
    mine = os.sched_getaffinity(0)
    cores = sorted(mine)
    pin = len(cores) >= 2
    proc, yolo_out = start_yolo(*yolo_args, threads=1, core=cores[1] if pin else None)
    try:
        if pin:
            os.sched_setaffinity(0, {cores[0]})
        out, summary = train_amcd(spec_yaml, work, seed, args.budget, args.anchors, threads=1)
    except BaseException:
        proc.kill()
        raise
    finally:
        os.sched_setaffinity(0, mine)
    yolo = score_yolo(proc, yolo_out, spec_yaml, seed, 1)
    return [score_amcd(spec_yaml, out, summary, seed, 1), yolo]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=DATA)
    p.add_argument(
        "--budget", type=float, default=800.0, help="training seconds per model and seed"
    )
    p.add_argument("--seeds", default="0,1")
    p.add_argument(
        "--anchors",
        default="auto",
        choices=["auto", "default"],
        help="AMCD's anchors: k-means on the train boxes (auto) or SPEC's nine",
    )
    p.add_argument("--datasets", default="neu,rust")
    p.add_argument(
        "--yolo-python", type=Path, default=ROOT / "benchmarks" / ".venv-yolo" / "bin" / "python"
    )
    p.add_argument(
        "--one-at-a-time",
        action="store_true",
        help="train the two one after the other on two threads (default: together, a core each)",
    )
    p.add_argument("--json", type=Path, help="write the rows (after every seed, too)")
    p.add_argument("--work", type=Path, help="keep the runs here (default: a temporary folder)")
    args = p.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        for name in args.datasets.split(","):
            if name == "neu":
                spec_yaml = neu_split(args.data / "neu_det_steel", work)
                ul_yaml, val_list = work / "neu_ultralytics.yaml", work / "neu_val_images.txt"
            else:
                spec_yaml = rust_yaml(args.data / "rust_yolo_100", work)
                ul_yaml, val_list = spec_yaml, work / "rust_val_images.txt"
            for seed in seeds:
                for row in both(spec_yaml, ul_yaml, val_list, work, seed, args):
                    rows.append({"dataset": name, **row})
                if args.json:
                    args.json.write_text(json.dumps(rows, indent=2))
    table = Table(
        title=f"AMCD vs YOLOv8n at 320, {args.budget:.0f} s training each, ONNX Runtime 2 threads"
    )
    for col in ("dataset", "model", "seed", "mAP@0.5", "params", "ONNX MB", "FPS", "FPS + NMS"):
        table.add_column(col, justify="left" if col in ("dataset", "model") else "right")
    for r in rows:
        table.add_row(r["dataset"], r["model"], str(r["seed"]), f"{r['map50']:.4f}",
                      f"{r['params']:,}",
                      f"{r['size_mb']:.2f}", f"{r['fps']:.1f}", f"{r['fps_nms']:.1f}")  # fmt: skip
    console.print(table)
    for name in args.datasets.split(","):
        for model in ("AMCD", "YOLOv8n"):
            maps = [r["map50"] for r in rows if r["dataset"] == name and r["model"] == model]
            if maps:
                console.print(
                    f"{name} {model}: mAP@0.5 mean {np.mean(maps):.4f},"
                    f" spread {np.ptp(maps):.4f} over {len(maps)} seed(s)"
                )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    sys.exit(main())
