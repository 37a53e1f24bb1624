"""Fixtures of the detector's tests."""

from pathlib import Path

import pytest

SYNTH_WEIGHTS = Path(__file__).parents[2] / "src/aeroinspect/detect/weights/amcd_synth.pt"


@pytest.fixture(scope="session")
def synth_onnx(tmp_path_factory) -> Path:
    """The shipped synthetic-data AMCD exported for ONNX Runtime, once a session."""
    from aeroinspect.detect.deploy import export_onnx
    from aeroinspect.detect.train import load_model

    path = tmp_path_factory.mktemp("amcd") / "amcd.onnx"
    export_onnx(load_model(SYNTH_WEIGHTS), path)
    return path
