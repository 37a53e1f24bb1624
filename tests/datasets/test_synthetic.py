"""Generated scenes: deterministic, textured, dark where asked, drifting as defined."""

import numpy as np

from aeroinspect.datasets.synthetic import dark_frame, darkening_sequence, inspection_scene
from aeroinspect.enhance.stats import fast_corner_count


def test_scene_is_deterministic_and_textured() -> None:
    a, b = inspection_scene(seed=5), inspection_scene(seed=5)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (480, 752) and a.dtype == np.uint8
    assert not np.array_equal(a, inspection_scene(seed=6))
    assert fast_corner_count(a) > 500


def test_dark_frame_is_dark() -> None:
    dark = dark_frame(inspection_scene(seed=0))
    assert dark.mean() < 30
    assert fast_corner_count(dark) < fast_corner_count(inspection_scene(seed=0)) / 10


def test_darkening_sequence_drifts_linearly() -> None:
    means = [f.mean() for f in darkening_sequence(inspection_scene(96, 128), frames=11)]
    assert len(means) == 11
    np.testing.assert_allclose(means, np.linspace(100, 20, 11), atol=1.5)
