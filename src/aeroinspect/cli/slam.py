"""``aeroinspect slam``: visual odometry over a dataset."""

import csv
from pathlib import Path
from typing import Annotated

import typer

from aeroinspect.cli._common import console, progress_bar, staged_output, write_json
from aeroinspect.datasets.detect import open_dataset
from aeroinspect.errors import InputError
from aeroinspect.evaluation.table import markdown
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


@app.command("ablation")
def ablation_command(
    datasets: Annotated[list[Path], typer.Argument(metavar="DATASET...", help="Datasets to run.")],
    frontends: Annotated[str, typer.Option(help="Comma-separated front ends.")] = ",".join(
        FRONTENDS
    ),
    runs: Annotated[int, typer.Option(help="Runs per dataset and front end (seed + i).")] = 3,
    seed: Annotated[int, typer.Option(help="Seed of run 0.")] = 0,
    mono: Annotated[
        bool | None,
        typer.Option(
            "--mono/--stereo", help="Force a mode (default: stereo when the data has it)."
        ),
    ] = None,
    json_path: Annotated[
        Path | None, typer.Option("--json", help="Write every run's record.")
    ] = None,
) -> None:
    """The thesis-style table: median RMS ATE per dataset and front end over N runs,
    '-' where most runs lost track (SE3 alignment for stereo, Sim3 for monocular)."""
    names = [f.strip() for f in frontends.split(",") if f.strip()]
    unknown = [n for n in names if n not in FRONTENDS]
    if unknown:
        raise InputError(
            f"unknown front end(s) {', '.join(unknown)}; choose from {', '.join(FRONTENDS)}"
        )
    if runs < 1:
        raise InputError("--runs must be at least 1")
    sequences = [open_dataset(d) for d in datasets]  # check every dataset before running any
    records = []
    with progress_bar() as bar:
        task = bar.add_task("ablation", total=len(sequences) * len(names) * runs)
        for path, sequence in zip(datasets, sequences, strict=True):
            monocular = (not sequence.rig.stereo) if mono is None else mono
            if sequence.groundtruth is None:
                raise InputError(f"{path}: no ground truth; the table needs it")
            run = run_mono if monocular else run_stereo
            alignment = Alignment.SIM3 if monocular else Alignment.SE3
            for name in names:
                for i in range(runs):
                    result = run(sequence, name, seed=seed + i)
                    rmse = None
                    if result.lost_at is None and len(result.trajectory) >= 3:
                        err, *_ = ape(
                            sequence.groundtruth, result.trajectory, alignment, max_diff=0.02
                        )
                        rmse = err.rmse
                    records.append(
                        {
                            "sequence": path.name,
                            "method": name,
                            "run": i,
                            "rmse": rmse,
                            "tracked": len(result.trajectory),
                            "frames": len(sequence),
                            "lost_at": result.lost_at,
                        }
                    )
                    bar.advance(task)
    typer.echo(markdown(records))
    if json_path is not None:
        write_json(json_path, {"runs": records})
