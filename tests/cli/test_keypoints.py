"""``aeroinspect keypoints``: label with the teacher, train, extract; bad input."""

import re
from pathlib import Path

import cv2
import numpy as np

from aeroinspect.datasets.synthetic import inspection_scene


def test_label_train_extract(run, shared_data: Path, tmp_path: Path) -> None:
    folder = tmp_path / "frames"
    folder.mkdir()
    for s in range(2):
        cv2.imwrite(str(folder / f"{s}.png"), inspection_scene(120, 160, seed=s))
    teacher = shared_data / "keypoint_weights/magicpoint_shaofengzeng/mg_coco_s2.pth"
    labels = tmp_path / "labels.npz"
    r = run("keypoints", "label", folder, "-o", labels, "--teacher", teacher, "--n-h", "2",
            "--size", "160x120")  # fmt: skip
    assert r.code == 0, r.err
    data = np.load(labels)
    assert data["images"].shape == (2, 120, 160) and data["counts"].sum() == len(data["points"])
    assert data["counts"].min() > 20
    r = run("keypoints", "train", labels, "-o", tmp_path / "run", "--steps", "3", "--batch", "2")
    assert r.code == 2 and "crop 160x128 must be multiples of 8 within the 160x120" in r.err
    r = run("keypoints", "train", labels, labels, "-o", tmp_path / "run", "--steps", "3",
            "--batch", "2", "--crop", "96x64")  # fmt: skip
    assert r.code == 0 and "3 steps" in r.out
    r = run("keypoints", "train", labels, "-o", tmp_path / "kd", "--steps", "3", "--batch", "2",
            "--crop", "96x64", "--distill", teacher, "--distill-weight", "0.5")  # fmt: skip
    assert r.code == 0 and "3 steps" in r.out, r.err
    assert "distill" in (tmp_path / "kd/log.csv").read_text().splitlines()[0]
    r = run("keypoints", "train", labels, "-o", tmp_path / "kd2", "--steps", "3",
            "--crop", "96x64", "--distill", tmp_path / "none.pth")  # fmt: skip
    assert r.code == 2 and "none.pth" in r.err and not (tmp_path / "kd2").exists()
    r = run("keypoints", "train", labels, "-o", tmp_path / "kd2", "--steps", "3",
            "--crop", "96x64", "--distill-weight", "-1")  # fmt: skip
    assert r.code == 2 and "distill_weight" in r.err and not (tmp_path / "kd2").exists()
    r = run("keypoints", "train", labels, "-o", tmp_path / "kd2", "--steps", "3",
            "--distill", teacher)  # fmt: skip
    assert r.code == 2 and "crop 160x128" in r.err  # refused before the teacher runs
    out = tmp_path / "kp"
    r = run("keypoints", "extract", folder, "-o", out, "--model", tmp_path / "run/last.pt",
            "--top-k", "50")  # fmt: skip
    assert r.code == 0, r.err
    kp = np.load(out / "0.npz")
    assert kp["xy"].shape == (50, 2) and kp["descriptors"].shape == (50, 256)
    assert (out / "0.png").is_file()
    r = run("keypoints", "export", tmp_path / "run/last.pt", "-o", tmp_path / "kp.onnx")
    assert r.code == 0, r.err
    found = re.search(r"max \|Δ\| ([0-9.]+e[-+][0-9]+)", r.out)
    assert found is not None and float(found.group(1)) <= 1e-4, r.out  # ORT = PyTorch
    assert (tmp_path / "kp.onnx").stat().st_size > 1_000_000


def test_bad_input(run, tmp_path: Path) -> None:
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    r = run("keypoints", "train", tmp_path / "bad.npz", "-o", tmp_path / "run")
    assert r.code == 2 and "not a labels file" in r.err
    r = run("keypoints", "extract", tmp_path, "-o", tmp_path / "o")
    assert r.code == 2 and "either --model" in r.err
    r = run("keypoints", "label", tmp_path, "-o", tmp_path / "l.npz", "--teacher",
            tmp_path / "t.pth", "--size", "100x75")  # fmt: skip
    assert r.code == 2
    assert not (tmp_path / "run").exists() and not (tmp_path / "o").exists()


def test_eval_table(run, tmp_path: Path) -> None:
    import json

    folder = tmp_path / "real"
    folder.mkdir()
    cv2.imwrite(str(folder / "a.png"), inspection_scene(240, 320, seed=4))
    out = tmp_path / "table.json"
    r = run("keypoints", "eval", "--images", folder, "--per-image", "2", "--json", out)
    assert r.code == 0, r.err
    table = json.loads(out.read_text())
    assert table["pairs"] == 2 and set(table["results"]) == {"ORB", "SIFT"}
    assert 0 < table["results"]["ORB"]["repeatability"] <= 1
    r = run("keypoints", "eval", "--images", folder, "--pairs", folder)
    assert r.code == 2 and "exactly one" in r.err


def test_images_writes_project_made_training_images(run, tmp_path: Path) -> None:
    out = tmp_path / "leaves"
    r = run("keypoints", "images", "-o", out, "--kind", "leaves", "-n", "3", "--seed", "7")
    assert r.code == 0, r.err
    files = sorted(out.glob("*.png"))
    assert [f.name for f in files] == [f"leaves_{i:05d}.png" for i in range(3)]
    from aeroinspect.features.learned.data import dead_leaves

    np.testing.assert_array_equal(cv2.imread(str(files[1]), cv2.IMREAD_GRAYSCALE), dead_leaves(8))
    r = run("keypoints", "images", "-o", out, "-n", "2")
    assert r.code == 2 and "not an empty folder" in r.err and len(list(out.iterdir())) == 3
    r = run("keypoints", "images", "-o", tmp_path / "x", "--kind", "clouds")
    assert r.code == 2 and "--kind" in r.err and not (tmp_path / "x").exists()
    r = run("keypoints", "images", "-o", tmp_path / "y", "--kind", "shapes", "--size", "100x80")
    assert r.code == 2 and not (tmp_path / "y").exists()


def test_train_teacher_learns_and_its_teacher_labels(run, tmp_path: Path) -> None:
    """A few steps of the shapes teacher: the loss falls, and `label` takes its teacher.pt."""
    import csv

    out = tmp_path / "teacher"
    r = run("keypoints", "train-teacher", "-o", out, "--arch", "light", "--steps", "30",
            "--batch", "4", "--size", "64x48", "--lr", "3e-3")  # fmt: skip
    assert r.code == 0, r.err
    assert {p.name for p in out.iterdir()} >= {"teacher.pt", "log.csv", "loss.png"}
    with (out / "log.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    first, last = float(rows[0]["loss"]), float(rows[-1]["loss"])
    assert rows[-1]["step"] == "30" and last < first, (first, last)
    folder = tmp_path / "frames"
    folder.mkdir()
    cv2.imwrite(str(folder / "a.png"), inspection_scene(48, 64, seed=1))
    r = run("keypoints", "label", folder, "-o", tmp_path / "l.npz", "--teacher",
            out / "teacher.pt", "--n-h", "2", "--size", "64x48")  # fmt: skip
    assert r.code == 0, r.err
    assert np.load(tmp_path / "l.npz")["images"].shape == (1, 48, 64)
