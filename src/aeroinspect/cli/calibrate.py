"""``aeroinspect calibrate``: checkerboard calibration to a CAM.yaml."""

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
import yaml

from aeroinspect.calibration import calibrate, calibrate_stereo
from aeroinspect.camera import CAM_YAML_SCHEMA, rig_to_mapping
from aeroinspect.cli._common import console, staged_output, write_json
from aeroinspect.datasets.media import iter_video, read_image, resolve_inputs
from aeroinspect.enhance import to_grey
from aeroinspect.errors import InputError
from aeroinspect.report.calibration import calibration_figure


def _board(text: str) -> tuple[int, int]:
    try:
        cols, rows = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--board {text!r}: expected COLSxROWS inner corners, e.g. 9x6") from None
    if cols < 2 or rows < 2:
        raise InputError(f"--board {text!r}: need at least 2x2 inner corners")
    return cols, rows


def _images(paths: list[Path], every: int) -> list[np.ndarray]:
    out = []
    for src in resolve_inputs(paths):
        if src.kind == "video":
            out += [to_grey(f) for i, f in enumerate(iter_video(src.path)) if i % every == 0]
        else:
            for p in src.images or (src.path,):
                image = read_image(p)
                out.append(to_grey(image[..., :3] if image.ndim == 3 else image))
    return out


def calibrate_command(
    inputs: Annotated[
        list[Path],
        typer.Argument(
            metavar="IMAGES_OR_VIDEO...", help="Board views; with --stereo: LEFT RIGHT."
        ),
    ],
    board: Annotated[str, typer.Option(help="Inner corners, COLSxROWS (e.g. 9x6).")],
    square: Annotated[float, typer.Option(help="Square side in metres.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="CAM.yaml to write.")] = Path(
        "CAM.yaml"
    ),
    stereo: Annotated[bool, typer.Option(help="Two folders/videos: left and right.")] = False,
    every: Annotated[int, typer.Option(help="Videos: use every N-th frame.")] = 10,
    rate: Annotated[float | None, typer.Option(help="Frame rate to record (Hz).")] = None,
    plot: Annotated[Path | None, typer.Option(help="Coverage and per-view error figure.")] = None,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the results.")] = None,
) -> None:
    """Calibrate from checkerboard views; write CAM.yaml with the reprojection error.

    Example: aeroinspect calibrate board/ --board 9x6 --square 0.025 -o CAM.yaml --plot cov.png
    """
    inner = _board(board)
    if square <= 0:
        raise InputError(f"--square must be positive, got {square}")
    if stereo:
        if len(inputs) != 2:
            raise InputError("--stereo takes two inputs: the left and the right views")
        cal, right, stereo_rms = calibrate_stereo(
            _images([inputs[0]], every), _images([inputs[1]], every), inner, square, rate
        )
        result = {
            "rms_left": cal.rms,
            "rms_right": right.rms,
            "rms_stereo": stereo_rms,
            "baseline": cal.rig.rectifier().baseline,
        }
    else:
        cal = calibrate(_images(inputs, every), inner, square, rate)
        result = {"rms": cal.rms}
    cam = cal.rig.left
    result |= {
        "views_used": len(cal.used),
        "fx": cam.fx,
        "fy": cam.fy,
        "cx": cam.cx,
        "cy": cam.cy,
        "distortion": list(cam.distortion),
    }
    with staged_output(output) as staging:
        text = (
            "# written by aeroinspect calibrate; schema:\n"
            + "".join(f"#   {line}\n" for line in CAM_YAML_SCHEMA.splitlines())
            + yaml.safe_dump(rig_to_mapping(cal.rig), sort_keys=False)
        )
        staging.path_for(output).write_text(text)
        if plot is not None:
            calibration_figure(
                cal.corners,
                cal.view_errors,
                cam.size,
                staging.path_for(plot),
                f"{len(cal.used)} views, RMS {cal.rms:.3f} px",
            )
    console.print(
        f"{len(cal.used)} views; RMS reprojection error {cal.rms:.4f} px; fx {cam.fx:.3f}"
        f" fy {cam.fy:.3f} cx {cam.cx:.3f} cy {cam.cy:.3f}; wrote {output}"
    )
    if json_path is not None:
        write_json(json_path, result)
