"""Front ends by name: the ORB ones and ``learned`` (the keypoint network)."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from aeroinspect.datasets.synthetic import inspection_scene
from aeroinspect.errors import ConfigError, InputError
from aeroinspect.features import (
    FRONTENDS,
    FrontEndRunner,
    LearnedFrontEndRunner,
    descriptor_matches,
    make_runner,
    stereo_match,
)
from aeroinspect.features.frontend import DEFAULT_KEYPOINT_MODEL
from aeroinspect.features.learned import LightConfig, LightKeypointNet


@pytest.fixture(scope="module")
def untrained(tmp_path_factory) -> Path:
    """A checkpoint in the `keypoints train` layout with untrained weights (for shapes)."""
    from dataclasses import asdict

    path = tmp_path_factory.mktemp("kp") / "last.pt"
    torch.manual_seed(0)
    model = LightKeypointNet()
    torch.save({"model": model.state_dict(), "config": asdict(LightConfig())}, path)
    return path


def test_the_names_pick_the_runner(untrained: Path) -> None:
    assert FRONTENDS["learned"].detector == "learned"
    assert all(FRONTENDS[n].detector == "orb" for n in ("orb", "afe", "th", "agcwd"))
    assert isinstance(make_runner(FRONTENDS["afe"]), FrontEndRunner)
    learned = make_runner(FRONTENDS["learned"], keypoint_model=untrained)
    assert isinstance(learned, LearnedFrontEndRunner)


def test_learned_features_have_one_scale_and_unit_descriptors(untrained: Path) -> None:
    runner = LearnedFrontEndRunner(
        FRONTENDS["learned"], untrained, top_k=300, threshold=0.0, scale=1.0
    )
    image = inspection_scene(240, 320, seed=2)
    enhanced, f = runner(image)
    assert enhanced.shape == image.shape and len(f) == 300
    assert (f.octave == 0).all() and (f.scale == 1).all() and (f.angle == 0).all()
    assert f.descriptors.dtype == np.float32 and f.descriptors.shape == (300, 256)
    np.testing.assert_allclose(np.linalg.norm(f.descriptors, axis=1), 1.0, atol=1e-5)
    assert (f.xy >= 8).all() and (f.xy[:, 0] < 320 - 8).all() and (f.xy[:, 1] < 240 - 8).all()
    assert np.all(np.diff(f.response) <= 0)  # strongest first


def test_at_half_scale_the_keypoints_come_back_in_frame_pixels(untrained: Path) -> None:
    """At scale 0.5 the network sees the area-averaged half frame; its keypoints, mapped
    back with pixel centres aligned, are the full-scale run's on that half frame, and
    their scale is the size of a network pixel in the frame (2 px), as an ORB keypoint's
    is its octave's: stereo matching's row band, tracking's search radius and the
    reprojection errors' σ follow it."""
    frame = inspection_scene(240, 320, seed=3)
    half = cv2.resize(frame, (160, 120), interpolation=cv2.INTER_AREA)
    at_half = LearnedFrontEndRunner(FRONTENDS["learned"], untrained, top_k=200, threshold=0.0)
    whole = LearnedFrontEndRunner(
        FRONTENDS["learned"], untrained, top_k=200, threshold=0.0, scale=1.0
    )
    enhanced, f = at_half(frame)
    _, g = whole(half)
    assert enhanced.shape == frame.shape and len(f) == len(g) > 50
    np.testing.assert_allclose(f.xy, (g.xy + 0.5) * 2 - 0.5, atol=1e-4)
    np.testing.assert_array_equal(f.descriptors, g.descriptors)
    assert (f.scale == 2).all() and (g.scale == 1).all() and (f.octave == 0).all()
    with pytest.raises(ConfigError, match="scale"):
        LearnedFrontEndRunner(FRONTENDS["learned"], untrained, scale=1.5)


def test_learned_stereo_matching_recovers_a_known_disparity() -> None:
    """The shipped network on a pair shifted by 12 px: matches at 12 px disparity, through
    the stereo code the ORB front ends use."""
    runner = LearnedFrontEndRunner(FRONTENDS["learned"], top_k=400)
    scene = inspection_scene(240, 352, seed=5)
    left, right = np.ascontiguousarray(scene[:, :320]), np.ascontiguousarray(scene[:, 12:332])
    (el, fl), (er, fr) = runner(left), runner(right)
    m = stereo_match(fl, fr, el, er, runner.extractor, max_disparity=40)
    assert len(m) > 50
    assert np.median(np.abs(m.disparity - 12)) < 0.5
    pairs, _ = descriptor_matches(fl.descriptors, fr.descriptors, mutual=True)
    assert len(pairs) > 50


def test_a_missing_keypoint_model_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no trained keypoint network"):
        LearnedFrontEndRunner(FRONTENDS["learned"], tmp_path / "none.pt")
    (tmp_path / "bad.pt").write_bytes(b"junk")
    with pytest.raises(InputError, match="not a keypoint checkpoint"):
        LearnedFrontEndRunner(FRONTENDS["learned"], tmp_path / "bad.pt")


def test_the_shipped_network_is_the_default() -> None:
    assert DEFAULT_KEYPOINT_MODEL.is_file(), "the shipped keypoint network is missing"
    runner = make_runner(FRONTENDS["learned"])
    _, f = runner(inspection_scene(240, 320, seed=1))
    assert len(f) > 100
