"""The detector in its own process gives the thread path's detections, loads its model
with the same errors, and reports a worker that died."""

from pathlib import Path

import numpy as np
import pytest

from aeroinspect.detect.deploy import OnnxDetector
from aeroinspect.detect.synth import synth_image
from aeroinspect.detect.worker import DetectorError, DetectorProcess
from aeroinspect.enhance import enhance
from aeroinspect.errors import InputError


@pytest.fixture
def onnx(synth_onnx: Path) -> Path:
    return synth_onnx


def test_the_process_detects_what_the_thread_path_detects(onnx: Path) -> None:
    """The enhanced image and the boxes equal OnnxDetector's on ``enhance(image)``, byte for
    byte, on images where the shipped model finds defects (so the boxes are compared)."""
    rng = np.random.default_rng(3)
    here = OnnxDetector(onnx, 1)
    found = 0
    with DetectorProcess(onnx, 1, enhancer="afe", nice=5) as worker:
        assert worker.names == here.names
        for _ in range(4):
            image, _ = synth_image(rng, 320)
            seen, det = worker(image)
            expected = enhance(image, "afe")
            np.testing.assert_array_equal(seen, expected)
            np.testing.assert_array_equal(det, here(expected))
            found += len(det)
    assert found > 0
    with DetectorProcess(onnx, 1) as plain:  # no enhancer: the image as it is
        seen, det = plain(image)
        np.testing.assert_array_equal(seen, image)
        np.testing.assert_array_equal(det, here(image))


def test_a_model_that_does_not_load_is_the_input_error_of_the_thread_path(tmp_path: Path) -> None:
    missing = tmp_path / "none.onnx"
    with pytest.raises(InputError, match=r"none\.onnx: no such ONNX file"):
        DetectorProcess(missing)


def test_a_worker_that_died_is_reported(onnx: Path) -> None:
    worker = DetectorProcess(onnx, 1)
    worker._process.kill()
    worker._process.wait()
    with pytest.raises(DetectorError, match="the detector process stopped"):
        worker(np.zeros((64, 64), np.uint8))
    worker.close()
    worker.close()  # idempotent
