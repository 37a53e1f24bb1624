"""The coverage map: what a camera saw of a surface, at what footprint, and what it hid."""

import numpy as np
import pytest

from aeroinspect.coverage import CoverageConfig, CoverageMap, Surface

K = np.array([[400.0, 0, 320], [0, 400.0, 240], [0, 0, 1]])
SIZE = (640, 480)


def wall(x: float = 2.0, half: float = 3.0, cell: float = 0.1) -> Surface:
    """A flat wall at x = ``x`` facing the origin (normals −x), samples ``cell`` apart."""
    g = np.arange(-half, half, cell) + cell / 2
    Y, Z = (v.ravel() for v in np.meshgrid(g, g, indexing="ij"))
    pts = np.column_stack([np.full(len(Y), x), Y, Z])
    normals = np.tile([-1.0, 0, 0], (len(Y), 1))
    return Surface(pts, normals, np.full(len(Y), cell * cell), np.zeros(len(Y), int),
                   np.column_stack([Y, Z]), ("wall",))  # fmt: skip


def looking_along_x(at=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Camera to map: the optical axis (camera z) along +x, camera x along −y, y along −z."""
    T = np.eye(4)
    T[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
    T[:3, 3] = at
    return T


def test_a_frame_sees_the_wall_in_its_view_at_the_footprint_distance_over_focal() -> None:
    surface = wall()
    cover = CoverageMap(surface)
    seen = cover.add(looking_along_x(), K, SIZE)
    p = surface.points
    # in the view (|y| < 2 · 320/400 = 1.6 m, |z| < 2 · 240/400 = 1.2 m) and within 2.5 m
    inside = (np.abs(p[:, 1]) < 1.6) & (np.abs(p[:, 2]) < 1.2)
    inside &= np.linalg.norm(p, axis=1) <= 2.5
    assert np.array_equal(seen, inside)
    centre = np.argmin(np.linalg.norm(p[:, 1:], axis=1))
    d = np.linalg.norm(p[centre])  # cos θ = 2 / d
    assert cover.footprint[centre] == pytest.approx(d / (400 * 2.0 / d), rel=1e-6)
    # obliquely seen samples have coarser footprints: dist / (f cos θ) grows off-centre
    corner = np.flatnonzero(seen)[np.argmax(np.abs(p[seen, 1]))]
    d = np.linalg.norm(p[corner])
    assert cover.footprint[corner] == pytest.approx(d / (400 * (2.0 / d)), rel=1e-6)
    # 2 m / 400 px = 5 mm a pixel: coarser than the 4.2 mm a 10 cm defect at 24 px needs
    s = cover.summary()
    assert s["coverage_inspected_m2"] == 0 and s["coverage_seen_only_m2"] == pytest.approx(
        float(surface.areas[inside].sum())
    )
    assert s["coverage_not_seen_m2"] + s["coverage_seen_only_m2"] == pytest.approx(
        s["coverage_area_m2"]
    )
    # nearer, it inspects; a sample keeps its best footprint over the frames
    cover.add(looking_along_x((1.0, 0.0, 0.0)), K, SIZE)
    d = np.linalg.norm(p[centre] - [1, 0, 0])
    assert cover.footprint[centre] == pytest.approx(d / (400 * 1.0 / d))
    assert cover.views[centre] == 2 and cover.states()[centre] == 2
    assert 0 < cover.summary()["coverage_inspected_share"] < 1


def test_behind_too_far_facing_away_or_hidden_is_not_seen() -> None:
    cover = CoverageMap(wall(x=2.0), CoverageConfig(max_range=2.5))
    assert not cover.add(looking_along_x((4.0, 0.0, 0.0)), K, SIZE).any()  # behind: the back
    assert not cover.add(looking_along_x((-1.0, 0.0, 0.0)), K, SIZE).any()  # 3 m: too far
    flipped = wall(x=2.0)
    flipped.normals[:] = [1.0, 0, 0]  # facing away from the camera
    assert not CoverageMap(flipped).add(looking_along_x(), K, SIZE).any()
    # a stereo point 1 m in front of the wall at the pixel of the sample (2, 0.05, 0.05)
    # hides it (and no farther one: the samples lie 20 px apart there)
    cover = CoverageMap(wall(x=2.0))
    free = cover.add(looking_along_x(), K, SIZE)
    blocked = CoverageMap(wall(x=2.0)).add(
        looking_along_x(), K, SIZE, pixels=np.array([[310.0, 230.0]]), depths=np.array([1.0])
    )
    hidden = free & ~blocked
    assert (
        np.flatnonzero(hidden).tolist()
        == np.flatnonzero(
            np.all(np.isclose(cover.surface.points, [2.0, 0.05, 0.05]), axis=1)
        ).tolist()
    )
    # a stereo point on the wall itself (its own depth) hides nothing
    same = CoverageMap(wall(x=2.0)).add(
        looking_along_x(), K, SIZE, pixels=np.array([[310.0, 230.0]]), depths=np.array([2.0])
    )
    assert np.array_equal(same, free)


def test_the_figure_and_inconsistent_samples() -> None:
    cover = CoverageMap(wall())
    cover.add(looking_along_x((1.0, 0, 0)), K, SIZE)
    png = cover.figure()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    with pytest.raises(ValueError, match="inconsistent"):
        Surface(
            np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(2), np.zeros(3), np.zeros((3, 2)), ("a",)
        )


def test_the_vessel_surface_covers_its_shell_and_caps() -> None:
    from aeroinspect.sim.world import VesselConfig, wall_surface

    cfg = VesselConfig()
    s = wall_surface(cfg)
    r = cfg.radius - cfg.thickness / 2
    assert float(s.areas.sum()) == pytest.approx(2 * np.pi * r * cfg.length + 2 * np.pi * r**2,
                                                 rel=0.01)  # fmt: skip
    shell = s.chart == 0
    assert np.allclose(np.hypot(s.points[shell, 1], s.points[shell, 2]), r)
    # the normals point inwards, towards the axis (where the drone flies)
    assert np.allclose(np.einsum("ij,ij->i", s.normals[shell], s.points[shell]), -r)
    assert len(s.charts) == 3 and set(np.unique(s.chart)) == {0, 1, 2}
