"""``aeroinspect datasets``: what a dataset folder holds."""

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.table import Table

from aeroinspect.camera import PinholeCamera
from aeroinspect.cli._common import console, progress_bar, staged_output, write_json
from aeroinspect.datasets.detect import FORMATS, open_dataset
from aeroinspect.datasets.euroc import write_euroc
from aeroinspect.datasets.room import Room, RoomSequence, default_textures, loop_path
from aeroinspect.errors import InputError

app = typer.Typer(
    help="Datasets: EuRoC, TUM RGB-D, KITTI, image folders, videos.", no_args_is_help=True
)


@app.command("info")
def info_command(
    path: Annotated[Path, typer.Argument(help="Dataset folder or video file.")],
    fmt: Annotated[
        str | None, typer.Option("--format", "-f", help=f"One of {', '.join(FORMATS)} (detected).")
    ] = None,
    camera: Annotated[
        Path | None, typer.Option(help="Camera file (CAM.yaml, ORB-SLAM, EuRoC).")
    ] = None,
    gt: Annotated[
        Path | None, typer.Option("--gt", help="Ground truth elsewhere (TUM/EuRoC csv).")
    ] = None,
    fps: Annotated[float | None, typer.Option(help="Rate to assume without timestamps.")] = None,
    mono: Annotated[bool, typer.Option("--mono", help="Use only the left camera.")] = False,
    topic: Annotated[str | None, typer.Option(help="Bags: the image topic.")] = None,
    intrinsics: Annotated[
        str | None, typer.Option(help="fx,fy,cx,cy[,k1,k2,p1,p2[,k3]] instead of a camera file.")
    ] = None,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the description.")] = None,
) -> None:
    """Detect the format; print frames, rate, duration, resolution, camera, ground truth."""
    info = open_dataset(path, fmt, camera, gt, fps, mono, topic, intrinsics).info()
    table = Table(title=f"{path}", show_header=False)
    table.add_column("what")
    table.add_column("value")
    cam = info["camera"]
    rows = [
        ("format", info["format"] + (" (stereo)" if info["stereo"] else " (mono)")),
        ("frames", str(info["frames"])),
        ("rate", f"{info['rate_hz']:.3f} Hz" if info["rate_hz"] else "-"),
        ("duration", f"{info['duration_s']:.3f} s"),
        ("timestamps", info["timestamps"]),
        (
            "resolution",
            f"{info['resolution'][0]}×{info['resolution'][1]}, {info['channels']} channel(s)",
        ),
        ("camera", f"fx {cam['fx']:.3f} fy {cam['fy']:.3f} cx {cam['cx']:.3f} cy {cam['cy']:.3f}"),
        ("distortion", " ".join(f"{v:.6g}" for v in cam["distortion"])),
    ]
    if info["stereo"]:
        rows.append(("baseline", f"{info['baseline_m']:.4f} m"))
    gt_info = info["groundtruth"]
    rows.append(
        (
            "ground truth",
            "none"
            if gt_info is None
            else f"{gt_info['poses']} poses; {gt_info['frames_covered']}/{info['frames']} frames "
            f"within {gt_info['within_s']} s"
            + (
                f"; {gt_info['repeated_stamps']} repeated timestamp(s)"
                if gt_info["repeated_stamps"]
                else ""
            ),
        )
    )
    rows += [("note", n) for n in info["notes"]]
    for row in rows:
        table.add_row(*row)
    console.print(table)
    if json_path is not None:
        write_json(json_path, info)


@app.command("render-room")
def render_room_command(
    output: Annotated[Path, typer.Argument(help="Folder for the EuRoC-format dataset.")],
    textures: Annotated[Path, typer.Option(help="Data folder with the wall photographs.")] = Path(
        __file__
    )
    .resolve()
    .parents[4]
    / "shared"
    / "data",
    frames: Annotated[int, typer.Option(help="Frames at 20 Hz.")] = 300,
    yaw: Annotated[float, typer.Option(help="Total yaw along the path (degrees).")] = 180.0,
    gain: Annotated[float, typer.Option(help="Intensity scale (0.05: dark).")] = 1.0,
    noise: Annotated[float, typer.Option(help="Gaussian noise σ (grey levels).")] = 0.0,
    seed: Annotated[int, typer.Option(help="Noise seed.")] = 0,
) -> None:
    """Render a stereo sequence in a room papered with photographs, with ground truth."""
    if frames < 2:
        raise InputError("--frames must be at least 2")
    t, poses = loop_path(frames=frames, yaw_total=np.radians(yaw))
    camera = PinholeCamera(376.0, 376.0, 376.0, 240.0, (752, 480))
    sequence = RoomSequence(
        Room(default_textures(textures)), camera, 0.05, t, poses, gain, noise, seed
    )
    with staged_output(output) as staging, progress_bar() as bar:
        task = bar.add_task("render", total=frames)

        def frames_with_progress():
            for frame in sequence:
                bar.advance(task)
                yield frame

        root = staging.path_for(output)
        write_euroc(root, frames_with_progress(), sequence.rig, sequence.groundtruth)
    console.print(f"wrote {frames} stereo frames with ground truth to {output}")
