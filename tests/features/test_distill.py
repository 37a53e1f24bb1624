"""The deployed ReLU network: the activation as a setting, an exported network read back
into PyTorch, and distillation of one network into another of the same shape."""

from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from aeroinspect.errors import InputError
from aeroinspect.features.learned.deploy import OnnxKeypointNet, export_onnx, network_from_onnx
from aeroinspect.features.learned.model import LightConfig, LightKeypointNet

SMALL = LightConfig(widths=(8, 8, 16, 16), head=32, descriptor=32)


def _randomised(config: LightConfig, seed: int) -> LightKeypointNet:
    """A network whose batch norms hold non-trivial statistics and whose offsets are not
    zero, so that folding and the deformable sampling are both exercised."""
    torch.manual_seed(seed)
    net = LightKeypointNet(config)
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.3, 0.3)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)
        for block in net.encoder[-config.deformable :]:
            block.offset[3].weight.normal_(0.0, 0.3)  # zero at first: a plain convolution
    return net.eval()


@pytest.mark.parametrize("act", ["elu", "relu"])
def test_an_exported_network_reads_back_into_pytorch_as_the_same_function(
    tmp_path: Path, act: str
) -> None:
    from dataclasses import replace

    net = _randomised(replace(SMALL, activation=act), seed=3)
    path = export_onnx(net, tmp_path / "net.onnx", size=(64, 96))
    ops = {n.op_type for n in onnx.load(str(path)).graph.node}
    assert ("Relu" in ops) == (act == "relu") and ("Elu" in ops) == (act == "elu")
    back = network_from_onnx(path)
    assert back.config == net.config  # shape and activation read from the graph
    x = torch.rand(1, 1, 80, 112, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        want, got = net(x), back(x)
    for a, b in zip(want, got, strict=True):
        assert float((a - b).abs().max()) < 1e-4 * max(1.0, float(a.abs().max()))


def test_reading_back_refuses_what_is_not_an_exported_keypoint_network(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such ONNX model"):
        network_from_onnx(tmp_path / "missing.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"\x00not onnx")
    with pytest.raises(InputError, match="not an ONNX model"):
        network_from_onnx(junk)
    from onnx import TensorProto, helper

    graph = helper.make_graph(
        [helper.make_node("Relu", ["x"], ["y"])], "other",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])],
    )  # fmt: skip
    other = tmp_path / "other.onnx"
    onnx.save(helper.make_model(graph), str(other))
    with pytest.raises(InputError, match="not an exported keypoint network"):
        network_from_onnx(other)


def test_an_unknown_activation_is_refused() -> None:
    with pytest.raises(InputError, match="activation 'gelu'"):
        LightKeypointNet(LightConfig(activation="gelu"))


def test_the_relu_network_runs_without_the_elus_passes() -> None:
    """The point of the ReLU form: in ONNX Runtime's optimised graph of the shipped
    network's shape, each ELU is Min → Exp → Sub → Max after its convolution, while a
    ReLU after a convolution is absorbed into it (counted on the optimised model, not
    timed)."""
    import onnxruntime as ort

    from aeroinspect.features.learned.deploy import vectorised_elu

    counts = {}
    for act in ("elu", "relu"):
        net = LightKeypointNet(LightConfig(activation=act)).eval()
        with torch.no_grad():
            for block in net.encoder[-2:]:
                block.offset[3].weight.normal_(0.0, 0.3)  # non-zero offsets, as trained
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            model = onnx.load(str(export_onnx(net, Path(tmp) / "n.onnx", size=(64, 96))))
            vectorised_elu(model)
            opts = ort.SessionOptions()
            opts.optimized_model_filepath = str(Path(tmp) / "opt.onnx")
            ort.InferenceSession(
                model.SerializeToString(), opts, providers=["CPUExecutionProvider"]
            )
            optimised = onnx.load(opts.optimized_model_filepath)
        ops = [n.op_type for n in optimised.graph.node]
        counts[act] = {op: ops.count(op) for op in ("Exp", "Relu", "Elu")}
    assert counts["elu"]["Exp"] == 20  # every ELU of the network, vectorised
    # all but the two after the deformable convolutions' batch norms fused into a conv
    assert counts["relu"] == {"Exp": 0, "Relu": 2, "Elu": 0}


def test_distillation_brings_a_relu_student_to_its_elu_teacher(tmp_path: Path) -> None:
    """A small ELU teacher, a ReLU student started from its weights: both loss terms
    fall and the held-out agreement rises; the checkpoint loads as a ReLU network and
    exports to ONNX with no ELU left."""
    from dataclasses import replace

    from aeroinspect.datasets.synthetic import inspection_scene
    from aeroinspect.features.learned.distill import DistillConfig, distill
    from aeroinspect.features.learned.train import load_keypoint_model

    teacher = _randomised(SMALL, seed=5)
    images = [inspection_scene(96, 128, seed=s) for s in range(6)]
    config = DistillConfig(steps=60, batch=4, lr=3e-3, crop=(64, 96), log_every=5,
                           check_every=30, darkest=1.0, seed=2)  # fmt: skip
    rows = distill(teacher, images, tmp_path / "kd", "relu", config)
    trained = [r for r in rows if "loss" in r]
    for key in ("detector", "descriptor"):
        assert np.mean([r[key] for r in trained[-3:]]) < 0.7 * trained[0][key]
    assert rows[-1]["cosine"] > rows[0]["cosine"]
    student = load_keypoint_model(tmp_path / "kd" / "last.pt")
    assert student.config.activation == "relu" and student.config.widths == SMALL.widths
    path = export_onnx(student, tmp_path / "student.onnx", size=(64, 96))
    assert "Elu" not in {n.op_type for n in onnx.load(str(path)).graph.node}
    x = torch.rand(1, 1, 64, 96, generator=torch.Generator().manual_seed(4))
    with torch.no_grad():
        ref = student(x)
    got = OnnxKeypointNet(path)(x)
    assert max(float((a - b).abs().max()) for a, b in zip(ref, got, strict=True)) < 1e-4
    assert (tmp_path / "kd" / "log.csv").read_text().startswith("step,seconds,loss")
    # going on from the checkpoint: the same held-out images, so it starts where it ended
    again = distill(teacher, images, tmp_path / "kd2", "relu", replace(config, steps=2),
                    init=student)  # fmt: skip
    assert again[0]["found"] == rows[-1]["found"] and again[0]["cosine"] == rows[-1]["cosine"]
    with pytest.raises(InputError, match="student to go on from"):
        distill(teacher, images, tmp_path / "x", "elu", config, init=student)
    with pytest.raises(InputError, match="held out"):
        distill(teacher, images[:1], tmp_path / "x", "relu", config)
    with pytest.raises(InputError, match="smaller than the crop"):
        distill(teacher, [im[:32] for im in images], tmp_path / "x", "relu", config)
    with pytest.raises(InputError, match="activation 'tanh'"):
        distill(teacher, images, tmp_path / "x", "tanh", config)


def test_the_cli_distils_and_refuses_a_missing_teacher(tmp_path: Path, capsys) -> None:
    from aeroinspect.cli import main
    from aeroinspect.datasets.media import write_image
    from aeroinspect.datasets.synthetic import inspection_scene
    from aeroinspect.features.learned.train import load_keypoint_model

    folder = tmp_path / "images"
    folder.mkdir()
    for s in range(3):
        write_image(folder / f"{s}.png", inspection_scene(240, 320, seed=s))
    missing = tmp_path / "none.onnx"
    assert (
        main(["keypoints", "distill", str(missing), str(folder), "-o", str(tmp_path / "run")]) == 2
    )
    assert f"{missing}: no such ONNX model" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
    teacher = export_onnx(_randomised(SMALL, seed=1), tmp_path / "t.onnx", size=(64, 96))
    code = main(["keypoints", "distill", str(teacher), str(folder), "-o", str(tmp_path / "run"),
                 "--steps", "3", "--batch", "2", "--crop", "96x64"])  # fmt: skip
    assert code == 0
    assert "held-out teacher keypoints found" in capsys.readouterr().out
    assert load_keypoint_model(tmp_path / "run" / "last.pt").config.activation == "relu"


def test_the_shipped_relu_network_is_the_relu_form_of_the_default_one() -> None:
    """``vessel-relu.onnx`` is SPEC §4's network (``vessel.onnx``, the learned front end's
    default) with ReLU, distilled from it: the same shape, and on scenes neither saw in
    training it finds most of the teacher's keypoints with nearly the same descriptors."""
    from dataclasses import replace

    from aeroinspect.datasets.synthetic import inspection_scene
    from aeroinspect.features.frontend import DEFAULT_KEYPOINT_MODEL, RELU_KEYPOINT_MODEL
    from aeroinspect.features.learned.distill import agreement

    teacher = network_from_onnx(DEFAULT_KEYPOINT_MODEL)
    student = network_from_onnx(RELU_KEYPOINT_MODEL)
    assert student.config.activation == "relu" and teacher.config.activation == "elu"
    assert student.config == replace(teacher.config, activation="relu")
    scenes = [inspection_scene(240, 320, seed=s) for s in (11, 12)]
    with torch.no_grad():
        agree = agreement(student, teacher, scenes)
    assert agree["found"] > 0.5 and agree["cosine"] > 0.9, agree
