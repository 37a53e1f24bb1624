"""Dataset YAML, VOC and YOLO readers, letterboxing and augmentation, bad input."""

import logging
from pathlib import Path

import cv2
import numpy as np
import pytest

from aeroinspect.detect.data import (
    Augment,
    augment,
    letterbox,
    load_dataset,
    load_sample,
    read_voc,
    read_yolo,
)
from aeroinspect.errors import InputError

NAMES = ("nubby", "bar")


def voc(path: Path, objects: str, size=(200, 100)) -> Path:
    path.write_text(
        f"<annotation><size><width>{size[0]}</width><height>{size[1]}</height></size>{objects}</annotation>"
    )
    return path


def obj(name: str, box) -> str:
    x1, y1, x2, y2 = box
    box = f"<xmin>{x1}</xmin><ymin>{y1}</ymin><xmax>{x2}</xmax><ymax>{y2}</ymax>"
    return f"<object><name>{name}</name><bndbox>{box}</bndbox></object>"


def test_voc_reader(tmp_path: Path) -> None:
    p = voc(tmp_path / "a.xml", obj("bar", (10, 20, 50, 40)) + obj("nubby", (0, 0, 5, 5)))
    boxes = read_voc(p, NAMES, (200, 100))
    assert boxes.tolist() == [[1, 10, 20, 50, 40], [0, 0, 0, 5, 5]]
    assert read_voc(voc(tmp_path / "e.xml", ""), NAMES, (200, 100)).shape == (0, 5)


def test_yolo_reader_and_empty_files(tmp_path: Path) -> None:
    p = tmp_path / "a.txt"
    p.write_text("1 0.5 0.5 0.2 0.4\n\n")
    assert np.allclose(read_yolo(p, 2, (200, 100)), [[1, 80, 30, 120, 70]])
    p.write_text("")
    assert read_yolo(p, 2, (200, 100)).shape == (0, 5)


def test_boxes_sticking_out_are_clipped_with_a_warning(tmp_path: Path, caplog) -> None:
    p = voc(tmp_path / "a.xml", obj("bar", (150, 50, 260, 90)))
    with caplog.at_level(logging.WARNING):
        boxes = read_voc(p, NAMES, (200, 100))
    assert boxes.tolist() == [[1, 150, 50, 200, 90]] and "clipped" in caplog.text
    outside = voc(tmp_path / "b.xml", obj("bar", (210, 50, 260, 90)))
    with pytest.raises(InputError, match="outside"):
        read_voc(outside, NAMES, (200, 100))


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("<annotation><object>", "malformed XML"),
        ("<annotation>" + obj("rust", (1, 1, 5, 5)) + "</annotation>", "unknown class 'rust'"),
        ("<annotation>" + obj("bar", (10, 10, 10, 20)) + "</annotation>", "zero or negative size"),
        ("<annotation><object><name>bar</name></object></annotation>", "no valid bndbox"),
    ],
)
def test_bad_voc_names_the_file(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "bad.xml"
    p.write_text(text)
    with pytest.raises(InputError, match=match) as err:
        read_voc(p, NAMES, (200, 100))
    assert "bad.xml" in str(err.value)


@pytest.mark.parametrize(
    ("text", "match"),
    [("5 0.5 0.5 0.1 0.1", "class 5"), ("0 0.5 0.5", "expected"), ("0 0.5 0.5 0 0.1", "zero")],
)
def test_bad_yolo_names_the_file_and_line(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(InputError, match=match) as err:
        read_yolo(p, 2, (200, 100))
    assert "bad.txt" in str(err.value)


def test_dataset_yaml_finds_yolo_and_voc_layouts(tmp_path: Path) -> None:
    img = np.full((100, 200, 3), 90, np.uint8)
    for split in ("train", "val"):
        (tmp_path / "images" / split).mkdir(parents=True)
        (tmp_path / "labels" / split).mkdir(parents=True)
        cv2.imwrite(str(tmp_path / "images" / split / "a.png"), img)
        (tmp_path / "labels" / split / "a.txt").write_text("0 0.5 0.5 0.1 0.2\n")
    (tmp_path / "data.yaml").write_text(
        "path: .\ntrain: images/train\nval: images/val\nnames: [nubby, bar]\n"
    )
    spec = load_dataset(tmp_path / "data.yaml")
    assert spec.names == NAMES and [s.kind for s in spec.split("train")] == ["yolo"]
    image, boxes = load_sample(spec.split("val")[0], spec.names)
    assert image.shape == (100, 200, 3) and np.allclose(boxes, [[0, 90, 40, 110, 60]])
    voc_root = tmp_path / "voc"
    (voc_root / "images").mkdir(parents=True)
    (voc_root / "annotations").mkdir()
    cv2.imwrite(str(voc_root / "images" / "b.jpg"), img)
    voc(voc_root / "annotations" / "b.xml", obj("bar", (1, 2, 30, 40)))
    (voc_root / "list.txt").write_text("images/b.jpg\n")
    (voc_root / "d.yaml").write_text("train: list.txt\nnames: {0: nubby, 1: bar}\n")
    spec = load_dataset(voc_root / "d.yaml")
    assert [s.kind for s in spec.split("train")] == ["voc"]
    (voc_root / "list.txt").write_text("images/missing.jpg\n")
    with pytest.raises(InputError, match=r"missing\.jpg"):
        load_dataset(voc_root / "d.yaml")


def test_letterbox_and_augment_keep_boxes_on_their_pixels() -> None:
    img = np.zeros((100, 200, 3), np.uint8)
    img[40:60, 100:140] = 255
    boxed, boxes, (r, px, py) = letterbox(img, np.array([[0, 100, 40, 140, 60.0]]), 320)
    assert r == 1.6 and (px, py) == (0, 80)
    x1, y1, x2, y2 = boxes[0, 1:].round().astype(int)
    assert boxed[y1 + 2 : y2 - 2, x1 + 2 : x2 - 2].min() > 200
    rng = np.random.default_rng(0)
    for _ in range(10):
        out, b = augment(boxed, boxes, Augment(darken=0.0, value=0.0, saturation=0.0), rng)
        if len(b):
            x1, y1, x2, y2 = b[0, 1:].round().astype(int)
            assert out[y1 + 3 : y2 - 3, x1 + 3 : x2 - 3].mean() > 150
