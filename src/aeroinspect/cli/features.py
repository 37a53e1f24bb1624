"""``aeroinspect features``: extract ORB features and match stereo pairs, by front end."""

from dataclasses import replace
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.table import Table

from aeroinspect.cli._common import console, progress_bar, staged_output, write_json
from aeroinspect.datasets.media import read_image, resolve_inputs, write_image
from aeroinspect.enhance import METHODS, to_grey
from aeroinspect.errors import InputError
from aeroinspect.features import FRONTENDS, ORBConfig, Runner, make_runner, stereo_match
from aeroinspect.features.thresholds import POLICIES
from aeroinspect.report.features import draw_keypoints, draw_stereo

app = typer.Typer(
    help="ORB features with the adaptive FAST threshold, and stereo matching.", no_args_is_help=True
)

Threshold = Annotated[str | None, typer.Option(help=f"FAST thresholds: {', '.join(POLICIES)}.")]
Enhance = Annotated[str | None, typer.Option(help=f"Enhancement: {', '.join(METHODS)}.")]
FrontEndName = Annotated[str, typer.Option("--frontend", help=f"Preset: {', '.join(FRONTENDS)}.")]
Count = Annotated[int, typer.Option("--features", "-n", help="Features per image.")]
NoiseFactor = Annotated[
    float,
    typer.Option(help="Adaptive thresholds never below 4k and k × the noise estimate (0: Eq. "
                 "5.18-5.19 exactly)."),
]  # fmt: skip


def _runner(
    frontend: str,
    threshold: str | None,
    enhance: str | None,
    n: int,
    noise_factor: float = ORBConfig.noise_factor,
) -> Runner:
    if frontend not in FRONTENDS:
        raise InputError(f"unknown front end {frontend!r}; choose one of: {', '.join(FRONTENDS)}")
    base = FRONTENDS[frontend]
    if base.detector != "orb" and threshold is not None:
        raise InputError(f"--threshold is an ORB setting; the {frontend} front end has none")
    chosen = replace(
        base,
        name=base.name if threshold is None and enhance is None else "custom",
        enhancer=base.enhancer if enhance is None else enhance,
        threshold=base.threshold if threshold is None else threshold,
    )
    if chosen.enhancer not in METHODS:
        raise InputError(
            f"unknown enhancement {chosen.enhancer!r}; choose one of: {', '.join(METHODS)}"
        )
    return make_runner(chosen, replace(ORBConfig(), n_features=n, noise_factor=noise_factor))


def _read_grey(path: Path) -> np.ndarray:
    image = read_image(path)
    return to_grey(image[..., :3] if image.ndim == 3 else image)


def coverage(xy: np.ndarray, shape: tuple[int, ...], cell: int = 32) -> float:
    """Fraction of ``cell``×``cell`` cells of the image holding at least one keypoint."""
    h, w = shape[:2]
    nx, ny = -(-w // cell), -(-h // cell)
    cells = np.unique(
        (xy[:, 1] // cell).astype(np.int64) * nx + (xy[:, 0] // cell).astype(np.int64)
    )
    return float(cells.size / (nx * ny))


@app.command("extract")
def extract_command(
    inputs: Annotated[list[Path], typer.Argument(metavar="IMAGE...", help="Images or folders.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Folder for the drawings.")],
    frontend: FrontEndName = "orb",
    threshold: Threshold = None,
    enhance: Enhance = None,
    n: Count = 1000,
    noise_factor: NoiseFactor = ORBConfig.noise_factor,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the counts.")] = None,
) -> None:
    """Extract ORB features; draw them and print counts per image.

    Example: aeroinspect features extract frames/ -o out/ --frontend afe
    """
    runner = _runner(frontend, threshold, enhance, n, noise_factor)
    sources = resolve_inputs(inputs)
    if any(src.kind == "video" for src in sources):
        raise InputError("features extract takes images and folders of images, not videos")
    paths = [p for src in sources for p in (src.images or (src.path,))]
    rows = []
    with staged_output(output) as staging, progress_bar() as bar:
        task = bar.add_task("extract", total=len(paths))
        for path in paths:
            image = to_grey(
                read_image(path)[..., :3] if read_image(path).ndim == 3 else read_image(path)
            )
            enhanced, feats = runner(image)
            write_image(
                staging.path_for(output / f"{path.stem}_keypoints.png"),
                draw_keypoints(enhanced, feats),
            )
            rows.append(
                {
                    "image": str(path),
                    "keypoints": len(feats),
                    "per_octave": np.bincount(feats.octave, minlength=8).tolist(),
                    "thresholds": list(feats.thresholds),
                    "second_pass_cells": feats.second_pass_cells,
                    "coverage": coverage(feats.xy, image.shape),
                }
            )
            bar.advance(task)
    table = Table(
        title=f"ORB features ({runner.frontend.name}: enhance {runner.frontend.enhancer}, "
        f"{runner.frontend.threshold} thresholds)"
    )
    for col in ("image", "keypoints", "θ_ini/θ_min", "second-pass cells", "coverage"):
        table.add_column(col, justify="left" if col == "image" else "right")
    for r in rows:
        table.add_row(
            Path(r["image"]).name,
            str(r["keypoints"]),
            "/".join(map(str, r["thresholds"])),
            str(r["second_pass_cells"]),
            f"{r['coverage']:.3f}",
        )
    console.print(table)
    if json_path is not None:
        write_json(json_path, {"frontend": runner.frontend.__dict__, "images": rows})


@app.command("stereo")
def stereo_command(
    left: Annotated[Path, typer.Argument(help="Left image of a rectified pair.")],
    right: Annotated[Path, typer.Argument(help="Right image of a rectified pair.")],
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help="Drawing of the matches.")
    ] = None,
    frontend: FrontEndName = "orb",
    threshold: Threshold = None,
    enhance: Enhance = None,
    n: Count = 1000,
    max_disparity: Annotated[float, typer.Option(help="Largest disparity searched (px).")] = 128.0,
    noise_factor: NoiseFactor = ORBConfig.noise_factor,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the counts.")] = None,
) -> None:
    """Match a rectified stereo pair along rows: left points, right points, good matches.

    Example: aeroinspect features stereo left.png right.png --frontend afe -o matches.png
    """
    runner = _runner(frontend, threshold, enhance, n, noise_factor)
    images = [_read_grey(left), _read_grey(right)]
    if images[0].shape != images[1].shape:
        raise InputError(
            f"{left} and {right} differ in size: {images[0].shape} vs {images[1].shape}"
        )
    (el, fl), (er, fr) = runner(images[0]), runner(images[1])
    matches = stereo_match(fl, fr, el, er, runner.extractor, max_disparity=max_disparity)
    result = {
        "left_points": len(fl),
        "right_points": len(fr),
        "good_matches": len(matches),
        "median_disparity": float(np.median(matches.disparity)) if len(matches) else None,
        "thresholds": list(fl.thresholds),
        "frontend": runner.frontend.__dict__,
    }
    if output is not None:
        with staged_output(output) as staging:
            write_image(staging.path_for(output), draw_stereo(el, er, fl, fr, matches))
    console.print(
        f"left points {len(fl)}, right points {len(fr)}, good matches {len(matches)}"
        f" ({runner.frontend.name}; thresholds {fl.thresholds[0]}/{fl.thresholds[1]})"
    )
    if json_path is not None:
        write_json(json_path, result)
