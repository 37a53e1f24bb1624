"""The ``learned`` front end in the stereo VO (SPEC §3–4), with the shipped network."""

from pathlib import Path

import pytest

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.evaluation.trajectory import Alignment, ape
from aeroinspect.sim.glide import Glide, render_glide
from aeroinspect.sim.render import ImageEffects
from aeroinspect.sim.world import VesselConfig
from aeroinspect.slam.system import run_stereo


@pytest.fixture(scope="module")
def dark_low_texture(tmp_path_factory) -> Path:
    """A 40-frame glide through the vessel at half the default (dark) light, the plates at
    35 % of their contrast, sensor noise σ = 2: mean grey about 6."""
    root = tmp_path_factory.mktemp("glide") / "dark"
    vessel = VesselConfig(light=0.5, texture=0.35)
    render_glide(root, Glide(frames=40), vessel, ImageEffects(noise=2.0, seed=1))
    return root


@pytest.mark.parametrize("frontend", ["orb", "afe"])
def test_orb_and_afe_lose_the_dark_low_texture_glide(dark_low_texture: Path, frontend) -> None:
    seq = open_dataset(dark_low_texture)
    assert next(iter(seq)).image.mean() < 10
    result = run_stereo(seq, frontend)
    assert len(result.trajectory) < len(seq)  # never initialised, or lost


def test_learned_tracks_the_dark_low_texture_glide(dark_low_texture: Path) -> None:
    seq = open_dataset(dark_low_texture)
    result = run_stereo(seq, "learned")
    assert result.lost_at is None and len(result.trajectory) == len(seq)
    stats, *_ = ape(seq.groundtruth, result.trajectory, Alignment.SE3)
    assert stats.rmse < 0.05  # metres, over a 0.5 m glide
