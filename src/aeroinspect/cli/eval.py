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
