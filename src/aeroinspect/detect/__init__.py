"""AMCD, the lightweight corrosion detector (SPEC.md §5): model, loss, data, training,
evaluation, deployment, synthetic data."""

from pathlib import Path

BUILTIN_WEIGHTS = Path(__file__).parent / "weights" / "amcd_vessel.pt"
"""The project's own checkpoint: AMCD trained by ``aeroinspect detect train`` on views the
simulator rendered of randomised vessels (``sim dataset``) and ``detect synth`` images, our
own data only (see weights/README.md for the commands and its scores)."""

BUILTIN_CLASSIFIER = Path(__file__).parent / "weights" / "crop_classifier.pt"
"""The detector's second stage (:mod:`aeroinspect.detect.classify`): names the class of
each box from the full-resolution frame; trained on our rendered vessels (weights/README.md)."""

BUILTIN_CLASSIFIER_ONNX = BUILTIN_CLASSIFIER.with_suffix(".onnx")
"""``BUILTIN_CLASSIFIER`` exported for ONNX Runtime (``aeroinspect detect export``), the
onboard runtime's second stage; a test holds it to the checkpoint."""
