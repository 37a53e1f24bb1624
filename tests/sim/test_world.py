"""The vessel world: MJCF, lighting, camera intrinsics, corrosion patches, Table 3.1."""

import mujoco
import numpy as np
import pytest

from aeroinspect.sim.scene import Simulation, project_patches, stereo_features
from aeroinspect.sim.world import VesselConfig, build_world


@pytest.fixture(scope="module")
def sim():
    with Simulation() as s:
        yield s


def test_the_mjcf_loads_with_the_vessel_and_the_uav() -> None:
    world = build_world()
    model = mujoco.MjModel.from_xml_string(world.xml, world.assets)
    names = {model.geom(i).name for i in range(model.ngeom)}
    assert {"shell0", "cap0", "cap1", "bar0", "pipe0", "patch0"} <= names
    assert model.nu == 4 and model.light("spot") is not None
    assert model.vis.headlight.active == 0  # no light but the spotlight
    assert len(world.patches) == 12
    assert {p.kind for p in world.patches} == {"nubby", "bar", "fastener", "exfoliation"}


def test_default_light_is_dark_and_scales(sim) -> None:
    left, right, _ = sim.camera.pair(sim.data)
    assert left.shape == (480, 752) and right.shape == (480, 752)
    assert left.mean() < 30  # SPEC §6: the first frame's mean grey level
    with Simulation(VesselConfig(light=3.0)) as bright:
        assert bright.camera.pair(bright.data)[0].mean() > 2 * left.mean()


def test_rendering_follows_the_intrinsics_and_patches_project_onto_their_pixels(sim) -> None:
    """Look straight at each patch from 0.8 m: the geom ids MuJoCo draws form the box that
    our pinhole model (fx = fy = 376, principal point at the image centre) predicts."""
    rig = sim.world.rig
    checked = 0
    for i, patch in enumerate(sim.world.patches[:6]):
        cam_pos = patch.centre + 0.8 * patch.normal
        z = -patch.normal  # camera looks at the patch
        x = np.cross(z, [1.0, 0, 0]) if abs(z[0]) < 0.9 else np.cross(z, [0, 0, 1.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        T_wc = np.eye(4)
        T_wc[:3, :3] = np.column_stack([x, y, z])
        T_wc[:3, 3] = cam_pos
        sim.set_pose(T_wc @ np.linalg.inv(rig.T_body_cam()))
        assert np.allclose(sim.camera_pose(), T_wc, atol=1e-9)
        seg = sim.camera.segmentation(sim.data)
        ys, xs = np.nonzero(seg == sim.model.geom(patch.name).id)
        (proj,) = [
            p for p in project_patches(sim.world.patches, T_wc, rig.K, (752, 480)) if p.index == i
        ]
        x0, y0, x1, y1 = proj.box
        assert abs(xs.min() - x0) <= 1.5 and abs(xs.max() - x1) <= 1.5
        assert abs(ys.min() - y0) <= 1.5 and abs(ys.max() - y1) <= 1.5
        checked += 1
    assert checked == 6


@pytest.mark.parametrize("plates, gain", [("unique", 2.0), ("tiled", 3.0)])
def test_table_3_1_in_the_dark_vessel(plates: str, gain: float) -> None:
    """Acceptance: ``orb`` finds < 500 left points (too few for ORB-SLAM3 to start);
    ``agcwd`` and ``afe`` give ≥ 3× its good stereo matches where the plates show no
    lengthwise seam (the tiled vessel: the thesis' 7.2×), ≥ 2× where rivet rows along the
    seams give raw ORB corners even in the dark (the default vessel: 2.3–2.5× measured)."""
    with Simulation(VesselConfig(plates=plates), start=(1.3, 0.0, 0.0)) as first:
        left, right, _ = first.camera.pair(first.data)
    rows = {r.frontend: r for r in stereo_features(left, right)}
    assert rows["orb"].left_points < 500
    assert rows["agcwd"].good_matches >= gain * rows["orb"].good_matches
    assert rows["afe"].good_matches >= gain * rows["orb"].good_matches


def _wall_views(config: VesselConfig, xs) -> list[np.ndarray]:
    """The left image looking at the +y wall from (x, 0.3, 0) for each x."""
    from scipy.spatial.transform import Rotation

    out = []
    with Simulation(config) as s:
        for x in xs:
            T = np.eye(4)
            T[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
            T[:3, 3] = [x, 0.3, 0.0]
            s.set_pose(T)
            out.append(s.camera.pair(s.data)[0].astype(float))
    return out


def test_tiled_plates_repeat_every_tile_and_unique_plates_do_not() -> None:
    """The tiled vessel looks the same 3.33 m further along the shell (one texture tile:
    MuJoCo lays it over 2 / texrepeat m); the unique one differs there as much as anywhere,
    at the same texture density and so at the same feature scale."""
    bare = dict(light=3.0, patches=0, bars=(), pipes=())
    period = 2 / 0.6
    for plates, alike in (("tiled", True), ("unique", False)):
        base, shifted, elsewhere = _wall_views(VesselConfig(plates=plates, **bare),
                                               (1.2, 1.2 + period, 1.2 + period / 2))  # fmt: skip
        same, other = np.abs(shifted - base).mean(), np.abs(elsewhere - base).mean()
        if alike:
            assert same < 0.5 * other, (same, other)
        else:
            assert same > 0.7 * other, (same, other)


def test_unique_plates_give_each_plate_and_cap_its_own_texture() -> None:
    from aeroinspect.sim.world import TEXTURE_DENSITY

    cfg = VesselConfig(plates="unique")
    world = build_world(cfg)
    model = mujoco.MjModel.from_xml_string(world.xml, world.assets)
    materials = {model.geom(f"shell{k}").matid[0] for k in range(cfg.segments)}
    materials |= {model.geom("cap0").matid[0], model.geom("cap1").matid[0]}
    assert len(materials) == cfg.segments + 2
    shell = model.texture("shell0")
    assert shell.width[0] == round(cfg.length * TEXTURE_DENSITY)
    tiled = build_world(VesselConfig(plates="tiled"))
    assert VesselConfig().plates == "unique"  # the default
    assert world.xml != tiled.xml and "shell0.png" not in tiled.assets
    with pytest.raises(ValueError, match="plate texturing"):
        VesselConfig(plates="marble")
