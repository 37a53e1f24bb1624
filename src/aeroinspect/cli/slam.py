"""``aeroinspect slam``: visual odometry over a dataset."""

import csv
from pathlib import Path
from typing import Annotated

import typer

from aeroinspect.cli._common import console, progress_bar, staged_output, write_json
from aeroinspect.datasets.detect import open_dataset
from aeroinspect.errors import InputError
from aeroinspect.evaluation.trajectory import Alignment, ape
from aeroinspect.features import FRONTENDS
from aeroinspect.slam.system import run_mono, run_stereo
from aeroinspect.trajectory import write_tum

app = typer.Typer(help="Visual odometry (stereo so far).", no_args_is_help=True)


@app.command("run")
def run_command(
    dataset: Annotated[Path, typer.Argument(help="Dataset folder (EuRoC, KITTI stereo, …).")],
    output: Annotated[Path, typer.Option("--output", "-o", help="TUM trajectory to write.")],
    frontend: Annotated[str, typer.Option(help=f"One of {', '.join(FRONTENDS)}.")] = "afe",
    stats: Annotated[Path | None, typer.Option(help="Per-frame statistics (CSV).")] = None,
    gt: Annotated[Path | None, typer.Option("--gt", help="Ground truth elsewhere.")] = None,
    camera: Annotated[Path | None, typer.Option(help="Camera file, where needed.")] = None,
    allow_lost: Annotated[bool, typer.Option(help="Exit 0 even when tracking is lost.")] = False,
    mono: Annotated[
        bool | None,
        typer.Option(
            "--mono/--stereo", help="Monocular or stereo (default: stereo when the data has it)."
        ),
    ] = None,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the summary.")] = None,
) -> None:
    """Track a dataset (stereo, or monocular up to scale); write the trajectory up to where
    tracking stopped.

    Example: aeroinspect slam run ../shared/data/euroc_v101_micro -o traj.txt --frontend afe
    """
    sequence = open_dataset(dataset, camera=camera, gt=gt)
    monocular = (not sequence.rig.stereo) if mono is None else mono
    if not monocular and not sequence.rig.stereo:
        raise InputError(f"{dataset}: no right camera; use --mono")
    with progress_bar() as bar:
        task = bar.add_task(f"slam ({frontend})", total=len(sequence))

        def show(row: dict) -> None:
            bar.update(
                task,
                advance=1,
                description=f"slam ({frontend}) {row['state']} {row['inliers']} inliers",
            )

        result = (run_mono if monocular else run_stereo)(sequence, frontend, progress=show)
    summary: dict[str, object] = {
        "dataset": str(dataset),
        "frontend": frontend,
        "frames": len(sequence),
        "mode": "mono" if monocular else "stereo",
        "processed": result.frames,
        "tracked": len(result.trajectory),
        "lost_at": result.lost_at,
        "keyframes": sum(r["keyframe"] for r in result.stats),
    }
    if sequence.groundtruth is not None and len(result.trajectory) >= 3:
        alignment = Alignment.SIM3 if monocular else Alignment.SE3
        err, *_ = ape(sequence.groundtruth, result.trajectory, alignment, max_diff=0.02)
        summary["ate_rmse"] = err.rmse
        summary["ate_alignment"] = alignment.value
        summary["ate_matched"] = err.matched
    with staged_output(output) as staging:
        write_tum(staging.path_for(output), result.trajectory)
        if stats is not None:
            with staging.path_for(stats).open("w", newline="") as handle:
                writer = csv.DictWriter(handle, fieldnames=list(result.stats[0]))
                writer.writeheader()
                writer.writerows(result.stats)
    line = (
        f"tracked {summary['tracked']}/{summary['frames']} frames, {summary['keyframes']} keyframes"
    )
    if "ate_rmse" in summary:
        line += f", ATE ({summary['ate_alignment']}) {summary['ate_rmse']:.4f} m"
    console.print(line + f"; wrote {output}")
    if json_path is not None:
        write_json(json_path, summary)
    message = None
    if len(result.trajectory) == 0:
        message = f"tracking never initialised in {result.frames} frames (too few stereo points)"
    elif result.lost_at is not None:
        message = f"tracking lost at frame {result.lost_at}; the trajectory ends there"
    if message is not None:
        if not allow_lost:
            raise InputError(message + " (pass --allow-lost to exit 0)")
        console.print(f"[yellow]{message}")
