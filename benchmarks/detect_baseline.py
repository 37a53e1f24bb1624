"""The built-in detector's accuracy baseline, which ``tests/detect/test_baseline.py`` holds
the code to: mAP@0.5 on views rendered of held-out vessels (``sim dataset --held-out``:
seeds 1000 and 1001, 12 views each, as the test renders them) and the class-agnostic AP@0.5
on the real rust photographs (``benchmarks/sim_to_real.py``'s). Prints today's numbers
beside the committed ones; ``--write`` replaces them (say why in the commit).

    python benchmarks/detect_baseline.py [--write]
"""

import argparse
import importlib
import json
import sys
import tempfile
from pathlib import Path

from aeroinspect.detect import BUILTIN_WEIGHTS
from aeroinspect.detect.data import load_dataset
from aeroinspect.detect.train import Loader, evaluate, load_model
from aeroinspect.sim.dataset import DatasetConfig, write_dataset

HERE = Path(__file__).resolve().parent
BASELINE = HERE / "detect_baseline.json"
DATA = HERE.parents[1] / "shared" / "data"
QUICK = DatasetConfig(vessels=2, views=12, first_seed=1000, held_out=True)


def held_out_map(model, work: Path, dc: DatasetConfig = QUICK) -> dict[str, object]:
    """mAP@0.5 (and per class) of ``model`` on ``dc``'s rendered held-out views."""
    spec = load_dataset(write_dataset(work / "held_out", dc))
    result = evaluate(model, Loader(spec.split("test"), spec.names, model.config.input_size),
                      spec.names)  # fmt: skip
    return {"map50": result.map50, "per_class": result.per_class, "images": result.images,
            "boxes": result.boxes}  # fmt: skip


def measure(checkpoint: Path, data: Path) -> dict[str, object]:
    sys.path.insert(0, str(HERE))
    agnostic_ap = importlib.import_module("sim_to_real").agnostic_ap
    model = load_model(checkpoint)
    with tempfile.TemporaryDirectory() as tmp:
        out = {"checkpoint": checkpoint.name,
               "held_out_views": {"vessels": list(QUICK.seeds), "views": QUICK.views,
                                  **held_out_map(model, Path(tmp))}}  # fmt: skip
        if (data / "rust_yolo_100").is_dir():
            out["rust_agnostic"] = agnostic_ap(model, data / "rust_yolo_100", Path(tmp))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=BUILTIN_WEIGHTS)
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--write", action="store_true", help="replace the committed baseline")
    args = parser.parse_args()
    now = measure(args.model, args.data)
    before = json.loads(BASELINE.read_text()) if BASELINE.is_file() else None
    rows = (("held_out_views", "map50", "held-out views mAP@0.5"),
            ("rust_agnostic", "ap50", "rust photos, class-agnostic AP@0.5"))  # fmt: skip
    for key, metric, label in rows:
        then = before[key][metric] if before and key in before else None
        value = now[key][metric] if key in now else float("nan")
        print(f"{label}: {value:.4f} (baseline {'–' if then is None else f'{then:.4f}'})")
    if args.write:
        BASELINE.write_text(json.dumps(now, indent=2) + "\n")
        print(f"wrote {BASELINE}")


if __name__ == "__main__":
    main()
