"""The built-in detector held to its committed accuracy (benchmarks/detect_baseline.json,
written by ``python benchmarks/detect_baseline.py --write``): mAP@0.5 on views rendered of
held-out vessels, and the class-agnostic AP@0.5 on the real rust photographs."""

import json
from pathlib import Path

import pytest

from aeroinspect.detect import BUILTIN_WEIGHTS
from aeroinspect.detect.data import load_dataset
from aeroinspect.detect.train import Loader, evaluate, load_model
from aeroinspect.sim.dataset import DatasetConfig, write_dataset

BASELINE = json.loads(
    (Path(__file__).parents[2] / "benchmarks" / "detect_baseline.json").read_text()
)
SLACK = 0.02  # absolute: rendering and ONNX-free CPU inference are deterministic here


def test_the_baseline_is_the_built_in_checkpoints() -> None:
    assert BASELINE["checkpoint"] == BUILTIN_WEIGHTS.name


def test_held_out_vessel_views_hold_the_baseline(tmp_path: Path) -> None:
    held = BASELINE["held_out_views"]
    dc = DatasetConfig(vessels=len(held["vessels"]), views=held["views"],
                       first_seed=held["vessels"][0], held_out=True)  # fmt: skip
    spec = load_dataset(write_dataset(tmp_path, dc))
    model = load_model(BUILTIN_WEIGHTS)
    result = evaluate(model, Loader(spec.split("test"), spec.names, model.config.input_size),
                      spec.names)  # fmt: skip
    assert result.images == held["images"] and result.boxes == held["boxes"]
    assert result.map50 >= held["map50"] - SLACK, (result.map50, held["map50"])
    if result.map50 > held["map50"] + SLACK:
        pytest.fail(f"better than the baseline ({result.map50:.4f} > {held['map50']:.4f}): "
                    "rewrite it with benchmarks/detect_baseline.py --write")  # fmt: skip


def test_real_rust_photos_hold_the_baseline(shared_data: Path, tmp_path: Path, run) -> None:
    rust = BASELINE["rust_agnostic"]
    root = shared_data / "rust_yolo_100"
    spec = tmp_path / "rust.yaml"
    spec.write_text(f"path: {root}\ntrain: images/train\nval: images/val\nnames: [rust]\n")
    # the command a user runs, on each split; their boxes together are the baseline's
    total = 0
    for split in ("train", "val"):
        out = tmp_path / f"{split}.json"
        result = run("detect", "val", BUILTIN_WEIGHTS, spec, "--split", split, "--agnostic",
                     "--json", out)  # fmt: skip
        assert result.code == 0, result.err
        total += json.loads(out.read_text())["boxes"]
    assert total == rust["boxes"]
    model = load_model(BUILTIN_WEIGHTS)
    s = load_dataset(spec)
    loader = Loader(s.split("train") + s.split("val"), s.names, model.config.input_size)
    ap = evaluate(model, loader, ("rust",), agnostic=True).map50
    assert abs(ap - rust["ap50"]) <= SLACK, (ap, rust["ap50"])
