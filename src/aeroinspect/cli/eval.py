"""``aeroinspect eval``: trajectory errors the way evo computes them (``-a``, ``-s``, ``-as``)."""

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from aeroinspect.cli._common import console, staged_output, write_json
from aeroinspect.errors import InputError
from aeroinspect.evaluation.table import load_records, markdown
from aeroinspect.evaluation.trajectory import RELATIONS, Alignment, ErrorStats, ape, rpe
from aeroinspect.report.trajectory import error_figure
from aeroinspect.trajectory import FORMATS, read_trajectory

app = typer.Typer(help="Trajectory evaluation: APE and RPE (evo).", no_args_is_help=True)

Gt = Annotated[Path, typer.Argument(help="Reference (ground-truth) trajectory.")]
Est = Annotated[Path, typer.Argument(help="Estimated trajectory (TUM; KITTI with -f kitti).")]
Fmt = Annotated[
    str, typer.Option("--format", "-f", help=f"Reference format: {', '.join(FORMATS)}.")
]
Align = Annotated[bool, typer.Option("--align", "-a", help="SE(3) Umeyama alignment.")]
Scale = Annotated[
    bool, typer.Option("--correct-scale", "-s", help="Correct the scale (-as: Sim(3)).")
]
Relation = Annotated[str, typer.Option(help=f"Error of: {', '.join(RELATIONS)}.")]
MaxDiff = Annotated[float, typer.Option(help="Largest timestamp difference matched (s).")]
Dups = Annotated[
    bool,
    typer.Option(
        "--allow-duplicate-stamps", help="Keep poses with repeated timestamps, as evo does."
    ),
]
Times = Annotated[Path | None, typer.Option(help="KITTI: a times.txt for both files.")]
Fps = Annotated[float, typer.Option(help="KITTI without --times: frame rate assumed.")]
Plot = Annotated[Path | None, typer.Option(help="Write a figure: top/side views and error.")]
Json = Annotated[Path | None, typer.Option("--json", help="Write the statistics.")]


def _load(gt: Path, est: Path, fmt: str, times: Path | None, fps: float, dups: bool):
    if fmt not in FORMATS:
        raise InputError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    est_fmt = "kitti" if fmt == "kitti" else "tum"
    return (
        read_trajectory(gt, fmt, times, fps, dups),
        read_trajectory(est, est_fmt, times, fps, dups),
    )


def _report(
    kind: str, stats: ErrorStats, unit: str, json_path: Path | None, extra: dict[str, object]
) -> None:
    table = Table(
        title=f"{kind} ({stats.alignment} alignment"
        + (f", scale {stats.scale:.5f})" if stats.scale != 1.0 else ")")
    )
    for col in ("matched", "rmse", "mean", "median", "std", "min", "max"):
        table.add_column(col, justify="right")
    table.add_row(
        f"{stats.matched}/{stats.estimated}",
        *(f"{getattr(stats, k):.6f}" for k in ("rmse", "mean", "median", "std", "min", "max")),
    )
    console.print(table)
    console.print(f"unit: {unit}")
    if json_path is not None:
        write_json(json_path, {"metric": kind, **extra, **stats.as_dict()})


def _check_relation(relation: str) -> None:
    if relation not in RELATIONS:
        raise InputError(f"unknown relation {relation!r}; choose one of {', '.join(RELATIONS)}")


@app.command("table")
def table_command(
    results: Annotated[
        list[Path],
        typer.Argument(metavar="RESULT_JSON...", help="Records: sequence, method, rmse."),
    ],
    digits: Annotated[int, typer.Option(help="Decimals.")] = 3,
) -> None:
    """Markdown table of the median RMS ATE per sequence and method (thesis Tables 5.1–5.3).

    '-' marks a cell where most runs failed; '*' one where some did.
    """
    typer.echo(markdown(load_records(results), digits))


Ray = Annotated[
    str | None,
    typer.Option(
        help="Run each job as a Ray task: 'local' (a cluster of this machine) or the "
        "address of a running cluster (HOST:PORT). Default: one after another, here."
    ),
]
CpusPerTask = Annotated[float, typer.Option(help="CPUs each Ray task asks for.")]
Threads = Annotated[
    int | None,
    typer.Option(help="Threads each run uses (default: the task's CPUs; serially, all cores)."),
]


def run_batch(jobs: list, ray: str | None, cpus: float, threads: int | None) -> list[dict]:
    """The jobs' records (:mod:`aeroinspect.evaluation.batch`), with a progress bar over them
    (a log line each where no bar shows)."""
    import sys

    from aeroinspect.cli._common import err_console, progress_bar
    from aeroinspect.evaluation.batch import execute, records, run_job

    with progress_bar() as bar:
        task = bar.add_task("runs", total=len(jobs))

        def show(done: int, total: int, what: str) -> None:
            bar.update(task, completed=done, description=f"done: {what}")
            if not err_console.is_terminal:
                print(f"[{done}/{total}] {what}", file=sys.stderr, flush=True)

        outcomes = execute(run_job, jobs, ray=ray, cpus=cpus, threads=threads, progress=show,
                           describe=lambda job: job.describe())  # fmt: skip
    return records(jobs, outcomes)


def runs_table(rows: list[dict]) -> Table:
    table = Table(title="runs")
    for col in ("sequence", "front end", "seed", "tracked", "RMS ATE (m)", "s", "error"):
        table.add_column(col, justify="left" if col in ("sequence", "error") else "right")
    for r in rows:
        tracked = "—" if r["frames"] is None else f"{r['tracked']}/{r['frames']}"
        ate = "lost" if r["rmse"] is None and r["error"] is None else (
            "—" if r["rmse"] is None else f"{r['rmse']:.4f}")  # fmt: skip
        table.add_row(r["sequence"], r["method"], str(r["seed"]), tracked, ate,
                      f"{r['seconds']:.1f}", r["error"] or "")  # fmt: skip
    return table


@app.command("batch")
def batch_command(
    jobs_file: Annotated[Path, typer.Argument(metavar="JOBS_YAML", help="The runs to make.")],
    ray: Ray = None,
    cpus_per_task: CpusPerTask = 1.0,
    threads: Threads = None,
    json_path: Json = None,
    digits: Annotated[int, typer.Option(help="Decimals of the table.")] = 3,
) -> None:
    """VO runs over sequences × front ends × seeds (× modes) from a YAML file; prints each
    run and the median RMS ATE table ('-': most runs lost or failed), serially or on Ray.
    Exit status 1 when a run failed (its row says why; the others are kept).

    JOBS_YAML: sequences (folders), frontends, seeds or runs, modes (stereo, mono, auto).
    """
    from aeroinspect.evaluation.batch import load_jobs

    jobs = load_jobs(jobs_file)
    rows = run_batch(jobs, ray, cpus_per_task, threads)
    console.print(runs_table(rows))
    typer.echo(markdown(rows, digits))
    if json_path is not None:
        write_json(json_path, {"jobs": str(jobs_file), "engine": "ray" if ray else "serial",
                               "ray": ray, "runs": rows})  # fmt: skip
    failed = [r for r in rows if r["error"] is not None]
    if failed:
        console.print(f"[red]{len(failed)} of {len(rows)} runs failed")
        raise typer.Exit(1)


@app.command("ape")
def ape_command(
    gt: Gt,
    est: Est,
    fmt: Fmt = "tum",
    align: Align = False,
    scale: Scale = False,
    relation: Relation = "trans",
    max_diff: MaxDiff = 0.01,
    allow_duplicate_stamps: Dups = False,
    times: Times = None,
    fps: Fps = 10.0,
    plot: Plot = None,
    json_path: Json = None,
    sequence: Annotated[str | None, typer.Option(help="Sequence label (eval table).")] = None,
    method: Annotated[str | None, typer.Option(help="Method label (eval table).")] = None,
) -> None:
    """Absolute pose error (evo_ape). Example: aeroinspect eval ape gt.txt est.txt -as"""
    _check_relation(relation)
    ref, estimate = _load(gt, est, fmt, times, fps, allow_duplicate_stamps)
    stats, error, ref_m, est_m = ape(
        ref, estimate, Alignment.from_flags(align, scale), relation, max_diff
    )
    if plot is not None:
        with staged_output(plot) as staging:
            error_figure(
                ref_m,
                est_m,
                error,
                staging.path_for(plot),
                f"APE {relation}: {est.name} vs {gt.name}, rmse {stats.rmse:.4f}",
            )
    labels = {"sequence": sequence or gt.parent.name, "method": method or est.stem}
    _report(
        "APE",
        stats,
        "deg" if relation == "rot" else "m",
        json_path,
        {"reference": str(gt), "estimate": str(est), "relation": relation, **labels},
    )


@app.command("rpe")
def rpe_command(
    gt: Gt,
    est: Est,
    fmt: Fmt = "tum",
    align: Align = False,
    scale: Scale = False,
    relation: Relation = "trans",
    delta: Annotated[float, typer.Option(help="Step between poses compared.")] = 1.0,
    delta_unit: Annotated[str, typer.Option(help="frames or m.")] = "frames",
    max_diff: MaxDiff = 0.01,
    allow_duplicate_stamps: Dups = False,
    times: Times = None,
    fps: Fps = 10.0,
    json_path: Json = None,
) -> None:
    """Relative pose error (evo_rpe). Example: aeroinspect eval rpe gt.txt est.txt --delta 1"""
    _check_relation(relation)
    ref, estimate = _load(gt, est, fmt, times, fps, allow_duplicate_stamps)
    stats, _ = rpe(
        ref, estimate, delta, delta_unit, Alignment.from_flags(align, scale), relation, max_diff
    )
    _report(
        f"RPE (delta {delta:g} {delta_unit})",
        stats,
        "deg" if relation == "rot" else "m",
        json_path,
        {
            "reference": str(gt),
            "estimate": str(est),
            "relation": relation,
            "delta": delta,
            "delta_unit": delta_unit,
        },
    )
