"""Runs inside the Ultralytics virtualenv (never imported by aeroinspect): train YOLOv8n
from its yaml (no pretrained weights, nothing downloaded) under a wall-clock budget, write
its raw predictions on the validation images and export it to ONNX.

    python _yolo_helper.py DATA.yaml OUT --budget SECONDS --seed S --imgsz 320 [--threads 1]
"""

import argparse
import json
import time
from pathlib import Path


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("data")
    p.add_argument("out")
    p.add_argument("--budget", type=float, required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--imgsz", type=int, default=320)
    p.add_argument("--val-list", required=True)
    p.add_argument("--threads", type=int, default=0, help="torch's threads (0: its default)")
    args = p.parse_args()
    import torch
    from ultralytics import YOLO

    if args.threads:
        torch.set_num_threads(args.threads)

    out = Path(args.out)
    model = YOLO("yolov8n.yaml")
    start = time.perf_counter()
    model.train(
        data=args.data, imgsz=args.imgsz, epochs=1000, time=args.budget / 3600.0, batch=16,
        workers=0, device="cpu", seed=args.seed, deterministic=True, pretrained=False, amp=False,
        plots=False, project=str(out), name="train", exist_ok=True, verbose=False,
    )  # fmt: skip
    seconds = time.perf_counter() - start
    results = out / "train" / "results.csv"  # one row per epoch trained
    epochs = max(0, len(results.read_text().strip().splitlines()) - 1) if results.exists() else None
    best = out / "train" / "weights" / "best.pt"
    trained = YOLO(str(best))
    images = [line.strip() for line in Path(args.val_list).read_text().splitlines() if line.strip()]
    preds = {}
    for i in range(0, len(images), 16):
        for r in trained.predict(
            images[i : i + 16],
            imgsz=args.imgsz,
            conf=0.001,
            iou=0.6,
            max_det=300,
            verbose=False,
            device="cpu",
        ):
            b = r.boxes
            rows = [
                [*xyxy, float(s), int(c)]
                for xyxy, s, c in zip(b.xyxy.tolist(), b.conf.tolist(), b.cls.tolist(), strict=True)
            ]
            preds[str(Path(r.path).resolve())] = rows
    onnx = trained.export(format="onnx", imgsz=args.imgsz, opset=17, simplify=False, dynamic=False)
    (out / "result.json").write_text(
        json.dumps({"seconds": seconds, "epochs": epochs, "onnx": str(onnx), "predictions": preds})
    )


if __name__ == "__main__":
    main()
