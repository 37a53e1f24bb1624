"""The ``learned`` front end in the stereo VO (SPEC §3–4), with the shipped network: it
tracks a dark low-texture glide on which the ORB front ends never initialise (the
acceptance line of issue 7; ``benchmarks/learned_vo.py`` has the longer glides)."""

from pathlib import Path

import numpy as np
import pytest

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.evaluation.trajectory import Alignment, ape
from aeroinspect.sim.glide import Glide, render_glide
from aeroinspect.sim.render import ImageEffects
from aeroinspect.sim.world import VesselConfig
from aeroinspect.slam.system import run_stereo


@pytest.fixture(scope="module")
def dark_low_texture(tmp_path_factory) -> Path:
    """A 40-frame glide through the vessel (0.5 m) at 0.6 of the default (dark) light, the
    plates at 35 % of their contrast, sensor noise σ = 2: a mean grey under 8. (In the
    vessel of identical plates, the default until session 43, 0.75 was dark enough: the
    unique plates' lengthwise seams and rivet rows give `afe` its corners there.)"""
    root = tmp_path_factory.mktemp("glide") / "dark"
    vessel = VesselConfig(light=0.6, texture=0.35)
    render_glide(root, Glide(frames=40), vessel, ImageEffects(noise=2.0, seed=1))
    return root


@pytest.mark.parametrize("frontend", ["orb", "afe"])
def test_orb_and_afe_lose_the_dark_low_texture_glide(dark_low_texture: Path, frontend) -> None:
    seq = open_dataset(dark_low_texture)
    assert next(iter(seq)).image.mean() < 8
    result = run_stereo(seq, frontend)
    assert len(result.trajectory) < len(seq)  # never initialised, or lost


def test_learned_tracks_the_dark_low_texture_glide(dark_low_texture: Path) -> None:
    """Initialised on the first frame and every frame tracked, the path as long as the
    true one within 15 % (a pose stuck on random matches gives a path far too short) and
    the ATE under 10 % of it. (On the tiled vessel's glide at 0.75, frames 0–3 had 122–151
    stereo points against the 100 that initialisation asks since session 30's keypoint
    scale, the network's pixel: 2 px, so stereo matching's row band is ±4 rows; with ±2,
    79–101, and the VO initialised on frame 3.)"""
    seq = open_dataset(dark_low_texture)
    result = run_stereo(seq, "learned")
    first = next(r["frame"] for r in result.stats if r["state"] == "tracking")
    assert first == 0
    assert result.lost_at is None and len(result.trajectory) == len(seq) - first
    est = result.trajectory
    length = est.path_length()
    true_length = seq.groundtruth.between(est.timestamps[0], est.timestamps[-1]).path_length()
    assert abs(length / true_length - 1) < 0.15
    stats, *_ = ape(seq.groundtruth, result.trajectory, Alignment.SE3)
    assert stats.rmse < 0.1 * true_length


def test_learned_tracks_the_textured_wall(tmp_path: Path, wall_sequence) -> None:
    """The shipped network on the stereo wall (bright, textured, 1 px a frame): never lost,
    and the 19-frame slide (15.7 cm) comes out within 3 cm."""
    seq = open_dataset(wall_sequence(tmp_path / "wall", 20))
    result = run_stereo(seq, "learned")
    assert result.lost_at is None and len(result.trajectory) == 20
    moved = result.trajectory.positions[-1] - result.trajectory.positions[0]
    truth = 19 * 3.3 / 400.0  # metres per pixel of slide at 3.3 m, f = 400 px
    assert abs(moved[0] - truth) < 0.03 and np.linalg.norm(moved[1:]) < 0.02
