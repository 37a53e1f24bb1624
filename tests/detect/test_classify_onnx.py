"""The crop classifier in ONNX Runtime: the onboard runtime's second stage (issue 22)."""

from pathlib import Path

import numpy as np
import pytest

from aeroinspect.detect import BUILTIN_CLASSIFIER, BUILTIN_CLASSIFIER_ONNX
from aeroinspect.detect.classify import (
    ClassifierConfig,
    CropClassifier,
    OnnxClassifier,
    classify,
    export_classifier_onnx,
    load_classifier,
    reclassify,
)
from aeroinspect.detect.deploy import OnnxDetector
from aeroinspect.detect.synth import synth_image
from aeroinspect.detect.worker import DetectorProcess
from aeroinspect.enhance import enhance
from aeroinspect.errors import InputError


@pytest.fixture
def detector_onnx(synth_onnx: Path) -> Path:
    return synth_onnx


def _boxes(rng: np.random.Generator, n: int, w: int, h: int) -> np.ndarray:
    x1, y1 = rng.uniform(0, w - 60, n), rng.uniform(0, h - 60, n)
    side = rng.uniform(8, 60, n)
    return np.stack([x1, y1, x1 + side, y1 + side, rng.uniform(0.3, 1, n), np.zeros(n)], 1)


def test_the_shipped_onnx_is_the_checkpoint() -> None:
    """``crop_classifier.onnx`` gives the checkpoint's probabilities (so it was exported
    from this checkpoint, not an older one), on boxes of a rendered-like image."""
    torch_model, onnx_model = load_classifier(BUILTIN_CLASSIFIER), OnnxClassifier(
        BUILTIN_CLASSIFIER_ONNX)  # fmt: skip
    assert onnx_model.config == torch_model.config
    rng = np.random.default_rng(0)
    image, _ = synth_image(rng, 320)
    boxes = _boxes(rng, 12, 320, 320)
    ref, got = classify(torch_model, image, boxes), classify(onnx_model, image, boxes)
    np.testing.assert_allclose(got, ref, atol=1e-5)
    assert len(set(ref.argmax(1))) > 1  # not one class for everything: the comparison bites


def test_export_takes_any_batch_and_a_foreign_onnx_is_refused(
    tmp_path: Path, detector_onnx: Path
) -> None:
    model = CropClassifier(ClassifierConfig(("a", "b", "c"), size=32)).eval()
    path = tmp_path / "cls.onnx"
    assert export_classifier_onnx(model, path) <= 1e-5
    exported = OnnxClassifier(path)
    assert exported.config == model.config
    image = np.random.default_rng(1).integers(0, 255, (90, 120, 3), np.uint8)
    for n in (1, 5):
        boxes = _boxes(np.random.default_rng(n), n, 120, 90)
        np.testing.assert_allclose(classify(exported, image, boxes), classify(model, image, boxes),
                                   atol=1e-5)  # fmt: skip
    with pytest.raises(InputError, match=r"amcd\.onnx: not an exported crop classifier"):
        OnnxClassifier(detector_onnx)
    with pytest.raises(InputError, match="not the detector's"):
        OnnxDetector(detector_onnx, 1, classifier=path)  # classes a, b, c


def test_the_two_stages_in_the_process_are_the_thread_paths(detector_onnx: Path) -> None:
    """With the built-in classifier, OnnxDetector's boxes are its own, with their class and
    score from :func:`reclassify`, and the detector process gives the same, byte for byte."""
    rng = np.random.default_rng(3)
    alone = OnnxDetector(detector_onnx, 1)
    both = OnnxDetector(detector_onnx, 1, classifier=BUILTIN_CLASSIFIER_ONNX)
    found = 0
    with DetectorProcess(detector_onnx, 1, enhancer="afe",
                         classifier=BUILTIN_CLASSIFIER_ONNX) as worker:  # fmt: skip
        for _ in range(4):
            image, _ = synth_image(rng, 320)
            seen = enhance(image, "afe")
            det = both(seen)
            expected, _ = reclassify(both.classifier, seen, alone(seen))
            np.testing.assert_array_equal(det, expected)
            got_seen, got = worker(image)
            np.testing.assert_array_equal(got_seen, seen)
            np.testing.assert_array_equal(got, det)
            found += len(det)
    assert found > 0


def test_the_onboard_options_are_checked(run, tmp_path: Path, detector_onnx: Path) -> None:
    seq = tmp_path / "none"
    for args, says in (
        (("--classifier", BUILTIN_CLASSIFIER_ONNX), "--classifier needs --detect"),
        (("--detect", detector_onnx, "--classifier", BUILTIN_CLASSIFIER_ONNX, "--no-classifier"),
         "--classifier needs --detect"),
    ):  # fmt: skip
        result = run("onboard", "--replay", seq, *args)
        assert result.code == 2 and says in result.err, result.err
        assert len(result.err.strip().splitlines()) == 1


def test_onboard_runs_the_built_in_classifier_and_refuses_a_foreign_one(
    run, tmp_path: Path, detector_onnx: Path, wall_sequence
) -> None:
    import json

    seq = wall_sequence(tmp_path / "seq", 8)
    summary = tmp_path / "summary.json"
    result = run("onboard", "--replay", seq, "--frontend", "orb", "--detect", detector_onnx,
                 "--json", summary)  # fmt: skip
    assert result.code == 0, result.err
    done = json.loads(summary.read_text())
    assert done["classifier"] == str(BUILTIN_CLASSIFIER_ONNX) and done["detector_runs"] > 0
    foreign = tmp_path / "abc.onnx"
    export_classifier_onnx(CropClassifier(ClassifierConfig(("a", "b", "c"), size=32)), foreign)
    summary.unlink()
    result = run("onboard", "--replay", seq, "--frontend", "orb", "--detect", detector_onnx,
                 "--classifier", foreign, "--json", summary)  # fmt: skip
    assert result.code == 2 and "abc.onnx: the classifier's classes" in result.err
    assert len(result.err.strip().splitlines()) == 1 and not summary.exists()


def test_detect_export_exports_a_classifier_checkpoint(run, tmp_path: Path) -> None:
    from aeroinspect.detect.classify import save_classifier

    model = CropClassifier(ClassifierConfig(("a", "b"), size=32))
    save_classifier(tmp_path / "cls.pt", model, 0, 0.5)
    result = run("detect", "export", tmp_path / "cls.pt", "-o", tmp_path / "cls.onnx")
    assert result.code == 0, result.err
    assert OnnxClassifier(tmp_path / "cls.onnx").config == model.config


def test_a_corrupt_onnx_is_one_line_and_exit_2(run, tmp_path: Path, wall_sequence) -> None:
    seq = wall_sequence(tmp_path / "seq", 4)
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    for args in (("--detect", bad), ("--detect", bad.with_name("none.onnx"))):
        result = run("onboard", "--replay", seq, "--frontend", "orb", *args)
        assert result.code == 2 and str(args[1]) in result.err, result.err
        assert len(result.err.strip().splitlines()) == 1
    with pytest.raises(InputError, match=r"bad\.onnx: ONNX Runtime cannot load it"):
        OnnxClassifier(bad)
