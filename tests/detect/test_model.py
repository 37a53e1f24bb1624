"""AMCD blocks, the loss, target assignment, training and export."""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from aeroinspect.detect.data import Augment, load_dataset
from aeroinspect.detect.deploy import export_onnx, gflops
from aeroinspect.detect.loss import amcd_loss, assign, ciou, decode, focal_bce
from aeroinspect.detect.model import AMCD, CBAM, AMCDConfig, DSConv, ImprovedSPP, parameter_count
from aeroinspect.detect.synth import write_synth
from aeroinspect.detect.train import (
    Loader,
    TrainConfig,
    evaluate,
    load_model,
    model_config,
    train,
)
from aeroinspect.errors import ConfigError, InputError


def test_block_shapes() -> None:
    x = torch.rand(2, 16, 40, 40)
    assert DSConv(16, 32, 2)(x).shape == (2, 32, 20, 20)
    assert ImprovedSPP()(x).shape == (2, 64, 40, 40)
    assert CBAM(16)(x).shape == x.shape
    outs = AMCD(AMCDConfig(4)).eval()(torch.rand(1, 3, 320, 320))
    assert [tuple(o.shape) for o in outs] == [
        (1, 3, 40, 40, 9),
        (1, 3, 20, 20, 9),
        (1, 3, 10, 10, 9),
    ]


def test_spp_concatenates_the_input_and_its_3_5_7_max_pools() -> None:
    x = torch.zeros(1, 1, 15, 15)
    x[0, 0, 7, 7] = 1.0
    y = ImprovedSPP()(x)[0]
    assert torch.equal(y[0], x[0, 0])
    assert [int(y[k].sum()) for k in (1, 2, 3)] == [9, 25, 49]  # the peak spread over k×k


def test_cbam_attends_and_never_amplifies() -> None:
    torch.manual_seed(0)
    block = CBAM(8)
    x = torch.rand(1, 8, 12, 12)
    y = block(x)
    assert torch.all(y <= x + 1e-7) and torch.all(y >= 0)  # both attentions lie in (0, 1)
    assert not torch.allclose(y / x, (y / x).flatten()[0])  # and vary over channels/space


def test_model_is_light() -> None:
    model = AMCD(AMCDConfig(4))
    assert parameter_count(model) * 4 / 1e6 < 6.1  # fp32 MB, the thesis' 6.1 MB
    assert gflops(model) < 1.0
    narrow = AMCD(AMCDConfig(4, width=0.5))
    assert parameter_count(narrow) < 0.4 * parameter_count(model)


def test_focal_term_weights_an_easy_negative_1e4_below_a_hard_one() -> None:
    logit = lambda p: torch.logit(torch.tensor([p]))  # noqa: E731
    zero = torch.zeros(1)
    easy = focal_bce(
        logit(0.01), zero, 0.5, 2.0
    ) / torch.nn.functional.binary_cross_entropy_with_logits(logit(0.01), zero)
    hard = focal_bce(
        logit(0.99), zero, 0.5, 2.0
    ) / torch.nn.functional.binary_cross_entropy_with_logits(logit(0.99), zero)
    assert float(easy / hard) == pytest.approx(1e-4, rel=0.05)


def test_assignment_on_hand_made_boxes() -> None:
    config = AMCDConfig(2)
    t = torch.tensor([[1.0, 85.0, 51.5, 116.0, 68.5], [0.0, 100.0, 100.0, 193.0, 218.0]])
    shapes = [(40, 40), (20, 20), (10, 10)]
    tg = assign([t], config, shapes)
    # box 1: 31×17 → anchor (31, 17), scale 0 (stride 8), centre (100.5, 60) → cell (12, 7)
    b, a, gy, gx = (v.tolist() for v in tg.index[0])
    assert (b, a, gy, gx) == ([0], [2], [7], [12]) and tg.cls[0].tolist() == [1]
    assert torch.allclose(tg.box[0][0], torch.tensor([0.5625, 0.5, 0.0, 0.0]), atol=1e-6)
    # box 2: 93×118 → the largest anchor (93, 118), scale 2 (stride 32)
    b, a, gy, gx = (v.tolist() for v in tg.index[2])
    assert (a, gy, gx) == ([2], [4], [4])
    assert tg.weight[2][0] == pytest.approx(2 - 93 * 118 / 320**2)


def test_loss_is_finite_and_decoding_inverts_the_targets() -> None:
    config = AMCDConfig(2)
    model = AMCD(config)
    t = [torch.tensor([[0.0, 40.0, 40.0, 80.0, 100.0]]), torch.zeros(0, 5)]
    loss, parts = amcd_loss(model(torch.rand(2, 3, 320, 320)), t, config)
    assert torch.isfinite(loss) and all(np.isfinite(v) for v in parts.values())
    loss.backward()
    # a raw map built from the targets decodes back to the box
    outs = [torch.full((1, 3, s, s, 7), -10.0) for s in (40, 20, 10)]
    tg = assign([t[0]], config, [(40, 40), (20, 20), (10, 10)])
    for s in range(3):
        b, a, gy, gx = tg.index[s]
        if len(b):
            box = tg.box[s][0]
            outs[s][b, a, gy, gx, :2] = torch.logit(box[:2])
            outs[s][b, a, gy, gx, 2:4] = box[2:]
            outs[s][b, a, gy, gx, 4:] = 10.0
    d = decode(outs, config)[0]
    best = d[d[:, 4].argmax(), :4]
    assert torch.allclose(best, t[0][0, 1:], atol=1e-3)


def test_multi_positive_assignment_gives_each_box_its_anchors_and_neighbour_cells() -> None:
    """YOLOv5's rule on the 31×17 box centred at (100.5, 60): every anchor within 4× of it
    (the three of stride 8 and 16, one of stride 32), in the centre's cell and the
    neighbours nearest the centre; every positive decodes back to the box."""
    config = AMCDConfig(2, xy_scale=2.0)
    t = torch.tensor([[1.0, 85.0, 51.5, 116.0, 68.5]])
    shapes = [(40, 40), (20, 20), (10, 10)]
    tg = assign([t], config, shapes)
    cells = [sorted(set(zip(tg.index[s][3].tolist(), tg.index[s][2].tolist(), strict=True)))
             for s in range(3)]  # fmt: skip
    assert cells[0] == [(12, 7), (13, 7)]  # g = (12.56, 7.5): the right neighbour only
    assert cells[1] == [(5, 3), (6, 3), (6, 4)]  # g = (6.28, 3.75): left and below
    assert cells[2] == [(2, 1), (3, 1), (3, 2)]
    assert [sorted(set(tg.index[s][1].tolist())) for s in range(3)] == [[0, 1, 2], [0, 1, 2], [1]]
    total = sum(len(tg.cls[s]) for s in range(3))
    assert total == 6 + 9 + 3
    assert sum(float(tg.share[s].sum()) for s in range(3)) == pytest.approx(1.0)
    assert sum(float(tg.weight[s].sum()) for s in range(3)) == pytest.approx(2 - 31 * 17 / 320**2)
    # every positive's raw values, put in an empty map alone, decode back to the box
    for s in range(3):
        for j in range(len(tg.cls[s])):
            _, a, gy, gx = (int(v[j]) for v in tg.index[s])
            off = tg.box[s][j]
            assert -0.5 < float(off[0]) < 1.5 and -0.5 < float(off[1]) < 1.5
            outs = [torch.full((1, 3, h, w, 7), -10.0) for h, w in shapes]
            outs[s][0, a, gy, gx, :2] = torch.logit((off[:2] + 0.5) / 2)
            outs[s][0, a, gy, gx, 2:4] = off[2:]
            outs[s][0, a, gy, gx, 4:] = 10.0
            d = decode(outs, config)[0]
            assert torch.allclose(d[d[:, 4].argmax(), :4], t[0, 1:], atol=1e-3)
    # YOLOv3's single rule (xy_scale 1) on the same box: one positive, its whole weight
    single = assign([t], AMCDConfig(2), shapes)
    assert [len(c) for c in single.cls] == [1, 0, 0] and float(single.share[0][0]) == 1.0


def test_ciou_of_hand_made_boxes_and_the_soft_focal_term() -> None:
    a = torch.tensor([[0.0, 0.0, 2.0, 2.0], [0.0, 0.0, 2.0, 2.0]])
    b = torch.tensor([[0.0, 0.0, 2.0, 2.0], [1.0, 0.0, 2.0, 2.0]])
    c = ciou(a, b)
    # identical: 1; shifted by 1: IoU 2/6 less centre distance² / enclosing diagonal² (1/13)
    assert c.tolist() == pytest.approx([1.0, 1 / 3 - 1 / 13], abs=1e-5)
    wide = ciou(torch.tensor([[0.0, 0.0, 4.0, 1.0]]), torch.tensor([[0.0, 0.0, 1.0, 4.0]]))
    iou = 1 / 7
    assert float(wide) < iou  # the aspect-ratio term costs the crossed boxes more
    # a soft target met exactly costs nothing; 0/1 targets keep the standard focal form
    logit = torch.logit(torch.tensor([0.7]))
    assert float(focal_bce(logit, torch.tensor([0.7]), 0.5, 2.0)) == pytest.approx(0.0)
    assert float(focal_bce(logit, torch.tensor([1.0]), 0.5, 2.0)) == pytest.approx(
        0.5 * 0.3**2 * -math.log(0.7), rel=1e-5
    )


def test_the_warm_up_lowers_the_bias_rate_and_raises_the_momentum() -> None:
    from aeroinspect.detect.train import _epochs_left, _warm

    cfg = TrainConfig(momentum=0.937, warmup_bias_lr=0.1, warmup_momentum=0.8)
    assert _warm(0, 10, 0.001, "bias", cfg) == pytest.approx((0.1, 0.8))
    assert _warm(0, 10, 0.001, "weight", cfg) == pytest.approx((0.001, 0.8))
    lr, m = _warm(5, 10, 0.005, "bias", cfg)
    assert lr == pytest.approx(0.1 + 0.5 * (0.005 - 0.1)) and m == pytest.approx(0.8685)
    assert _warm(10, 10, 0.01, "bias", cfg) == (0.01, 0.937)
    # the epochs left: by the count, and under a budget by the rate of those run so far
    assert _epochs_left(TrainConfig(epochs=50), 45, 0.0, 0) == 5
    timed = TrainConfig(epochs=1000, time_budget_s=100.0)
    assert _epochs_left(timed, 0, 0.0, 0) == 1000  # no rate yet
    assert _epochs_left(timed, 5, 50.0, 5) == pytest.approx(6.0)  # 50 s left at 10 s each
    with pytest.raises(ConfigError, match="assign"):
        TrainConfig(assign="many")


def test_mosaic_closes_for_the_last_epochs(tiny: Path, tmp_path: Path) -> None:
    spec = load_dataset(tiny)
    cfg = TrainConfig(epochs=4, batch=8, input_size=160, close_mosaic=2,
                      augment=replace(Augment(), mosaic=0.5))  # fmt: skip
    train(spec, tmp_path / "run", cfg)
    log = (tmp_path / "run" / "log.csv").read_text().splitlines()
    column = log[0].split(",").index("mosaic")
    assert [float(line.split(",")[column]) for line in log[1:]] == [0.5, 0.5, 0.0, 0.0]
    model = load_model(tmp_path / "run" / "best.pt")
    assert model.config.xy_scale == 2.0  # the recipe's assignment rides in the checkpoint


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    return write_synth(tmp_path_factory.mktemp("synth"), {"train": 16}, size=160, seed=2)


@pytest.mark.slow
def test_short_training_lowers_the_loss_and_learns_the_tiny_set(tiny: Path, tmp_path: Path) -> None:
    """Acceptance: about a minute; the loss falls; mAP@0.5 ≥ 0.5 on the set. (The default
    recipe's loss has a floor above zero: its objectness targets are IoUs, soft.)"""
    spec = load_dataset(tiny)
    still = Augment(
        flip_lr=0, flip_ud=0, hue=0, saturation=0, value=0, darken=0, scale=(1, 1), translate=0
    )
    cfg = TrainConfig(epochs=40, batch=8, lr0=0.01, input_size=160, augment=still, warmup_epochs=3)
    summary = train(spec, tmp_path / "run", cfg)
    log = (tmp_path / "run" / "log.csv").read_text().splitlines()
    losses = [float(line.split(",")[1]) for line in log[1:]]
    assert losses[-1] < 0.5 * losses[0]
    assert summary["best_map50"] >= 0.5  # (about 20–30 s on 2 quiet cores; not a timed test)
    model = load_model(tmp_path / "run" / "best.pt")
    assert model.config.names == spec.names
    again = evaluate(model, Loader(spec.split("train"), spec.names, 160), spec.names)
    assert again.map50 == pytest.approx(summary["best_map50"], abs=1e-6)
    # resume continues from the checkpoint
    more = train(
        spec, tmp_path / "run", replace(cfg, epochs=42), resume=tmp_path / "run" / "last.pt"
    )
    assert more["epochs"] == 2
    log = (tmp_path / "run" / "log.csv").read_text().splitlines()
    assert len(log) == 1 + 42  # the epochs before the resume kept, two more after them
    with pytest.raises(ConfigError, match="already trained"):
        train(spec, tmp_path / "run", replace(cfg, epochs=42), resume=tmp_path / "run" / "last.pt")
    last = torch.load(tmp_path / "run" / "last.pt", weights_only=True)
    assert last["ema_updates"] == 42 * 2  # 16 images in batches of 8, the average resumed
    # fine-tuning starts from the checkpoint's weights on a fresh schedule
    first = dict(zip(log[0].split(","), log[1].split(","), strict=True))
    tuned = train(spec, tmp_path / "tuned", replace(cfg, epochs=2, width=0.5, anchors="auto"),
                  weights=tmp_path / "run" / "best.pt")  # fmt: skip
    assert tuned["epochs"] == 2
    again = load_model(tmp_path / "tuned" / "best.pt")
    assert again.config == model.config  # its network, not the config's width or anchors
    tuned_log = (tmp_path / "tuned" / "log.csv").read_text().splitlines()
    start = dict(zip(tuned_log[0].split(","), tuned_log[1].split(","), strict=True))
    assert float(start["val_map50"]) >= 0.3 > float(first["val_map50"])
    renamed = replace(spec, names=("a", "b", "c", "d"))
    with pytest.raises(InputError, match="classes"):
        train(renamed, tmp_path / "x", cfg, weights=tmp_path / "run" / "best.pt")


def test_the_moving_average_blends_the_weights_with_a_decay_that_ramps_up() -> None:
    from aeroinspect.detect.train import ModelEMA

    net = torch.nn.Sequential(torch.nn.Linear(2, 1), torch.nn.BatchNorm1d(1))
    ema = ModelEMA(net, decay=0.9, tau=2.0)
    start = net[0].weight.detach().clone()
    with torch.no_grad():
        net[0].weight.add_(1.0)
    net.train()
    net(torch.randn(4, 2))  # the batch norm's statistics move and its counter counts
    ema.update(net)
    d = 0.9 * (1 - math.exp(-1 / 2.0))
    torch.testing.assert_close(ema.model[0].weight, d * start + (1 - d) * (start + 1.0))
    assert int(ema.model[1].num_batches_tracked) == 1
    assert not ema.model[0].weight.requires_grad
    ema.update(net)  # the second update leans more on the average
    d2 = 0.9 * (1 - math.exp(-2 / 2.0))
    assert d2 > d and ema.updates == 2


def test_onnx_matches_pytorch(tmp_path: Path) -> None:
    model = AMCD(AMCDConfig(4, input_size=160)).eval()
    assert export_onnx(model, tmp_path / "m.onnx") <= 1e-4
    assert [p.name for p in tmp_path.iterdir()] == ["m.onnx"]  # the weights are inside
    assert (tmp_path / "m.onnx").stat().st_size > 4 * parameter_count(model)


def test_learning_rate_warms_up_then_decays_by_steps_or_by_the_time_budget() -> None:
    from aeroinspect.detect.train import _lr

    cfg = TrainConfig(lr0=0.01, lr_final=0.01)
    assert _lr(0, 100, 10, cfg) == pytest.approx(0.001) and _lr(9, 100, 10, cfg) == pytest.approx(
        0.01
    )
    assert _lr(55, 100, 10, cfg) == pytest.approx(0.01 * (0.01 + 0.99 * 0.5))
    assert _lr(99, 100, 10, cfg) < 0.0002
    timed = TrainConfig(lr0=0.01, lr_final=0.01, epochs=10_000, time_budget_s=100.0)
    assert _lr(20, 10**6, 10, timed, elapsed=50.0) == pytest.approx(0.01 * (0.01 + 0.99 * 0.5))
    assert _lr(20, 10**6, 10, timed, elapsed=100.0) == pytest.approx(0.0001)


def test_anchors_default_auto_or_given(tiny: Path) -> None:
    from aeroinspect.detect.data import kmeans_anchors
    from aeroinspect.detect.model import DEFAULT_ANCHORS
    from aeroinspect.errors import ConfigError

    spec = load_dataset(tiny)
    assert model_config(spec, TrainConfig(input_size=160)).anchors == DEFAULT_ANCHORS
    auto = model_config(spec, TrainConfig(input_size=160, anchors="auto"))
    fitted = kmeans_anchors(spec, 160)
    assert auto.anchor_size == 160 and np.allclose(auto.anchors, fitted, atol=0.01)
    assert np.allclose(auto.scaled_anchors().view(-1, 2).numpy(), fitted, atol=0.01)
    given = [(40.0 - i, 30.0 - i) for i in range(9)]  # largest first: sorted by area
    assert model_config(spec, TrainConfig(anchors=tuple(given))).anchors == tuple(given[::-1])
    for bad in ("kmeans", ((1.0, 2.0),) * 8, ((1.0, -2.0),) * 9):
        with pytest.raises(ConfigError):
            model_config(spec, TrainConfig(anchors=bad))
