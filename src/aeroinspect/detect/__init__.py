"""AMCD, the lightweight corrosion detector (SPEC.md §5): model, loss, data, training,
evaluation, deployment, synthetic data."""

from pathlib import Path

BUILTIN_WEIGHTS = Path(__file__).parent / "weights" / "amcd_synth.pt"
"""The project's own checkpoint: AMCD trained by ``aeroinspect detect train`` on data from
``aeroinspect detect synth`` only (see weights/README.md for the command and its scores)."""
