"""``aeroinspect keypoints``: pseudo ground truth by homographic adaptation, training the
lightweight network, and extraction."""

from pathlib import Path
from typing import Annotated

import cv2
import numpy as np
import typer

from aeroinspect.cli._common import console, progress_bar, staged_output, write_json
from aeroinspect.datasets.media import read_image, resolve_inputs, write_image
from aeroinspect.enhance import to_grey
from aeroinspect.errors import InputError

app = typer.Typer(help="Learned keypoints: label, train, extract.", no_args_is_help=True)

Size = Annotated[str, typer.Option(help="Network input WIDTHxHEIGHT (multiples of 8).")]


def _size(text: str, option: str = "--size") -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"{option} {text!r}: expected WIDTHxHEIGHT, e.g. 320x240") from None
    if w % 8 or h % 8 or w <= 0 or h <= 0:
        raise InputError(f"{option} {text}: both sides must be positive multiples of 8")
    return w, h


def _image_files(paths: list[Path]) -> list[Path]:
    files: list[Path] = []
    for source in resolve_inputs(paths):
        if source.kind == "video":
            raise InputError(f"{source.path}: keypoints take images, not videos")
        files.extend(source.images if source.kind == "folder" else [source.path])
    if not files:
        raise InputError("no images among the inputs")
    return files


def _images(paths: list[Path], size: tuple[int, int]) -> list[tuple[Path, np.ndarray]]:
    files = _image_files(paths)
    return [(f, cv2.resize(to_grey(read_image(f)), size, interpolation=cv2.INTER_AREA))
            for f in files]  # fmt: skip


IMAGE_KINDS = ("vessel", "shapes", "leaves")


@app.command("images")
def images_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="Folder for the PNGs (new).")],
    kind: Annotated[
        str, typer.Option(help="vessel (simulator views), shapes or leaves (dead leaves).")
    ] = "leaves",
    n: Annotated[int, typer.Option("-n", help="How many images.")] = 100,
    size: Size = "320x240",
    seed: Annotated[int, typer.Option(help="Seed of the images.")] = 0,
) -> None:
    """Training images the project makes itself (a network trained on them may ship):
    random views of the simulated vessel, synthetic shapes, or dead-leaves images; label
    them with `keypoints label`.

    Example: aeroinspect keypoints images -o data/leaves --kind leaves -n 480
    """
    from aeroinspect.features.learned import data

    if kind not in IMAGE_KINDS:
        raise InputError(f"--kind {kind!r}: expected one of {', '.join(IMAGE_KINDS)}")
    if n < 1:
        raise InputError(f"-n {n}: at least one image")
    if output.exists() and (not output.is_dir() or any(output.iterdir())):
        raise InputError(f"{output}: exists and is not an empty folder")
    wh = _size(size)
    if kind == "vessel":
        from aeroinspect.sim.views import vessel_views

        made = vessel_views(n, seed, wh)
    elif kind == "shapes":
        made = (data.synthetic_shapes(seed + i, wh)[0] for i in range(n))
    else:
        made = (data.dead_leaves(seed + i, wh) for i in range(n))
    with staged_output(output) as staging, progress_bar() as bar:
        folder = staging.path_for(output)
        folder.mkdir()
        task = bar.add_task(f"{kind} images", total=n)
        for i, image in enumerate(made):
            write_image(folder / f"{kind}_{i:05d}.png", image)
            bar.advance(task)
    console.print(f"wrote {n} {kind} images ({wh[0]}x{wh[1]}) to {output}")


@app.command("label")
def label_command(
    inputs: Annotated[list[Path], typer.Argument(help="Images or folders of images.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Labels file (.npz).")],
    teacher: Annotated[Path, typer.Option(help="mg_coco_s2.pth or a train-teacher teacher.pt.")],
    n_h: Annotated[int, typer.Option("--n-h", help="Homographies per image (Eq. 6.6).")] = 20,
    size: Size = "320x240",
    seed: Annotated[int, typer.Option(help="Seed of the homographies.")] = 0,
) -> None:
    """Pseudo ground-truth keypoints by homographic adaptation of the teacher.

    Example: aeroinspect keypoints label out/frames -o labels.npz --teacher mg_coco_s2.pth
    """
    from aeroinspect.features.learned.adaptation import pseudo_labels
    from aeroinspect.features.learned.teacher import load_teacher

    net = load_teacher(teacher)
    images = _images(inputs, _size(size))
    points, stack = [], []
    with progress_bar() as bar:
        task = bar.add_task(f"labelling (N_H = {n_h})", total=len(images))
        for i, (_, image) in enumerate(images):
            points.append(pseudo_labels(net, image, n_h, seed + i))
            stack.append(image)
            bar.advance(task)
    counts = np.array([len(p) for p in points])
    with staged_output(output) as staging, staging.path_for(output).open("wb") as handle:
        np.savez_compressed(handle, images=np.stack(stack), counts=counts,
                            points=np.concatenate(points).astype(np.float32),
                            n_h=n_h)  # fmt: skip
    console.print(f"wrote {output}: {len(images)} images, {counts.mean():.0f} keypoints each")


def _load_labels(path: Path) -> tuple[list[np.ndarray], list[np.ndarray]]:
    if not path.is_file():
        raise InputError(f"{path}: no such labels file")
    try:
        data = np.load(path)
        images, counts, points = data["images"], data["counts"], data["points"]
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"{path}: not a labels file from `keypoints label` ({exc})") from None
    if images.ndim != 3 or len(counts) != len(images) or counts.sum() != len(points):
        raise InputError(f"{path}: images, counts and points do not agree")
    splits = np.split(points, np.cumsum(counts)[:-1])
    return list(images), splits


@app.command("train")
def train_command(
    labels: Annotated[list[Path], typer.Argument(help="Labels files from `keypoints label`.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Run folder.")],
    steps: Annotated[int, typer.Option(help="Optimiser steps.")] = 2000,
    batch: Annotated[int, typer.Option(help="Image pairs per step.")] = 8,
    lr: Annotated[float, typer.Option(help="Adam learning rate (cosine decay).")] = 1e-4,
    desc_weight: Annotated[
        float, typer.Option(help="Weight of the descriptor term (mean over cell pairs).")
    ] = 1.0,
    desc_loss: Annotated[
        str, typer.Option(help="hinge (Eq. 6.8-6.9) or nce (sparse contrastive, faster).")
    ] = "hinge",
    temperature: Annotated[float, typer.Option(help="Softmax temperature of nce.")] = 0.1,
    init: Annotated[Path | None, typer.Option(help="Start from this last.pt.")] = None,
    crop: Annotated[str, typer.Option(help="Training crop WxH, or 'none'.")] = "160x128",
    seconds: Annotated[float | None, typer.Option(help="Stop after this many seconds.")] = None,
    seed: Annotated[int, typer.Option(help="Seed of warps and augmentation.")] = 0,
    darkest: Annotated[
        float, typer.Option(help="Lowest gain of the darkening augmentation (log-uniform to 1).")
    ] = 0.03,
    distill: Annotated[
        Path | None,
        typer.Option(help="A teacher whose heatmaps the network also learns (soft targets)."),
    ] = None,
    distill_weight: Annotated[float, typer.Option(help="Weight of the soft term.")] = 1.0,
    resume: Annotated[
        Path | None, typer.Option(help="Go on from this run's last.pt (same options).")
    ] = None,
    threads: Annotated[
        int, typer.Option(help="Threads on this machine, shared by its torchrun processes.")
    ] = 2,
) -> None:
    """Train the lightweight network on image pairs under random homographies with
    photometric augmentation; writes last.pt, log.csv and loss.png.

    Example: aeroinspect keypoints train labels.npz -o runs/kp --seconds 1800

    Data-parallel over N processes: torchrun --nproc-per-node N -m aeroinspect keypoints
    train … (--batch is each process's; rank 0 writes).
    """
    import torch

    from aeroinspect import distributed
    from aeroinspect.features.learned.train import TrainConfig, check_training, train

    images, points = [], []
    for path in labels:
        more_images, more_points = _load_labels(path)
        images += more_images
        points += more_points
    window = None if crop == "none" else _size(crop, "--crop")[::-1]
    config = TrainConfig(steps=steps, batch=batch, lr=lr, desc_weight=desc_weight,
                         desc_loss=desc_loss, temperature=temperature, crop=window,
                         seconds=seconds, seed=seed, darkest=darkest,
                         distill_weight=distill_weight)  # fmt: skip
    check_training(images, points, config)
    if resume is not None and init is not None:
        raise InputError("--init and --resume: give one")
    heats = None if distill is None else _teacher_heatmaps(distill, images)
    with distributed.session() as ctx, progress_bar() as bar:
        torch.set_num_threads(ctx.threads(threads))
        task = bar.add_task("training", total=steps)

        def show(step: int, row: dict) -> None:
            bar.update(task, completed=step, description=f"training, loss {row['loss']:.3f}")

        rows = train(images, points, output, config, progress=show, init=init, heats=heats,
                     resume=resume)  # fmt: skip
    if not ctx.main:
        return
    console.print(f"{rows[-1]['step']} steps, loss {rows[0]['loss']:.3f} → {rows[-1]['loss']:.3f};"
                  f" wrote {output / 'last.pt'}")  # fmt: skip


@app.command("distill")
def distill_command(
    teacher: Annotated[Path, typer.Argument(help="The network to learn from (.onnx or last.pt).")],
    inputs: Annotated[list[Path], typer.Argument(help="Images or folders of images.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Run folder.")],
    activation: Annotated[str, typer.Option(help="The student's activation: relu, elu.")] = "relu",
    steps: Annotated[int, typer.Option(help="Optimiser steps.")] = 2000,
    batch: Annotated[int, typer.Option(help="Crops per step.")] = 16,
    lr: Annotated[float, typer.Option(help="Adam learning rate (cosine decay).")] = 1e-4,
    crop: Annotated[str, typer.Option(help="Training crop WxH.")] = "160x128",
    seconds: Annotated[float | None, typer.Option(help="Stop after this many seconds.")] = None,
    seed: Annotated[int, typer.Option(help="Seed of crops, warps and augmentation.")] = 0,
    size: Size = "320x240",
    init: Annotated[
        Path | None, typer.Option(help="Go on from this student (an earlier run's last.pt).")
    ] = None,
) -> None:
    """Distil a trained network into one of the same shape with another activation (the
    ReLU network from the ELU one): the student starts from the teacher's
    weights and learns its outputs on unlabelled images; writes last.pt, log.csv and
    loss.png, and reports how many of the teacher's keypoints the student finds on
    held-out images.

    Example: aeroinspect keypoints distill vessel-elu.onnx data/vessel -o runs/relu --seconds 2400
    """
    from aeroinspect.features.learned.deploy import network_from_onnx
    from aeroinspect.features.learned.distill import DistillConfig, check_distill, distill
    from aeroinspect.features.learned.train import load_keypoint_model

    config = DistillConfig(steps=steps, batch=batch, lr=lr, crop=_size(crop, "--crop")[::-1],
                           seconds=seconds, seed=seed)  # fmt: skip
    net = network_from_onnx(teacher) if teacher.suffix == ".onnx" else load_keypoint_model(teacher)
    student = None if init is None else load_keypoint_model(init)
    images = [im for _, im in _images(inputs, _size(size))]
    check_distill(images, config)
    with progress_bar() as bar:
        task = bar.add_task("distilling", total=steps)

        def show(step: int, row: dict) -> None:
            bar.update(task, completed=step, description=f"distilling, loss {row['loss']:.4f}")

        rows = distill(net, images, output, activation, config, progress=show, init=student)
    first, end = rows[0], rows[-1]
    console.print(
        f"{end['step']} steps; held-out teacher keypoints found within 1 px "
        f"{first['found']:.3f} → {end['found']:.3f}, descriptor cosine {first['cosine']:.3f} → "
        f"{end['cosine']:.3f}; wrote {output / 'last.pt'}"
    )


def _teacher_heatmaps(path: Path, images: list[np.ndarray]) -> list[np.ndarray]:
    """The teacher's heatmap of each training image, one forward pass each."""
    from aeroinspect.features.learned.adaptation import teacher_heatmap
    from aeroinspect.features.learned.teacher import load_teacher

    net = load_teacher(path)
    heats = []
    with progress_bar() as bar:
        task = bar.add_task("teacher heatmaps", total=len(images))
        for image in images:
            heats.append(teacher_heatmap(net, image))
            bar.advance(task)
    return heats


@app.command("train-teacher")
def train_teacher_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="Run folder.")],
    arch: Annotated[str, typer.Option(help="magicpoint (SuperPoint's VGG) or light.")] = (
        "magicpoint"
    ),
    steps: Annotated[int, typer.Option(help="Optimiser steps.")] = 2000,
    batch: Annotated[int, typer.Option(help="Images per step.")] = 16,
    lr: Annotated[float, typer.Option(help="Adam learning rate (cosine decay).")] = 1e-3,
    size: Size = "160x120",
    seconds: Annotated[float | None, typer.Option(help="Stop after this many seconds.")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the shapes and warps.")] = 0,
) -> None:
    """Train a teacher detector on synthetic shapes with known corners (MagicPoint's
    recipe), for `keypoints label --teacher` without outside weights; writes teacher.pt,
    log.csv and loss.png.

    Example: aeroinspect keypoints train-teacher -o runs/teacher --seconds 3600
    """
    from aeroinspect.features.learned.teacher import TeacherConfig, train_teacher

    config = TeacherConfig(arch, steps, batch, lr, _size(size), seconds, seed)
    with progress_bar() as bar:
        task = bar.add_task("training the teacher", total=steps)

        def show(step: int, row: dict) -> None:
            bar.update(task, completed=step, description=f"teacher, loss {row['loss']:.3f}")

        rows = train_teacher(output, config, progress=show)
    console.print(f"{rows[-1]['step']} steps, loss {rows[0]['loss']:.3f} → {rows[-1]['loss']:.3f};"
                  f" wrote {output / 'teacher.pt'}")  # fmt: skip


@app.command("extract")
def extract_command(
    inputs: Annotated[list[Path], typer.Argument(help="Images or folders of images.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Folder for drawn images.")],
    model: Annotated[Path | None, typer.Option(help="Trained network (last.pt).")] = None,
    teacher: Annotated[Path | None, typer.Option(help="Or the MagicPoint teacher.")] = None,
    top_k: Annotated[int, typer.Option(help="Keypoints per image.")] = 1000,
    threshold: Annotated[float, typer.Option(help="Heatmap threshold.")] = 0.015,
    nms_radius: Annotated[int, typer.Option(help="NMS radius (px).")] = 4,
    json_path: Annotated[Path | None, typer.Option("--json", help="Counts per image.")] = None,
) -> None:
    """Keypoints (and descriptors) per image; writes each image with its keypoints drawn
    and a .npz of xy, scores and descriptors beside it."""
    from aeroinspect.features.learned import ExtractConfig, KeypointExtractor
    from aeroinspect.features.learned.teacher import load_teacher
    from aeroinspect.features.learned.train import load_keypoint_model

    if (model is None) == (teacher is None):
        raise InputError("give either --model last.pt or --teacher mg_coco_s2.pth")
    net = load_keypoint_model(model) if model else load_teacher(teacher)
    extractor = KeypointExtractor(net, ExtractConfig(threshold, nms_radius, 4, top_k))
    files = _image_files(inputs)
    counts = {}
    with staged_output(output) as staging:
        for f in files:
            grey = to_grey(read_image(f))
            kp = extractor(grey)
            drawn = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
            for x, y in kp.xy:
                cv2.circle(drawn, (int(x), int(y)), 2, (0, 255, 0), -1)
            write_image(staging.path_for(output / f"{f.stem}.png"), drawn)
            with staging.path_for(output / f"{f.stem}.npz").open("wb") as handle:
                np.savez(handle, xy=kp.xy, scores=kp.scores, descriptors=kp.descriptors)
            counts[f.name] = len(kp)
    console.print(f"{len(files)} image(s), {np.mean(list(counts.values())):.0f} keypoints each;"
                  f" wrote {output}")  # fmt: skip
    if json_path is not None:
        write_json(json_path, {"keypoints": counts})


@app.command("export")
def export_command(
    model: Annotated[Path, typer.Argument(help="Trained network (last.pt).")],
    output: Annotated[Path, typer.Option("--output", "-o", help="ONNX file to write.")],
) -> None:
    """Export a trained network to ONNX (opset 19, any input size in multiples of 8) and
    check ONNX Runtime against PyTorch on a 240×320 input; the `learned` front end takes
    the file with --keypoint-model.

    Example: aeroinspect keypoints export runs/kp/last.pt -o kp.onnx
    """
    import torch

    from aeroinspect.features.learned.deploy import OnnxKeypointNet, export_onnx
    from aeroinspect.features.learned.train import load_keypoint_model

    net = load_keypoint_model(model)
    with staged_output(output) as staging:
        path = export_onnx(net, staging.path_for(output))
        x = torch.rand(1, 1, 240, 320, generator=torch.Generator().manual_seed(1))
        with torch.no_grad():
            ref = net(x)
        got = OnnxKeypointNet(path)(x)
        diff = max(float((a - b).abs().max()) for a, b in zip(ref, got, strict=True))
        if diff > 1e-4:
            raise InputError(f"{model}: ONNX Runtime differs from PyTorch by {diff:.2e}")
    console.print(f"wrote {output} (ONNX Runtime vs PyTorch: max |Δ| {diff:.1e})")


@app.command("eval")
def eval_command(
    hpatches: Annotated[Path | None, typer.Option(help="A folder in HPatches layout.")] = None,
    pairs: Annotated[
        Path | None, typer.Option(help="Pairs with homographies: 1/NAME, 2/NAME, h/NAME.txt.")
    ] = None,
    images: Annotated[
        list[Path] | None, typer.Option(help="Real images to warp (repeatable).")
    ] = None,
    per_image: Annotated[int, typer.Option(help="Generated warps per image.")] = 5,
    model: Annotated[Path | None, typer.Option(help="Our trained network (last.pt).")] = None,
    teacher: Annotated[Path | None, typer.Option(help="The MagicPoint teacher.")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the generated warps.")] = 0,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the table.")] = None,
) -> None:
    """The HPatches protocol — repeatability and localisation error (300 keypoints),
    descriptor mAP, matching score and homography accuracy at 1, 3, 5 px (1000
    keypoints) — for ORB, SIFT, the teacher and ours, in one table.

    Example: aeroinspect keypoints eval --images ../shared/data/lowlight_lime_real/images
    --teacher mg_coco_s2.pth --model runs/kp/last.pt
    """
    from rich.table import Table

    from aeroinspect.evaluation import keypoints as kpe
    from aeroinspect.features.learned.teacher import load_teacher
    from aeroinspect.features.learned.train import load_keypoint_model

    chosen = [x is not None for x in (hpatches, pairs, images)]
    if sum(chosen) != 1:
        raise InputError("give exactly one of --hpatches DIR, --pairs DIR, --images PATH")
    if hpatches is not None:
        data = list(kpe.hpatches_pairs(hpatches))
    elif pairs is not None:
        data = list(kpe.homography_pairs(pairs))
    else:
        data = list(kpe.generated_pairs(_image_files(images), per_image, seed))
    detectors = {"ORB": kpe.opencv_detector("orb"), "SIFT": kpe.opencv_detector("sift")}
    if teacher is not None:
        detectors["teacher"] = kpe.network_detector(load_teacher(teacher))
    if model is not None:
        detectors["ours"] = kpe.network_detector(load_keypoint_model(model))
    results = {}
    with progress_bar() as bar:
        task = bar.add_task(f"{len(data)} pairs", total=len(detectors))
        for name, det in detectors.items():
            results[name] = kpe.evaluate(det, data)
            bar.advance(task)
    keys = list(next(iter(results.values())))
    table = Table(title=f"keypoints on {len(data)} pairs (320×240, correct within 3 px)")
    table.add_column("detector")
    for k in keys:
        table.add_column(k, justify="right")
    for name, r in results.items():
        table.add_row(name, *("–" if r[k] is None else f"{r[k]:.3f}" for k in keys))
    console.print(table)
    if json_path is not None:
        write_json(json_path, {"pairs": len(data), "results": results})
