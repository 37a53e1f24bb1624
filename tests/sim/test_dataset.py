"""The simulator's detector dataset: labels from the patches' visible pixels, the reserved
evaluation seeds, and a dataset `detect train` reads."""

import csv
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from aeroinspect.cli import main
from aeroinspect.detect.data import load_dataset, load_sample, read_voc
from aeroinspect.errors import ConfigError
from aeroinspect.sim.dataset import HELD_OUT, DatasetConfig, _look_at, label_view, write_dataset
from aeroinspect.sim.scene import Simulation, project_patches
from aeroinspect.sim.world import PatchSpec, VesselConfig


def look(sim: Simulation, eye, target) -> None:
    """Put the left camera at ``eye`` looking at ``target``."""
    T_wc = _look_at(np.asarray(eye, float), np.asarray(target, float), 0.0)
    sim.set_pose(T_wc @ np.linalg.inv(sim.world.rig.T_body_cam()))


def test_a_patch_in_plain_view_is_labelled_with_its_projected_box() -> None:
    config = VesselConfig(placed=(PatchSpec("nubby", 3.5, 0.0, (0.12, 0.08), angle=0.3),))
    with Simulation(config) as sim:
        look(sim, (3.3, 0.1, 0.05), (3.5, 1.2, 0.0))
        labels = label_view(sim)
        (projected,) = project_patches(
            sim.world.patches, sim.camera_pose(), sim.world.rig.K, (752, 480)
        )
    (label,) = labels
    assert label.kind == "nubby" and label.index == 0
    assert label.visible == 1.0 and not label.truncated
    # the projected corners' box (pixel centres) against the box of the visible pixels
    # (pixel edges): within a pixel and a half on every side
    np.testing.assert_allclose(label.box, np.add(projected.box, [0, 0, 1, 1]), atol=1.5)
    assert label.box[2] - label.box[0] > 60  # a real patch, not a sliver


def test_a_patch_behind_a_pipe_gets_no_label_and_one_beside_it_does() -> None:
    # pipe 2 stands at x = 5.48, y = 0 (5 cm radius): from y = −1 it hides ±11 cm of the
    # wall at y = +1.22 behind it; the 8 cm patch there is hidden, the one at x = 4.4 not
    hidden = PatchSpec("fastener", 5.48, 0.0, (0.04, 0.04))
    beside = PatchSpec("bar", 4.4, 0.0, (0.15, 0.05))
    with Simulation(VesselConfig(placed=(hidden, beside))) as sim:
        look(sim, (5.48, -1.0, 0.0), (5.48, 1.2, 0.0))
        seen = {label.index: label for label in label_view(sim)}
        clear = sim.camera.segmentation(sim.data, hide=(1, 2))
        in_frame = int((clear == sim.model.geom("patch0").id).sum())
    assert in_frame > 100  # in the frame, unoccluded: the pipe alone hides it
    assert 0 not in seen
    assert 1 in seen and seen[1].kind == "bar" and seen[1].visible > 0.9


def test_a_patch_cut_off_by_the_frame_is_labelled_truncated() -> None:
    config = VesselConfig(placed=(PatchSpec("exfoliation", 3.5, 0.0, (0.2, 0.2)),))
    with Simulation(config) as sim:
        look(sim, (3.5, 0.6, 0.0), (3.05, 1.2, 0.0))  # the patch at the image's right edge
        (label,) = label_view(sim)
    assert label.truncated and label.box[2] == 752


def test_the_evaluation_seeds_are_never_trained_on() -> None:
    with pytest.raises(ConfigError, match="reserved for evaluation"):
        DatasetConfig(vessels=20, first_seed=990)
    with pytest.raises(ConfigError, match="only the reserved"):
        DatasetConfig(vessels=10, first_seed=1095, held_out=True)
    assert DatasetConfig(vessels=10, first_seed=1000, held_out=True).seeds[-1] == 1009


def test_random_layouts_differ_by_seed_and_never_overlap() -> None:
    from aeroinspect.sim.world import build_world

    a = build_world(VesselConfig(seed=3, layout="random")).patches
    b = build_world(VesselConfig(seed=4, layout="random")).patches
    assert len(a) == len(b) == 12
    assert not np.allclose([p.centre for p in a], [p.centre for p in b])
    assert len({p.kind for p in a + b}) == 4
    for i, p in enumerate(a):
        for q in a[i + 1 :]:
            assert np.linalg.norm(p.centre - q.centre) > 0.05


def test_a_written_dataset_is_one_detect_train_reads(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    config = DatasetConfig(vessels=2, views=4, width=188, patches=16)
    data = write_dataset(root, config)
    spec = load_dataset(data)
    assert len(spec.split("train")) == 4 and len(spec.split("val")) == 4
    assert spec.names == ("nubby", "bar", "fastener", "exfoliation")
    rows = list(csv.DictReader((root / "labels.csv").open()))
    assert rows, "sixteen patches a vessel and views aimed at them: some labels"
    for sample in spec.split("train") + spec.split("val"):
        image, boxes = load_sample(sample, spec.names)
        assert image.shape == (120, 188, 3)
        mine = [r for r in rows if r["image"] == sample.image.stem]
        assert len(boxes) == len(mine)
        voc = read_voc(root / "annotations" / sample.image.parent.name /
                       f"{sample.image.stem}.xml", spec.names, (188, 120))  # fmt: skip
        np.testing.assert_allclose(voc[:, 1:], boxes[:, 1:], atol=0.51)
        for row, box in zip(mine, boxes, strict=True):
            assert spec.names[int(box[0])] == row["class"]
            assert float(row["visible"]) >= config.min_visible


def test_cli_refuses_reserved_seeds_and_leaves_nothing(tmp_path: Path, capsys) -> None:
    out = tmp_path / "ds"
    code = main(["sim", "dataset", "-o", str(out), "--vessels", "3", "--first-seed", "999"])
    assert code == 2 and not out.exists()
    assert "reserved for evaluation" in capsys.readouterr().err


def test_each_vessel_draws_its_plating_and_the_views_stay_where_they_were() -> None:
    """The plating is drawn per vessel on a stream of its own: across seeds both kinds
    come up, and one vessel's views in either plating are taken from the same poses (the
    same labels), their images differing only by the steel."""
    from aeroinspect.sim.dataset import plating, views

    dc = DatasetConfig()
    assert {plating(dc, seed) for seed in range(12)} == {"unique", "tiled"}
    assert {plating(dc, seed) for seed in HELD_OUT} == {"unique", "tiled"}
    assert {plating(replace(dc, plates=("tiled",)), seed) for seed in range(12)} == {"tiled"}
    got = {}
    for plates in (("tiled",), ("unique",)):
        dc = DatasetConfig(vessels=1, views=2, patches=6, plates=plates)
        got[plates] = list(views(dc, 3))
    (a, la), (b, lb) = got[("tiled",)][1], got[("unique",)][1]
    assert [lab.box for lab in la] == [lab.box for lab in lb]
    assert np.abs(a.astype(float) - b.astype(float)).mean() > 5
    with pytest.raises(ConfigError, match="plates"):
        DatasetConfig(plates=("marble",))


def test_cli_refuses_an_unknown_plating(tmp_path: Path, capsys) -> None:
    out = tmp_path / "ds"
    code = main(["sim", "dataset", "-o", str(out), "--vessels", "1", "--plates", "marble"])
    assert code == 2 and not out.exists()
    assert "unknown --plates 'marble'" in capsys.readouterr().err


def test_half_the_views_are_sharp_and_the_light_is_drawn_log_uniform() -> None:
    """Each sensor effect applies with probability ``effects``: at 0.5 about one view in
    eight has none (the flights' frames are sharp and clean), at 0 none has any, at 1
    (the views before session 46) every one is degraded; the spotlight gain is
    log-uniform, so its median is the range's geometric mean and a fifth of the views are
    at most as bright as a flight at the default light."""
    from aeroinspect.sim.dataset import degrade, light_gain

    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
    clean = {}
    for effects in (0.0, 0.5, 1.0):
        dc = DatasetConfig(effects=effects, blur=(0.3, 1.2), noise=(1.0, 4.0),
                           motion_blur=(3.0, 9.0))  # fmt: skip
        draws = np.random.default_rng(1)
        clean[effects] = np.mean([np.array_equal(degrade(draws, image, dc), image)
                                  for _ in range(400)])  # fmt: skip
    assert clean[0.0] == 1.0 and clean[1.0] == 0.0
    assert 0.08 < clean[0.5] < 0.18  # (1/2)³
    dc = DatasetConfig()
    gains = np.array([light_gain(rng, dc) for _ in range(4000)])
    assert gains.min() >= 0.6 and gains.max() <= 6.0
    assert abs(np.median(gains) - np.sqrt(0.6 * 6.0)) < 0.1
    assert 0.18 < (gains <= 1.0).mean() < 0.27  # uniform draws gave 7 %
    uniform = np.array([light_gain(rng, replace(dc, light_log=False)) for _ in range(4000)])
    assert (uniform <= 1.0).mean() < 0.1
    with pytest.raises(ConfigError, match="effects"):
        DatasetConfig(effects=1.5)
    with pytest.raises(ConfigError, match="light"):
        DatasetConfig(light=(0.0, 2.0))
