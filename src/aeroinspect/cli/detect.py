"""``aeroinspect detect``: the AMCD corrosion detector, one grammar for every task."""

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from aeroinspect.cli._common import console, err_console, progress_bar, staged_output, write_json
from aeroinspect.errors import ConfigError, InputError

app = typer.Typer(
    help="AMCD corrosion detector: train, val, predict, export, bench, synth, anchors.",
    no_args_is_help=True,
)


def _dataset(path: Path):
    from aeroinspect.detect.data import load_dataset

    if not path.is_file():
        raise InputError(f"{path}: no such dataset YAML")
    return load_dataset(path)


@app.command("synth")
def synth_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="Dataset folder.")],
    train: Annotated[int, typer.Option(help="Training images.")] = 400,
    val: Annotated[int, typer.Option(help="Validation images.")] = 100,
    size: Annotated[int, typer.Option(help="Image side (px).")] = 320,
    seed: Annotated[int, typer.Option(help="Seed.")] = 0,
) -> None:
    """Generate a labelled synthetic corrosion dataset (nubby, bar, fastener, exfoliation on
    metal, often dim) in YOLO and VOC form, with data.yaml."""
    from aeroinspect.detect.synth import write_synth

    if train < 1 or val < 0 or size < 64:
        raise ConfigError("--train must be ≥ 1, --val ≥ 0 and --size ≥ 64")
    with staged_output(output) as staging:
        root = staging.path_for(output)
        write_synth(root, {"train": train, **({"val": val} if val else {})}, size, seed)
    console.print(f"wrote {train} + {val} images and {output / 'data.yaml'}")


def _anchors(text: str) -> str | tuple[tuple[float, float], ...]:
    """``--anchors``: a keyword, or a JSON list of nine [w, h] pairs."""
    if text in ("default", "auto"):
        return text
    try:
        pairs = json.loads(text)
        return tuple((float(w), float(h)) for w, h in pairs)
    except (json.JSONDecodeError, TypeError, ValueError):
        raise ConfigError(
            f"--anchors must be default, auto or a JSON list of [w, h] pairs, got {text!r}"
        ) from None


@app.command("train")
def train_command(
    data: Annotated[Path, typer.Argument(help="Dataset YAML.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Run folder.")],
    epochs: Annotated[int, typer.Option(help="Epochs.")] = 50,
    batch: Annotated[int, typer.Option(help="Batch size.")] = 16,
    lr: Annotated[float, typer.Option(help="Initial learning rate (SGD).")] = 0.01,
    momentum: Annotated[float, typer.Option(help="SGD momentum.")] = 0.937,
    imgsz: Annotated[int, typer.Option(help="Input size (multiple of 32).")] = 320,
    width: Annotated[float, typer.Option(help="Width multiplier.")] = 1.0,
    seed: Annotated[int, typer.Option(help="Seed.")] = 0,
    mosaic: Annotated[float, typer.Option(help="Mosaic probability.")] = 0.0,
    close_mosaic: Annotated[
        int, typer.Option(help="The last epochs without mosaic (by the budget's rate).")
    ] = 10,
    assign: Annotated[
        str,
        typer.Option(
            help="multi (YOLOv5's: every anchor within 4× of the box, three cells) or single "
            "(YOLOv3's, the thesis')."
        ),
    ] = "multi",
    box_loss: Annotated[str, typer.Option(help="ciou or mse (the thesis' Eq. 4.2).")] = "ciou",
    budget: Annotated[float | None, typer.Option(help="Stop after this many seconds.")] = None,
    anchors: Annotated[
        str,
        typer.Option(
            help="default (SPEC's nine), auto (k-means on the train boxes) or a JSON list of "
            "nine [w, h] pairs at --imgsz."
        ),
    ] = "default",
    resume: Annotated[Path | None, typer.Option(help="Resume from last.pt.")] = None,
    weights: Annotated[
        Path | None,
        typer.Option(
            help="Fine-tune this checkpoint (its network, anchors and weights; a fresh schedule)."
        ),
    ] = None,
    ema: Annotated[
        bool, typer.Option(help="Validate and keep the weights' moving average (YOLO's EMA).")
    ] = True,
    threads: Annotated[
        int, typer.Option(help="Threads on this machine, shared by its torchrun processes.")
    ] = 2,
) -> None:
    """Train AMCD; writes best.pt, last.pt, log.csv and loss.png into OUTPUT.

    Data-parallel over N processes: torchrun --nproc-per-node N -m aeroinspect detect train
    … (--batch is each process's; rank 0 validates and writes).
    """
    from dataclasses import replace

    from aeroinspect import distributed
    from aeroinspect.detect.data import Augment
    from aeroinspect.detect.train import TrainConfig, train

    if imgsz % 32 or epochs < 1 or batch < 1:
        raise ConfigError("--imgsz must be a multiple of 32; --epochs and --batch ≥ 1")
    if resume is not None and not resume.is_file():
        raise InputError(f"{resume}: no such checkpoint")
    if weights is not None and not weights.is_file():
        raise InputError(f"{weights}: no such checkpoint")
    if weights is not None and resume is not None:
        raise ConfigError("--weights fine-tunes a checkpoint and --resume continues a run: "
                          "one of them")  # fmt: skip
    fitted = _anchors(anchors)
    if weights is not None:
        from aeroinspect.detect.train import load_model

        load_model(weights)  # a file that is no checkpoint is named before any data is read
    spec = _dataset(data)
    cfg = TrainConfig(epochs=epochs, batch=batch, lr0=lr, momentum=momentum, input_size=imgsz,
                      width=width, seed=seed, augment=replace(Augment(), mosaic=mosaic),
                      time_budget_s=budget, anchors=fitted, ema=ema, close_mosaic=close_mosaic,
                      assign=assign, box_loss=box_loss, threads=threads)  # fmt: skip
    with distributed.session() as ctx, progress_bar() as bar:
        task = bar.add_task("train", total=epochs)
        if ctx.distributed and ctx.main:
            each = f"{ctx.threads(threads)} thread(s) each"
            print(f"data-parallel over {ctx.world} processes ({ctx.backend}), {each}",
                  file=sys.stderr, flush=True)  # fmt: skip

        def show(row: dict) -> None:
            parts = ", ".join(f"{k} {row[k]:.3f}" for k in ("box", "obj", "cls"))
            text = f"train: loss {row['loss']:.3f} ({parts}), val mAP@0.5 {row['val_map50']:.3f}"
            bar.update(task, completed=row["epoch"] + 1, description=text)
            if not err_console.is_terminal:  # a log line an epoch where no bar shows
                print(f"epoch {row['epoch']} ({row['seconds']:.0f} s): {text[7:]}",
                      file=sys.stderr, flush=True)  # fmt: skip

        summary = train(spec, output, cfg, resume, show, weights)
    if not ctx.main:
        return
    best = summary["best_map50"]
    done = f"{summary['epochs']} epochs in {summary['seconds']:.0f} s"
    console.print(f"{done}; best val mAP@0.5 {best:.4f}; wrote {output / 'best.pt'}")


@app.command("train-classifier")
def train_classifier_command(
    data: Annotated[Path, typer.Argument(help="Dataset YAML (its boxes are the examples).")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Run folder.")],
    epochs: Annotated[int, typer.Option(help="Epochs.")] = 60,
    batch: Annotated[int, typer.Option(help="Crops a step.")] = 64,
    lr: Annotated[float, typer.Option(help="Peak learning rate (AdamW, one cycle).")] = 2e-3,
    size: Annotated[int, typer.Option(help="Crop side given to the network (px).")] = 64,
    seed: Annotated[int, typer.Option(help="Seed.")] = 0,
    budget: Annotated[float | None, typer.Option(help="Stop after this many seconds.")] = None,
) -> None:
    """Train the crop classifier, the detector's second stage: it names the class of a
    box from the full-resolution frame. Writes best.pt, log.csv and accuracy.png."""
    from aeroinspect.detect.classify import (
        ClassifierConfig,
        ClassifierTrainConfig,
        train_classifier,
    )

    if size < 16 or size % 8:
        raise ConfigError("--size must be a multiple of 8, at least 16")
    spec = _dataset(data)
    cfg = ClassifierTrainConfig(epochs=epochs, batch=batch, lr=lr, seed=seed,
                                time_budget_s=budget)  # fmt: skip
    with progress_bar() as bar:
        task = bar.add_task("train", total=epochs)

        def show(row: dict) -> None:
            text = f"loss {row['loss']:.3f}, val accuracy {row['val_accuracy']:.3f}"
            bar.update(task, completed=row["epoch"] + 1, description=text)
            if not err_console.is_terminal:
                print(f"epoch {row['epoch']}: {text}", file=sys.stderr, flush=True)

        summary = train_classifier(spec, output, ClassifierConfig(spec.names, size=size), cfg,
                                   show)  # fmt: skip
    done = f"{summary['epochs']} epochs on {summary['train_boxes']} boxes"
    console.print(f"{done}; best val accuracy {summary['best_accuracy']:.3f}; "
                  f"wrote {output / 'best.pt'}")  # fmt: skip


@app.command("val")
def val_command(
    model: Annotated[Path, typer.Argument(help="Checkpoint (best.pt).")],
    data: Annotated[Path, typer.Argument(help="Dataset YAML.")],
    split: Annotated[str, typer.Option(help="Split to score.")] = "val",
    plot: Annotated[Path | None, typer.Option(help="PR-curve figure.")] = None,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the metrics.")] = None,
    agnostic: Annotated[
        bool,
        typer.Option(
            help="One class: every box of the model against every label (a dataset "
            "with one class of its own, e.g. real rust photos)."
        ),
    ] = False,
) -> None:
    """Per-class AP@0.5 and mAP@0.5 (torchmetrics, pycocotools backend)."""
    from aeroinspect.detect.evaluate import pr_figure
    from aeroinspect.detect.train import Loader, evaluate, load_model

    net = load_model(model)
    spec = _dataset(data)
    if agnostic and len(spec.names) != 1:
        raise InputError(f"{data}: --agnostic scores a one-class dataset, not {spec.names}")
    if not agnostic and tuple(spec.names) != tuple(net.config.names):
        raise InputError(f"{data}: classes {spec.names} differ from the model's {net.config.names}")
    loader = Loader(spec.split(split), spec.names, net.config.input_size)
    result = evaluate(net, loader, spec.names, agnostic=agnostic)
    table = Table(title=f"{model.name} on {split}: {result.images} images, {result.boxes} boxes")
    table.add_column("class")
    table.add_column("AP@0.5", justify="right")
    for name, ap in result.per_class.items():
        table.add_row(name, f"{ap:.4f}")
    table.add_row("mAP@0.5", f"{result.map50:.4f}")
    console.print(table)
    if plot is not None:
        pr_figure(result, plot)
    if json_path is not None:
        write_json(
            json_path,
            {
                "map50": result.map50,
                "per_class": result.per_class,
                "images": result.images,
                "boxes": result.boxes,
            },
        )


@app.command("predict")
def predict_command(
    model: Annotated[Path, typer.Argument(help="Checkpoint (best.pt).")],
    inputs: Annotated[
        list[Path], typer.Argument(metavar="INPUT...", help="Images, folders, videos.")
    ],
    output: Annotated[Path, typer.Option("--output", "-o", help="Output folder.")],
    conf: Annotated[float, typer.Option(help="Score threshold.")] = 0.25,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the detections.")] = None,
) -> None:
    """Detect corrosion and draw the boxes; images and folders give images, videos give videos."""
    from aeroinspect.datasets.media import (
        VideoSink,
        iter_video,
        open_video,
        read_image,
        resolve_inputs,
        write_image,
    )
    from aeroinspect.detect.predict import detect, draw
    from aeroinspect.detect.train import load_model

    net = load_model(model)
    sources = resolve_inputs(inputs)
    names = net.config.names
    records = []

    def rows(path: str, det) -> None:
        for x1, y1, x2, y2, score, cls in det.tolist():
            records.append(
                {"source": path, "class": names[int(cls)], "score": score, "box": [x1, y1, x2, y2]}
            )

    with staged_output(output) as staging:
        for src in sources:
            files = [src.path] if src.kind == "image" else list(src.images)
            if src.kind == "video":
                _, info = open_video(src.path)
                with VideoSink(
                    staging.path_for(output / src.path.name), info.fps, info.width, info.height
                ) as sink:
                    for k, frame in enumerate(iter_video(src.path)):
                        det = detect(net, frame, conf)
                        rows(f"{src.path}#{k}", det)
                        sink.write(draw(frame, det, names))
                continue
            for f in files:
                image = read_image(f)
                det = detect(net, image, conf)
                rows(str(f), det)
                write_image(staging.path_for(output / f.name), draw(image, det, names))
    console.print(f"{len(records)} detections; wrote {output}")
    if json_path is not None:
        write_json(json_path, {"detections": records})


@app.command("export")
def export_command(
    model: Annotated[Path, typer.Argument(help="Checkpoint (best.pt): AMCD or a crop classifier.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="ONNX file.")],
) -> None:
    """Export to ONNX (decoded boxes, NMS outside; or a crop classifier's probabilities)
    and check ONNX Runtime against PyTorch."""
    from aeroinspect.detect.classify import (
        export_classifier_onnx,
        is_classifier_checkpoint,
        load_classifier,
    )
    from aeroinspect.detect.deploy import export_onnx
    from aeroinspect.detect.train import load_model

    if is_classifier_checkpoint(model):
        net, export = load_classifier(model), export_classifier_onnx
    else:
        net, export = load_model(model), export_onnx
    with staged_output(output) as staging:
        diff = export(net, staging.path_for(output))
    console.print(f"wrote {output}; ONNX Runtime vs PyTorch: max difference {diff:.2e}")


@app.command("bench")
def bench_command(
    model: Annotated[Path, typer.Argument(help="Checkpoint (best.pt).")],
    threads: Annotated[int, typer.Option(help="Threads for PyTorch and ONNX Runtime.")] = 2,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the numbers.")] = None,
) -> None:
    """Parameters, model size (MB), GFLOPs, and FPS in PyTorch and ONNX Runtime."""
    import tempfile

    from aeroinspect.detect.deploy import bench, export_onnx
    from aeroinspect.detect.train import load_model

    net = load_model(model)
    with tempfile.TemporaryDirectory() as tmp:
        onnx_path = Path(tmp) / "amcd.onnx"
        export_onnx(net, onnx_path)
        r = bench(net, onnx_path, threads=threads)
    size = net.config.input_size
    table = Table(title=f"AMCD at {size}×{size}, batch 1, {threads} threads")
    table.add_column("what")
    table.add_column("value", justify="right")
    rows = (("parameters", f"{r.parameters:,}"), ("ONNX size (MB)", f"{r.size_mb:.2f}"),
            ("GFLOPs", f"{r.gflops:.3f}"), ("FPS PyTorch", f"{r.fps_torch:.1f}"),
            ("FPS ONNX Runtime", f"{r.fps_onnx:.1f}"),
            ("FPS ONNX Runtime + NMS", f"{r.fps_onnx_nms:.1f}"))  # fmt: skip
    for k, v in rows:
        table.add_row(k, v)
    console.print(table)
    if json_path is not None:
        write_json(json_path, r.__dict__)


@app.command("anchors")
def anchors_command(
    data: Annotated[Path, typer.Argument(help="Dataset YAML.")],
    imgsz: Annotated[int, typer.Option(help="Input size.")] = 320,
    seed: Annotated[int, typer.Option(help="Seed.")] = 0,
) -> None:
    """Nine k-means anchors (1 − IoU distance) for a dataset at the input size."""
    from aeroinspect.detect.data import kmeans_anchors

    anchors = kmeans_anchors(_dataset(data), imgsz, seed=seed)
    console.print(json.dumps([[round(float(w), 1), round(float(h), 1)] for w, h in anchors]))
