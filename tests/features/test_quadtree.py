"""The vectorised quadtree distribution."""

import numpy as np

from aeroinspect.features.quadtree import distribute

REGION = (0.0, 0.0, 752.0, 480.0)


def test_keeps_everything_when_under_budget() -> None:
    xy = np.array([[10.0, 10.0], [20.0, 20.0]])
    assert distribute(xy, np.array([1.0, 2.0]), REGION, 5).tolist() == [0, 1]


def test_never_exceeds_the_budget_and_is_unique() -> None:
    rng = np.random.default_rng(0)
    for n, wanted in [(3000, 217), (500, 60), (61, 60), (2000, 1999)]:
        keep = distribute(rng.random((n, 2)) * [752, 480], rng.random(n), REGION, wanted)
        assert len(keep) <= wanted and len(np.unique(keep)) == len(keep)
        assert len(keep) >= 0.9 * wanted


def test_spreads_points_instead_of_taking_the_strongest() -> None:
    rng = np.random.default_rng(1)
    cluster = rng.random((1000, 2)) * 40 + 10  # a strong blob in one corner
    spread = rng.random((200, 2)) * [752, 480]
    xy = np.vstack([cluster, spread])
    response = np.concatenate([np.full(1000, 100.0), np.full(200, 10.0)]) + rng.random(1200)
    keep = distribute(xy, response, REGION, 100)
    assert (keep >= 1000).sum() > 60  # most picks are the weak but spread-out points
    assert (keep < 1000).sum() >= 1


def test_the_strongest_of_a_node_survives() -> None:
    xy = np.array([[100.0, 100.0], [100.5, 100.5], [700.0, 400.0], [700.2, 400.1]])
    keep = distribute(xy, np.array([1.0, 5.0, 3.0, 2.0]), REGION, 2)
    assert keep.tolist() == [1, 2]
