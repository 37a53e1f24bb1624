"""``aeroinspect detect``: synth → train → val → export → bench → predict, and bad input."""

import json
from pathlib import Path

import numpy as np
import pytest


@pytest.mark.slow
def test_the_whole_grammar(run, tmp_path: Path) -> None:
    data = tmp_path / "synth"
    assert (
        run("detect", "synth", "-o", data, "--train", "8", "--val", "4", "--size", "160").code == 0
    )
    assert (data / "data.yaml").is_file() and len(
        list((data / "annotations" / "train").glob("*.xml"))
    ) == 8
    out = tmp_path / "run"
    result = run(
        "detect",
        "train",
        data / "data.yaml",
        "-o",
        out,
        "--epochs",
        "2",
        "--batch",
        "4",
        "--imgsz",
        "160",
    )
    assert result.code == 0, result.err
    assert {p.name for p in out.iterdir()} >= {"best.pt", "last.pt", "log.csv", "loss.png"}
    val = run(
        "detect",
        "val",
        out / "best.pt",
        data / "data.yaml",
        "--plot",
        tmp_path / "pr.png",
        "--json",
        tmp_path / "v.json",
    )
    assert val.code == 0, val.err
    metrics = json.loads((tmp_path / "v.json").read_text())
    assert (
        set(metrics["per_class"]) <= {"nubby", "bar", "fastener", "exfoliation"}
        and metrics["images"] == 4
    )
    assert (tmp_path / "pr.png").stat().st_size > 5000
    exported = run("detect", "export", out / "best.pt", "-o", tmp_path / "m.onnx")
    assert exported.code == 0 and (tmp_path / "m.onnx").stat().st_size > 100_000
    bench = run("detect", "bench", out / "best.pt", "--json", tmp_path / "b.json")
    assert bench.code == 0, bench.err
    numbers = json.loads((tmp_path / "b.json").read_text())
    assert numbers["size_mb"] < 6.1 and numbers["fps_onnx"] > 0
    pred = run(
        "detect",
        "predict",
        out / "best.pt",
        data / "images" / "val",
        "-o",
        tmp_path / "pred",
        "--conf",
        "0.01",
        "--json",
        tmp_path / "p.json",
    )
    assert pred.code == 0, pred.err
    assert len(list((tmp_path / "pred").glob("*.png"))) == 4
    anchors = run("detect", "anchors", data / "data.yaml", "--imgsz", "160")
    assert anchors.code == 0 and len(json.loads(anchors.out)) == 9
    fitted = tmp_path / "fitted"
    result = run("detect", "train", data / "data.yaml", "-o", fitted, "--epochs", "1",
                 "--batch", "4", "--imgsz", "160", "--anchors", anchors.out.strip())  # fmt: skip
    assert result.code == 0, result.err
    from aeroinspect.detect.train import load_model

    got = load_model(fitted / "best.pt").config.anchors
    assert np.allclose(got, json.loads(anchors.out), atol=0.01)


def test_bad_input(run, tmp_path: Path) -> None:
    missing = run("detect", "train", tmp_path / "nope.yaml", "-o", tmp_path / "r")
    assert missing.code == 2 and "no such dataset" in missing.err
    junk = run("detect", "train", tmp_path / "nope.yaml", "-o", tmp_path / "r", "--anchors", "[1,")
    assert junk.code == 2 and "--anchors" in junk.err and not (tmp_path / "r").exists()
    bad = tmp_path / "d.yaml"
    bad.write_text("train: images\nnames: []\n")
    result = run("detect", "train", bad, "-o", tmp_path / "r")
    assert result.code == 2 and "names" in result.err
    ckpt = tmp_path / "x.pt"
    ckpt.write_bytes(b"not a checkpoint")
    assert run("detect", "export", ckpt, "-o", tmp_path / "m.onnx").code == 2
    assert not (tmp_path / "m.onnx").exists()
    # fine-tuning: a checkpoint that is not one, or with --resume, is one line, and no run
    yaml = tmp_path / "ok.yaml"
    yaml.write_text("train: images\nnames: [rust]\n")
    (tmp_path / "images").mkdir()
    junk = run("detect", "train", yaml, "-o", tmp_path / "r", "--weights", ckpt)
    assert junk.code == 2 and "not an AMCD checkpoint" in junk.err and not (tmp_path / "r").exists()
    both = run("detect", "train", yaml, "-o", tmp_path / "r", "--weights", ckpt, "--resume", ckpt)
    assert both.code == 2 and "--resume" in both.err and len(both.err.strip().splitlines()) == 1
