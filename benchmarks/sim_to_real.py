"""Sim to real: a checkpoint trained only on our own rendered and synthetic images, scored on
real photographs of rust it never saw (../shared/data/rust_yolo_100, all 90 images, one
class). Our classes (nubby, bar, fastener, exfoliation) are not the photos' labels, so the
score is class-agnostic: each box's score is its objectness × its best class, NMS runs
across classes, and every box counts as "rust". AP@0.5 with torchmetrics (pycocotools).
The anchor is the same evaluation of ``--baseline`` (the checkpoint shipped before).

    python benchmarks/sim_to_real.py --model src/aeroinspect/detect/weights/amcd_vessel.pt
"""

import argparse
import json
from pathlib import Path

from rich.console import Console
from rich.table import Table

from aeroinspect.detect.data import load_dataset
from aeroinspect.detect.train import Loader, evaluate, load_model

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
WEIGHTS = Path(__file__).resolve().parents[1] / "src/aeroinspect/detect/weights"


def agnostic_ap(model, root: Path, work: Path) -> dict[str, float]:
    """Class-agnostic AP@0.5 of ``model`` over every image of the rust set."""
    spec_path = work / "rust.yaml"
    spec_path.write_text(f"path: {root}\ntrain: images/train\nval: images/val\nnames: [rust]\n")
    spec = load_dataset(spec_path)
    loader = Loader(spec.split("train") + spec.split("val"), spec.names, model.config.input_size)
    result = evaluate(model, loader, ("rust",), agnostic=True)
    return {"ap50": result.map50, "images": result.images, "boxes": result.boxes}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=WEIGHTS / "amcd_vessel.pt")
    parser.add_argument("--baseline", type=Path, default=WEIGHTS / "amcd_synth.pt")
    parser.add_argument("--data", type=Path, default=DATA / "rust_yolo_100")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    import tempfile

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, path in (("model", args.model), ("baseline", args.baseline)):
            out[name] = {"checkpoint": str(path), **agnostic_ap(load_model(path), args.data,
                                                                 Path(tmp))}  # fmt: skip
    m = out["model"]
    table = Table(title=f"sim to real: class-agnostic AP@0.5 on {args.data.name} "
                        f"({m['images']} images, {m['boxes']} boxes)")  # fmt: skip
    table.add_column("checkpoint")
    table.add_column("AP@0.5", justify="right")
    for row in out.values():
        table.add_row(Path(row["checkpoint"]).name, f"{row['ap50']:.3f}")
    Console().print(table)
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
