"""The crop classifier, the detector's second stage (issue 22)."""

from pathlib import Path

import numpy as np
import pytest
import torch

from aeroinspect.detect.classify import (
    ClassifierConfig,
    ClassifierTrainConfig,
    CropClassifier,
    accuracy,
    classify,
    cut,
    dataset_crops,
    load_classifier,
    save_classifier,
    train_classifier,
)
from aeroinspect.detect.data import load_dataset
from aeroinspect.detect.synth import write_synth
from aeroinspect.errors import InputError


@pytest.fixture(scope="module")
def synth(tmp_path_factory) -> Path:
    return write_synth(tmp_path_factory.mktemp("synth"), {"train": 8, "val": 4}, size=160,
                       seed=5)  # fmt: skip


@pytest.fixture(scope="module")
def patches(tmp_path_factory) -> Path:
    """A YOLO dataset of the simulator's four rust textures (``corrosion_texture``), one
    patch of 40–90 px an image on grey plate, in a random place."""
    import cv2

    from aeroinspect.textures import CORROSION_CLASSES, corrosion_texture

    root = tmp_path_factory.mktemp("patches")
    rng = np.random.default_rng(0)
    for split, n in (("train", 48), ("val", 24)):
        (root / "images" / split).mkdir(parents=True)
        (root / "labels" / split).mkdir(parents=True)
        for i in range(n):
            cls = i % 4
            image = np.full((160, 160, 3), int(rng.integers(60, 140)), np.uint8)
            side = int(rng.integers(40, 91))
            x, y = (int(v) for v in rng.integers(0, 160 - side, 2))
            tex = corrosion_texture(CORROSION_CLASSES[cls], int(rng.integers(1 << 30)), 128)
            image[y : y + side, x : x + side] = cv2.resize(tex, (side, side))[..., ::-1]
            cv2.imwrite(str(root / "images" / split / f"{i}.png"), image)
            cx, cy, w = (x + side / 2) / 160, (y + side / 2) / 160, side / 160
            (root / "labels" / split / f"{i}.txt").write_text(f"{cls} {cx} {cy} {w} {w}\n")
    (root / "data.yaml").write_text("path: .\ntrain: images/train\nval: images/val\n"
                                    f"names: {list(CORROSION_CLASSES)}\n")  # fmt: skip
    return root / "data.yaml"


def test_a_crop_keeps_its_margin_and_refuses_a_sliver() -> None:
    cfg = ClassifierConfig(("a", "b"), size=32, margin=0.25)
    image = np.zeros((100, 100, 3), np.uint8)
    image[40:60, 40:60] = 255  # the box; its margin is 5 px of black on each side
    crop = cut(image, (40, 40, 60, 60), cfg)
    assert crop.shape == (cfg.cut, cfg.cut, 3)
    assert crop[cfg.cut // 2, cfg.cut // 2, 0] == 255 and crop[0, 0, 0] == 0
    assert cut(image, (10, 10, 11, 40), cfg) is None  # 1 px (3 with the margin) wide
    model = CropClassifier(cfg)
    probs = classify(model, image, np.array([[40, 40, 60, 60, 0.9, 0], [10, 10, 11, 40, 0.5, 1]]))
    assert probs.shape == (2, 2) and np.allclose(probs.sum(1), 1)
    assert np.allclose(probs[1], 0.5)  # too small to cut: no opinion


@pytest.mark.slow
def test_training_learns_the_classes_and_the_checkpoint_round_trips(
    patches: Path, tmp_path: Path
) -> None:
    spec = load_dataset(patches)
    cfg = ClassifierConfig(spec.names, size=32)
    train = ClassifierTrainConfig(epochs=25, batch=8)
    summary = train_classifier(spec, tmp_path / "run", cfg, train)
    log = (tmp_path / "run" / "log.csv").read_text().splitlines()
    losses = [float(line.split(",")[1]) for line in log[1:]]
    assert len(losses) == 25 and losses[-1] < 0.7 * losses[0]
    model = load_classifier(tmp_path / "run" / "best.pt")
    x, y, _ = dataset_crops(spec, "val", model.config)
    assert accuracy(model, x, y) == pytest.approx(summary["best_accuracy"])
    chance = np.bincount(y).max() / len(y)  # always naming the commonest class
    assert summary["best_accuracy"] > chance + 0.1
    x_train, y_train, _ = dataset_crops(spec, "train", model.config)
    assert accuracy(model, x_train, y_train) > 0.6
    assert (tmp_path / "run" / "accuracy.png").is_file()


def test_a_bad_checkpoint_is_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"nothing")
    with pytest.raises(InputError, match="not a crop-classifier checkpoint"):
        load_classifier(bad)
    with pytest.raises(InputError, match="no such classifier checkpoint"):
        load_classifier(tmp_path / "none.pt")
    model = CropClassifier(ClassifierConfig(("a", "b", "c")))
    save_classifier(tmp_path / "ok.pt", model, 0, 0.5)
    assert load_classifier(tmp_path / "ok.pt").config.names == ("a", "b", "c")


def test_the_command(run, synth: Path, tmp_path: Path) -> None:
    out = tmp_path / "cls"
    result = run("detect", "train-classifier", synth, "-o", out, "--epochs", "2", "--size", "32")
    assert result.code == 0, result.err
    assert "best val accuracy" in result.out and (out / "best.pt").is_file()
    bad = run("detect", "train-classifier", synth, "-o", out, "--size", "30")
    assert bad.code == 2 and "multiple of 8" in bad.err


def test_reclassify_names_the_class_and_keeps_the_detectors_score_apart() -> None:
    from aeroinspect.detect.classify import reclassify

    cfg = ClassifierConfig(("a", "b", "c"), size=32)
    model = CropClassifier(cfg)
    with torch.no_grad():  # a head that always says "c", surely
        model.head.weight.zero_()
        model.head.bias.copy_(torch.tensor([0.0, 0.0, 20.0]))
    image = np.full((80, 80, 3), 100, np.uint8)
    det = np.array([[10, 10, 50, 50, 0.8, 0], [0, 0, 1, 1, 0.3, 1]], np.float32)
    out, detector_score = reclassify(model, image, det)
    assert out[0, 5] == 2 and out[0, 4] == pytest.approx(0.8, rel=1e-6)
    assert out[1, 5] == 0 and out[1, 4] == pytest.approx(0.1)  # too small: uniform, 0.3 × ⅓
    assert detector_score.tolist() == pytest.approx([0.8, 0.3])
    assert det[0, 5] == 0  # the input is left as it was
