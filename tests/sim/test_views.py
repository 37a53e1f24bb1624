import numpy as np

from aeroinspect.sim.views import vessel_views


def test_vessel_views_are_seeded_grey_views_of_the_requested_size() -> None:
    a = list(vessel_views(3, seed=4, size=(160, 120), worlds=2))
    b = list(vessel_views(3, seed=4, size=(160, 120), worlds=2))
    assert len(a) == 3 and all(v.shape == (120, 160) and v.dtype == np.uint8 for v in a)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert all(v.std() > 2 for v in a)  # a view of the walls, not a blank frame
    assert not np.array_equal(a[0], a[1])  # different poses
