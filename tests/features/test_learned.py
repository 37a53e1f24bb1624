"""Learned keypoints: the network's size and cost against SuperPoint's, its parts, the
extraction steps, and the MagicPoint teacher on a checkerboard."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from aeroinspect.datasets.synthetic import checkerboard_view
from aeroinspect.errors import InputError
from aeroinspect.features.learned import (
    DeformBlock,
    ExtractConfig,
    KeypointExtractor,
    LightKeypointNet,
    SuperPointNet,
    deform_conv3x3,
    flops,
    heatmap,
    load_magicpoint,
    nms,
    parameters,
    sample_descriptors,
)
from aeroinspect.features.learned.extract import select
from aeroinspect.features.learned.model import LightConfig


def test_ours_is_under_a_quarter_of_superpoints_flops_and_a_million_parameters() -> None:
    """Acceptance (size): both counted by torch.utils.flop_counter at 240×320."""
    ours, sp = LightKeypointNet(), SuperPointNet()
    f_ours, per_op = flops(ours)
    f_sp, _ = flops(sp)
    assert 12.5e9 < f_sp < 13.5e9 and 1.25e6 < parameters(sp) < 1.35e6  # SuperPoint's known size
    assert f_ours <= f_sp / 4 and parameters(ours) <= 1_000_000
    assert per_op["torchvision.deform_conv2d"] > 0  # the deformable convolutions are counted


def test_deformable_flops_are_the_same_for_both_implementations() -> None:
    from torchvision.ops import deform_conv2d

    x, offset, weight = (
        torch.zeros(1, 8, 16, 16),
        torch.zeros(1, 18, 16, 16),
        torch.zeros(4, 8, 3, 3),
    )
    expected = 2 * (4 * 16 * 16 * 8 * 9) + 7 * (8 * 9 * 16 * 16)
    _, ours = flops_of(lambda t: deform_conv3x3(t, offset, weight), x)
    _, theirs = flops_of(lambda t: deform_conv2d(t, offset, weight, padding=1), x)
    assert sum(ours.values()) == expected == theirs["torchvision.deform_conv2d"]


def test_our_deformable_convolution_is_torchvisions() -> None:
    from torchvision.ops import deform_conv2d

    g = torch.Generator().manual_seed(0)
    x, weight = torch.randn(2, 8, 13, 17, generator=g), torch.randn(5, 8, 3, 3, generator=g)
    offset = 2.5 * torch.randn(2, 18, 13, 17, generator=g)  # taps land off the image too
    assert torch.allclose(deform_conv3x3(x, offset, weight),
                          deform_conv2d(x, offset, weight, padding=1), atol=1e-4)  # fmt: skip


def flops_of(fn, x):
    from torch.utils.flop_counter import FlopCounterMode

    from aeroinspect.features.learned.cost import _custom

    counter = FlopCounterMode(display=False, custom_mapping=_custom())
    with counter, torch.no_grad():
        fn(x)
    per = {str(k): int(v) for k, v in counter.get_flop_counts()["Global"].items()}
    return counter.get_total_flops(), per


def test_shapes() -> None:
    semi, desc = LightKeypointNet().eval()(torch.zeros(2, 1, 240, 320))
    assert semi.shape == (2, 65, 30, 40) and desc.shape == (2, 256, 30, 40)


def test_zero_offsets_make_a_plain_convolution() -> None:
    block = DeformBlock(6, 5).eval()
    x = torch.randn(1, 6, 12, 12)
    with torch.no_grad():
        assert torch.count_nonzero(block.offset(x)) == 0  # offsets start at zero
        plain = torch.nn.functional.conv2d(x, block.weight, padding=1)
        expected = torch.nn.functional.elu(block.bn(plain))
        assert torch.allclose(block(x), expected, atol=1e-5)
        block.train()  # the training-time implementation gives the same (BN aside)
        block.bn.eval()
        assert torch.allclose(block(x), expected, atol=1e-5)


def test_onnx_export_matches_pytorch(tmp_path: Path) -> None:
    import onnxruntime as ort

    net = LightKeypointNet().eval()
    x = torch.rand(1, 1, 240, 320, generator=torch.Generator().manual_seed(0))
    torch.onnx.export(net, (x,), str(tmp_path / "k.onnx"), input_names=["image"],
                      output_names=["semi", "desc"], opset_version=19, dynamo=True,
                      external_data=False)  # fmt: skip
    got = ort.InferenceSession(str(tmp_path / "k.onnx")).run(None, {"image": x.numpy()})
    with torch.no_grad():
        ref = net(x)
    for a, b in zip(got, ref, strict=True):
        assert np.abs(a - b.numpy()).max() < 1e-4


def test_heatmap_unfolds_cells_to_pixels() -> None:
    semi = torch.full((1, 65, 2, 3), -10.0)
    semi[0, 64] = 10.0  # "no keypoint" everywhere…
    semi[0, 64, 1, 2], semi[0, 8 * 5 + 3, 1, 2] = -10.0, 10.0  # …but row 5, col 3 of cell (1, 2)
    heat = heatmap(semi)[0]
    assert heat.shape == (16, 24)
    y, x = np.unravel_index(int(heat.argmax()), heat.shape)
    assert (y, x) == (8 + 5, 16 + 3) and heat[y, x] > 0.99


def test_nms_keeps_only_local_maxima() -> None:
    heat = torch.zeros(1, 20, 20)
    heat[0, 5, 5], heat[0, 5, 7], heat[0, 15, 15] = 0.9, 0.5, 0.4
    kept = nms(heat, radius=4)[0]
    assert kept[5, 5] == 0.9 and kept[5, 7] == 0 and kept[15, 15] == 0.4


@pytest.mark.parametrize("radius", [1, 4])
def test_nms_equals_max_pooling(radius: int) -> None:
    """The dilation NMS is exactly the ``max_pool2d`` one, ties and image borders
    included (heatmaps quantised to force ties)."""
    from torch.nn import functional

    gen = torch.Generator().manual_seed(0)
    heat = torch.round(torch.rand(3, 37, 53, generator=gen) * 20) / 20
    size = 2 * radius + 1
    peak = functional.max_pool2d(heat[:, None], size, stride=1, padding=radius)[:, 0]
    want = torch.where(heat == peak, heat, torch.zeros_like(heat))
    assert torch.equal(nms(heat, radius), want) and int((want > 0).sum()) > 20


def test_subpixel_refinement_finds_a_peak_between_pixels() -> None:
    """A smooth peak at (12.3, 7.8): whole pixels give (12, 8); the parabolas move it
    within 0.1 px of the truth; without ``subpixel`` nothing moves."""
    ys, xs = torch.meshgrid(torch.arange(20.0), torch.arange(30.0), indexing="ij")
    heat = torch.exp(-((xs - 12.3) ** 2 + (ys - 7.8) ** 2) / (2 * 1.5**2))
    whole, _ = select(heat, 0.1, 4, 2, None)
    fine, scores = select(heat, 0.1, 4, 2, None, subpixel=True)
    np.testing.assert_array_equal(whole, [[12, 8]])
    assert np.abs(fine - [12.3, 7.8]).max() < 0.1 and scores[0] == heat[8, 12]
    with pytest.raises(InputError, match="border"):
        KeypointExtractor(LightKeypointNet(), ExtractConfig(border=0, subpixel=True))


def test_descriptors_at_cell_centres_are_the_cells_vectors() -> None:
    desc = torch.randn(1, 16, 4, 5)
    xy = np.array([[8 * 2 + 3.5, 8 * 1 + 3.5], [3.5, 3.5]], np.float32)
    d = sample_descriptors(desc, xy)
    expected = torch.nn.functional.normalize(desc[0, :, [1, 0], [2, 0]].T, dim=1).numpy()
    assert np.allclose(d, expected, atol=1e-5) and np.allclose(np.linalg.norm(d, axis=1), 1)


@pytest.fixture(scope="module")
def teacher(shared_data: Path):
    return load_magicpoint(shared_data / "keypoint_weights/magicpoint_shaofengzeng/mg_coco_s2.pth")


def test_teacher_finds_the_checkerboard_corners(teacher) -> None:
    """Acceptance: the MagicPoint weights load and detect a synthetic board's corners."""
    K = np.array([[300, 0, 160], [0, 300, 120], [0, 0, 1.0]])
    image = checkerboard_view(K, np.zeros(5), (320, 240), np.array([0.2, -0.3, 0.1]),
                              np.array([-0.12, -0.08, 0.5]))  # fmt: skip
    found, corners = cv2.findChessboardCorners(image, (9, 6))
    assert found
    corners = corners.reshape(-1, 2)
    kp = KeypointExtractor(teacher, ExtractConfig(top_k=None))(image)
    dist = np.linalg.norm(corners[:, None] - kp.xy[None], axis=2)
    assert (dist.min(axis=1) < 3.0).mean() >= 0.95  # (nearly) every inner corner
    assert kp.descriptors.shape == (len(kp), 0)  # detector only
    flat = KeypointExtractor(teacher)(np.full((240, 320), 128, np.uint8))
    # a blank image: at most a few weak responses to the zero padding at the border
    assert len(flat) <= 5 and (len(flat) == 0 or flat.scores.max() < 0.1 * kp.scores.max())


def test_bad_teacher_files(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such"):
        load_magicpoint(tmp_path / "none.pth")
    torch.save({"x": torch.zeros(1)}, tmp_path / "other.pth")
    with pytest.raises(InputError, match="not a MagicPoint checkpoint"):
        load_magicpoint(tmp_path / "other.pth")
    with pytest.raises(InputError, match="grey uint8"):
        KeypointExtractor(LightKeypointNet())(np.zeros((16, 16, 3), np.uint8))


def test_training_loss_falls_and_the_student_beats_chance(tmp_path: Path) -> None:
    """Seconds of training on three generated 96×128 scenes labelled by FAST, without the
    darkening (``darkest=1``): this checks that the student learns; a few hundred steps
    are too few to learn frames darkened to ×0.03 as well."""
    from aeroinspect.datasets.synthetic import inspection_scene
    from aeroinspect.features.learned.train import TrainConfig, load_keypoint_model, train

    images = [inspection_scene(96, 128, seed=s) for s in range(3)]
    fast = cv2.FastFeatureDetector_create(40)
    labels = [np.array([k.pt for k in sorted(fast.detect(im), key=lambda k: -k.response)][:60],
                       np.float32) for im in images]  # fmt: skip
    config = TrainConfig(steps=150, batch=4, lr=3e-3, crop=(64, 96), log_every=10, darkest=1.0)
    rows = train(images, labels, tmp_path, config)
    assert rows[-1]["loss"] < 0.4 * rows[0]["loss"]
    assert (tmp_path / "log.csv").is_file() and (tmp_path / "loss.png").is_file()
    student = KeypointExtractor(load_keypoint_model(tmp_path / "last.pt"),
                                ExtractConfig(threshold=0.0, top_k=60))  # fmt: skip
    kp = student(images[0])
    hit = np.linalg.norm(kp.xy[:, None] - labels[0][None], axis=2).min(axis=1) < 3
    rng = np.random.default_rng(0)
    chance = rng.uniform([0, 0], [128, 96], (2000, 2))
    base = np.linalg.norm(chance[:, None] - labels[0][None], axis=2).min(axis=1) < 3
    assert hit.mean() > 2 * base.mean()
    assert kp.descriptors.shape == (60, 256)


def test_the_contrastive_loss_rewards_descriptors_that_pick_their_partner() -> None:
    """Distinct cell vectors matched to themselves under a shift of whole cells score
    near 0; the same maps with b's cells shuffled, or constant maps, score high."""
    from aeroinspect.features.learned.train import TrainConfig, contrastive_loss

    config = TrainConfig(desc_loss="nce", temperature=0.05)
    gen = torch.Generator().manual_seed(0)
    da = torch.nn.functional.normalize(torch.randn(1, 64, 8, 10, generator=gen), dim=1)
    db = torch.roll(da, shifts=(-1, -1), dims=(2, 3))  # b = a moved up-left by one cell
    H = torch.tensor([[[1.0, 0, -8], [0, 1, -8], [0, 0, 1]]])
    xy = np.stack(np.meshgrid(np.arange(2, 7) * 8 + 3.5, np.arange(2, 6) * 8 + 3.5), -1)
    points = [xy.reshape(-1, 2)]
    good = contrastive_loss(da, db, points, H, config, gen)
    shuffled = db.reshape(1, 64, -1)[:, :, torch.randperm(80, generator=gen)].reshape(db.shape)
    bad = contrastive_loss(da, shuffled, points, H, config, gen)
    flat = contrastive_loss(torch.ones_like(da), torch.ones_like(db), points, H, config, gen)
    assert good < 0.01 and bad > 1.0
    assert flat == pytest.approx(np.log(len(points[0])), rel=1e-4)  # chance: log N
    lone = contrastive_loss(da, db, [np.array([[300.0, 300.0]])], H, config, gen)
    assert lone == 0.0  # no keypoint lands inside b: nothing to learn from


def test_nce_training_starts_from_a_checkpoint_and_its_descriptor_loss_falls(
    tmp_path: Path,
) -> None:
    from aeroinspect.datasets.synthetic import inspection_scene
    from aeroinspect.features.learned.train import TrainConfig, train

    images = [inspection_scene(96, 128, seed=s) for s in range(3)]
    fast = cv2.FastFeatureDetector_create(40)
    labels = [np.array([k.pt for k in fast.detect(im)][:60], np.float32) for im in images]
    first = TrainConfig(steps=2, batch=2, crop=None)
    small = LightConfig(widths=(8, 8, 16, 16), head=32, descriptor=32)
    train(images, labels, tmp_path / "a", first, small)
    config = TrainConfig(steps=60, batch=4, lr=3e-3, crop=None, desc_loss="nce", log_every=5)
    rows = train(images, labels, tmp_path / "b", config, init=tmp_path / "a" / "last.pt")
    assert np.mean([r["descriptor"] for r in rows[-3:]]) < 0.6 * rows[0]["descriptor"]
    saved = torch.load(tmp_path / "b" / "last.pt", weights_only=True)
    assert saved["config"]["descriptor"] == 32  # the checkpoint's shape, not the default
    with pytest.raises(InputError, match="desc_loss"):
        train(images, labels, tmp_path / "c", TrainConfig(steps=1, desc_loss="triplet"))
    with pytest.raises(InputError, match="temperature"):
        train(images, labels, tmp_path / "c", TrainConfig(steps=1, temperature=0.0))
    with pytest.raises(InputError, match="darkest"):
        train(images, labels, tmp_path / "c", TrainConfig(steps=1, darkest=0.0))


def test_soft_targets_of_a_heatmap_are_the_softmax_it_came_from() -> None:
    from aeroinspect.features.learned.train import distill_loss, soft_cell_targets

    gen = torch.Generator().manual_seed(2)
    semi = torch.randn(2, 65, 4, 5, generator=gen) * 3
    q = soft_cell_targets(heatmap(semi))
    assert torch.allclose(q, torch.softmax(semi, 1), atol=1e-6)
    ones = torch.ones(2, 4, 5)
    assert distill_loss(semi, q, ones) == pytest.approx(0.0, abs=1e-5)
    other = torch.randn(2, 65, 4, 5, generator=gen)
    assert distill_loss(other, q, ones) > 0.5
    # only valid cells count: a wrong prediction in masked-out cells costs nothing
    mixed, valid = semi.clone(), ones.clone()
    mixed[:, :, :, 0], valid[:, :, 0] = other[:, :, :, 0], 0
    assert distill_loss(mixed, q, valid) == pytest.approx(0.0, abs=1e-5)
    # a heatmap whose cell sums exceed 1 (a crop across cells) still gives distributions
    q2 = soft_cell_targets(torch.full((1, 8, 8), 0.05))
    assert torch.allclose(q2.sum(1), torch.ones(1, 1, 1)) and q2[0, 64].item() == 0.0


def test_distillation_pulls_the_student_toward_the_teachers_heatmap(tmp_path: Path) -> None:
    """With the teacher's heatmaps given, the soft term is logged and falls, and the
    student ends nearer the teacher's distribution than the same run without it."""
    from aeroinspect.datasets.synthetic import inspection_scene
    from aeroinspect.features.learned.train import (
        TrainConfig,
        distill_loss,
        load_keypoint_model,
        soft_cell_targets,
        train,
    )

    images = [inspection_scene(96, 128, seed=s) for s in range(3)]
    fast = cv2.FastFeatureDetector_create(40)
    labels = [np.array([k.pt for k in fast.detect(im)][:60], np.float32) for im in images]
    # a stand-in teacher heatmap with graded peaks at the FAST corners
    heats = []
    for im, xy in zip(images, labels, strict=True):
        h = np.zeros(im.shape, np.float32)
        p = np.rint(xy).astype(int)
        h[p[:, 1], p[:, 0]] = np.linspace(0.3, 0.02, len(p))
        heats.append(h)
    small = LightConfig(widths=(8, 8, 16, 16), head=32, descriptor=32)
    config = TrainConfig(steps=80, batch=4, lr=3e-3, crop=None, log_every=5, darkest=1.0,
                         desc_loss="nce", seed=1, distill_weight=4.0)  # fmt: skip
    rows = train(images, labels, tmp_path / "kd", config, small, heats=heats)
    assert "distill" in rows[0]
    assert np.mean([r["distill"] for r in rows[-3:]]) < 0.5 * rows[0]["distill"]
    train(images, labels, tmp_path / "hard", config, small)

    def gap(run: str) -> float:
        net = load_keypoint_model(tmp_path / run / "last.pt")
        x = torch.from_numpy(np.stack(images)).float()[:, None] / 255
        with torch.no_grad():
            semi = net(x)[0]
        target = soft_cell_targets(torch.from_numpy(np.stack(heats)))
        return distill_loss(semi, target, torch.ones(semi.shape[0], *semi.shape[2:])).item()

    assert gap("kd") < 0.8 * gap("hard")  # 1.30 against 1.91 when written
    with pytest.raises(InputError, match="heatmap"):
        train(images, labels, tmp_path / "c", TrainConfig(steps=1), heats=heats[:2])
    with pytest.raises(InputError, match="distill_weight"):
        train(images, labels, tmp_path / "c", TrainConfig(steps=1, distill_weight=-1.0))


def test_homography_round_trip_and_labels(teacher) -> None:
    from aeroinspect.datasets.synthetic import inspection_scene
    from aeroinspect.features.learned.adaptation import adapted_heatmap, teacher_heatmap
    from aeroinspect.features.learned.homography import random_homography, warp_points

    rng = np.random.default_rng(3)
    H = random_homography(rng, (320, 240))
    xy = rng.uniform(0, 200, (10, 2))
    assert np.allclose(warp_points(warp_points(xy, H), np.linalg.inv(H)), xy)
    image = inspection_scene(240, 320, seed=2)
    single = teacher_heatmap(teacher, image)
    adapted = adapted_heatmap(teacher, image, 4, np.random.default_rng(0))
    assert adapted.shape == single.shape and np.isfinite(adapted).all()
    assert not np.allclose(adapted, single)  # the warps changed the estimate


def test_random_crop_keeps_and_shifts_the_keypoints_inside() -> None:
    from aeroinspect.features.learned.train import random_crop

    image = np.arange(96 * 128, dtype=np.int64).reshape(96, 128)
    gx, gy = np.meshgrid(np.arange(2.0, 128, 7), np.arange(3.0, 96, 7))
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    crop, kept, heat = random_crop(image, xy, (32, 64), np.random.default_rng(3), image * 2)
    assert crop.shape == (32, 64) and 20 <= len(kept) < len(xy)
    assert np.array_equal(heat, crop * 2)  # the heatmap is cut by the same window
    ky, kx = np.rint(kept[:, 1]).astype(int), np.rint(kept[:, 0]).astype(int)
    # each kept point sits on the crop pixel that holds the image pixel it came from
    original = {(int(x), int(y)) for x, y in xy}
    for value in crop[ky, kx]:
        y, x = divmod(int(value), 128)
        assert (x, y) in original
    same, all_kept, no_heat = random_crop(image, xy, None, np.random.default_rng(3))
    assert same is image and all_kept is xy and no_heat is None


def test_a_crop_that_does_not_fit_is_refused(tmp_path: Path) -> None:
    from aeroinspect.features.learned.train import TrainConfig, train

    images = [np.zeros((64, 64), np.uint8)]
    with pytest.raises(InputError, match="crop"):
        train(images, [np.zeros((0, 2))], tmp_path, TrainConfig(steps=1, crop=(128, 160)))
    with pytest.raises(InputError, match="crop"):
        train(images, [np.zeros((0, 2))], tmp_path, TrainConfig(steps=1, crop=(60, 64)))


def test_synthetic_shapes_are_seeded_and_their_corners_lie_on_corners() -> None:
    from aeroinspect.features.learned.data import synthetic_shapes

    a, xy = synthetic_shapes(seed=4)
    b, xy_b = synthetic_shapes(seed=4)
    assert a.shape == (240, 320) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(xy, xy_b)
    counts = [len(synthetic_shapes(seed=s)[1]) for s in range(20)]
    assert sum(counts) > 100  # most images hold corners
    # a labelled corner has a strong Harris response nearby; a random pixel mostly does not
    found, random = [], []
    rng = np.random.default_rng(0)
    for s in range(10):
        image, pts = synthetic_shapes(seed=s)
        harris = cv2.cornerHarris(image.astype(np.float32), 3, 3, 0.04)
        strong = harris > 0.01 * harris.max()
        near = cv2.dilate(strong.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
        found += [near[int(round(y)), int(round(x))] for x, y in pts]
        random += [near[y, x] for x, y in rng.integers((0, 0), (320, 240), (50, 2))]
    assert np.mean(found) > 0.8 and np.mean(found) > 2 * np.mean(random)


def test_dead_leaves_are_seeded_covered_and_full_of_corners() -> None:
    """Dead leaves: one image per seed, many grey levels, and more Shi–Tomasi corners
    than the synthetic shapes give."""
    from aeroinspect.features.learned.data import dead_leaves, synthetic_shapes

    a, b = dead_leaves(seed=3), dead_leaves(seed=3)
    assert a.shape == (240, 320) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, dead_leaves(seed=4))
    assert dead_leaves(seed=0, size=(160, 96)).shape == (96, 160)

    def corners(image: np.ndarray) -> int:
        found = cv2.goodFeaturesToTrack(image, 1000, 0.05, 4)
        return 0 if found is None else len(found)

    leaves = [corners(dead_leaves(seed=s)) for s in range(5)]
    shapes = [corners(synthetic_shapes(seed=s)[0]) for s in range(5)]
    assert min(leaves) > 100 and np.median(leaves) > 2 * np.median(shapes)
    # many leaves of many greys: the commonest grey level (often a leaf saturated at 0 or
    # 255, as a camera would clip it) covers under a fifth of most images
    commonest = [np.bincount(dead_leaves(seed=s).ravel()).max() / (240 * 320) for s in range(5)]
    assert np.median(commonest) < 0.2


def test_darkening_reaches_the_dimmest_frames_in_whole_grey_levels() -> None:
    from aeroinspect.features.learned.train import TrainConfig, photometric

    rng = np.random.default_rng(0)
    image = np.full((32, 32), 200, np.uint8)
    darkest = TrainConfig().darkest
    means = np.array([photometric(image, rng, darkest).mean() for _ in range(400)])
    assert means.min() < 200 * darkest * 2 and means.max() > 150
    assert (means < 20).mean() > 0.1  # darker than the old floor (×0.15) for many pairs


def test_a_teacher_trains_on_synthetic_shapes_and_loads(tmp_path: Path) -> None:
    from aeroinspect.features.learned.data import synthetic_shapes
    from aeroinspect.features.learned.teacher import TeacherConfig, load_teacher, train_teacher

    config = TeacherConfig(arch="light", steps=60, batch=8, size=(96, 64), log_every=5)
    rows = train_teacher(tmp_path, config)
    assert np.mean([r["loss"] for r in rows[-3:]]) < 0.7 * rows[0]["loss"]
    teacher = load_teacher(tmp_path / "teacher.pt")
    at_corners, elsewhere = [], []
    for s in range(100, 110):  # shapes it never saw
        image, xy = synthetic_shapes(seed=s, size=(96, 64))
        x = torch.from_numpy(image).float()[None, None] / 255.0
        with torch.no_grad():
            heat = heatmap(teacher(x))[0].numpy()
        peak = cv2.dilate(heat, np.ones((5, 5), np.uint8))
        at_corners += [peak[int(round(y)), int(round(x))] for x, y in xy]
        elsewhere.append(peak.mean())
    assert np.mean(at_corners) > 1.2 * np.mean(elsewhere)  # it has begun to find corners
    semi = teacher(torch.zeros(1, 1, 64, 96))
    assert semi.shape == (1, 65, 8, 12)
    with pytest.raises(InputError, match="no such teacher"):
        load_teacher(tmp_path / "none.pt")
    torch.save({"teacher": "vgg", "model": {}}, tmp_path / "odd.pt")
    with pytest.raises(InputError, match="unknown teacher architecture"):
        load_teacher(tmp_path / "odd.pt")


def test_the_onnx_export_matches_pytorch_at_any_size(tmp_path: Path) -> None:
    from aeroinspect.features.learned.deploy import OnnxKeypointNet, export_onnx

    torch.manual_seed(3)
    net = LightKeypointNet().eval()
    for bn in (m for m in net.modules() if isinstance(m, torch.nn.BatchNorm2d)):
        bn.running_mean.uniform_(-0.2, 0.2)  # statistics of a trained network, not identity
        bn.running_var.uniform_(0.5, 2.0)
    onnx = OnnxKeypointNet(export_onnx(net, tmp_path / "kp.onnx", size=(64, 96)))
    for shape in ((240, 320), (120, 200)):
        x = torch.rand(1, 1, *shape, generator=torch.Generator().manual_seed(0))
        with torch.no_grad():
            semi, desc = net(x)
        semi_o, desc_o = onnx(x)
        assert semi_o.shape == semi.shape and desc_o.shape == desc.shape
        assert (semi - semi_o).abs().max() < 1e-4 and (desc - desc_o).abs().max() < 1e-4
    (tmp_path / "bad.onnx").write_bytes(b"nope")
    with pytest.raises(InputError, match="not an ONNX model"):
        OnnxKeypointNet(tmp_path / "bad.onnx")


def test_elu_is_rewritten_into_the_same_function() -> None:
    """Every Elu with 0 < α ≤ 1 becomes vectorised operators with the same outputs; one
    with α > 1 (where the max form would be wrong) is left as it is."""
    import onnx
    import onnxruntime as ort
    from onnx import TensorProto, helper

    from aeroinspect.features.learned.deploy import vectorised_elu

    def graph() -> onnx.ModelProto:
        nodes = [helper.make_node("Elu", ["x"], ["a"], alpha=1.0),
                 helper.make_node("Elu", ["a"], ["b"], alpha=0.3),
                 helper.make_node("Elu", ["b"], ["y"], alpha=2.0)]  # fmt: skip
        io = [helper.make_tensor_value_info(n, TensorProto.FLOAT, [3, 50]) for n in "xy"]
        g = helper.make_graph(nodes, "elu", io[:1], io[1:])
        return helper.make_model(g, opset_imports=[helper.make_opsetid("", 19)], ir_version=9)

    rewritten = graph()
    assert vectorised_elu(rewritten) == 2
    ops = [n.op_type for n in rewritten.graph.node]
    assert ops.count("Elu") == 1 and ops[-1] == "Elu" and "Max" in ops
    x = np.linspace(-6, 4, 150, dtype=np.float32).reshape(3, 50)
    run = [ort.InferenceSession(m.SerializeToString(), providers=["CPUExecutionProvider"])
           .run(None, {"x": x})[0] for m in (graph(), rewritten)]  # fmt: skip
    np.testing.assert_allclose(run[1], run[0], atol=1e-6)
    assert run[0].min() < -0.25  # the negative branches were exercised


def test_the_cosine_schedule_runs_from_the_base_rate_to_its_floor() -> None:
    from aeroinspect.features.learned.train import cosine_lr

    opt = torch.optim.Adam([torch.zeros(1, requires_grad=True)], lr=1.0)
    assert cosine_lr(opt, 1e-3, 0.05, 0, 100, None, 0.0) == pytest.approx(1e-3)
    assert cosine_lr(opt, 1e-3, 0.05, 50, 100, None, 0.0) == pytest.approx(0.525e-3)
    assert cosine_lr(opt, 1e-3, 0.05, 100, 100, None, 0.0) == pytest.approx(0.05e-3)
    # a time budget that is further on than the step count wins
    assert cosine_lr(opt, 1e-3, 0.05, 1, 100, 10.0, 10.0) == pytest.approx(0.05e-3)
    assert opt.param_groups[0]["lr"] == pytest.approx(0.05e-3)


def test_staged_deformable_convolutions_equal_onnx_runtimes_operator() -> None:
    """The shipped network with its DeformConv nodes as compiled sampling plus ORT's
    matrix product gives ORT's own outputs (to float rounding), at two sizes."""
    from aeroinspect.features.frontend import DEFAULT_KEYPOINT_MODEL
    from aeroinspect.features.learned.deploy import OnnxKeypointNet

    staged = OnnxKeypointNet(DEFAULT_KEYPOINT_MODEL, threads=1)
    plain = OnnxKeypointNet(DEFAULT_KEYPOINT_MODEL, threads=1, staged=False)
    assert staged.staged and not plain.staged and staged.outputs == plain.outputs
    rng = np.random.default_rng(0)
    for shape in ((240, 376), (64, 96)):
        image = cv2.GaussianBlur(rng.random(shape).astype(np.float32), (0, 0), 1.5)
        x = torch.from_numpy(image)[None, None]
        for a, b in zip(staged(x), plain(x), strict=True):
            assert a.shape == b.shape
            assert (a - b).abs().max() < 1e-3 * max(1.0, float(b.abs().max()))


def test_a_deformable_convolution_of_another_form_is_left_to_onnx_runtime() -> None:
    """Stride 2 (or a mask, groups, dilation) is not what the compiled sampling does: the
    graph is not split."""
    from onnx import TensorProto, helper, numpy_helper

    from aeroinspect.features.learned.staged import split_deform_convs

    w = numpy_helper.from_array(np.zeros((4, 4, 3, 3), np.float32), "w")
    node = helper.make_node("DeformConv", ["x", "w", "off"], ["y"], strides=[2, 2], pads=[1] * 4)
    io = [helper.make_tensor_value_info(n, TensorProto.FLOAT, None) for n in ("x", "off", "y")]
    graph = helper.make_graph([node], "g", io[:2], io[2:], [w])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 19)], ir_version=9)
    assert split_deform_convs(model) == ([], [])


def test_the_compiled_descriptor_sampling_is_grid_samples() -> None:
    """The runtime's compiled sampling equals the differentiable one training uses, also
    for points near and past the map's edge (zero padding)."""
    from aeroinspect.features.learned.extract import sample_descriptors, sample_map

    rng = np.random.default_rng(0)
    desc = torch.from_numpy(rng.standard_normal((1, 64, 12, 20)).astype(np.float32))
    xy = np.column_stack([rng.uniform(-6, 166, 400), rng.uniform(-6, 102, 400)]).astype(np.float32)
    want = sample_map(desc, torch.from_numpy(xy)[None], 8)[0].numpy()
    got = sample_descriptors(desc, xy)
    assert got.shape == (400, 64) and np.abs(got - want).max() < 1e-5
    assert sample_descriptors(desc, xy[:0]).shape == (0, 64)
