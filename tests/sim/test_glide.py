"""The scripted glide: an open-loop render with true poses, as an EuRoC dataset."""

from pathlib import Path

import numpy as np

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.sim.glide import Glide, render_glide
from aeroinspect.sim.render import ImageEffects
from aeroinspect.sim.world import VesselConfig


def test_a_glide_is_a_stereo_dataset_with_its_true_path(tmp_path: Path) -> None:
    glide = Glide(start=(1.0, 0.1, 0.0), velocity=(0.4, 0.0, 0.0), yaw_rate=0.0, frames=5)
    assert render_glide(tmp_path / "g", glide, VesselConfig(), ImageEffects(noise=2.0)) == 5
    seq = open_dataset(tmp_path / "g")
    assert len(seq) == 5 and seq.rig.stereo
    frames = list(seq)
    assert frames[0].image.shape == (480, 752) and frames[0].right is not None
    assert frames[0].image.mean() < 30  # the default dark vessel
    gt = seq.groundtruth
    step = np.diff(gt.positions, axis=0)
    np.testing.assert_allclose(np.linalg.norm(step, axis=1), 0.4 / 20, atol=1e-6)
    # the camera looks along +x at the start (optical axis = third column of R_wc)
    assert gt.matrices()[0][:3, 2] @ np.array([1.0, 0, 0]) > 0.99


def test_a_positive_yaw_rate_turns_the_view_towards_plus_y(tmp_path: Path) -> None:
    glide = Glide(velocity=(0.0, 0.0, 0.0), yaw_rate=90.0, frames=3)  # 4.5° per frame
    render_glide(tmp_path / "g", glide)
    axes = open_dataset(tmp_path / "g").groundtruth.matrices()[:, :3, 2]
    heading = np.degrees(np.arctan2(axes[:, 1], axes[:, 0]))
    np.testing.assert_allclose(heading, [0.0, 4.5, 9.0], atol=1e-6)


def test_the_cli_renders_a_glide_and_refuses_bad_options(run, tmp_path: Path) -> None:
    r = run("sim", "glide", "-o", tmp_path / "g", "--frames", "3", "--light", "2")
    assert r.code == 0 and "wrote 3 stereo frames" in r.out
    r = run("sim", "glide", "-o", tmp_path / "h", "--frames", "3", "--start", "1,2")
    assert r.code == 2 and "--start '1,2': expected three numbers" in r.err
    assert not (tmp_path / "h").exists()
    r = run("sim", "glide", "-o", tmp_path / "h", "--light", "0")
    assert r.code == 2 and "--light > 0" in r.err
