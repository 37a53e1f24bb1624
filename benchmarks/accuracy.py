"""VO accuracy on every visible sequence, beside the committed baseline.

Runs each case of ``aeroinspect.evaluation.vo_accuracy.CASES`` (real and rendered
sequences × ``orb``/``afe`` × stereo/mono where the data allows) once per seed, prints the
table with the baseline's numbers beside today's and a verdict per row, and writes the
JSON (``--json``). ``--write-baseline`` replaces ``benchmarks/accuracy_baseline.json``;
``--markdown`` prints the README's rows (``--from JSON``: those of a saved table, without
running anything). Exit status 1 when a row is lost or worse.

    python benchmarks/accuracy.py                 # every case, seeds 0 1 2 (~15 min)
    python benchmarks/accuracy.py --quick         # the subset `make test` reruns
    python benchmarks/accuracy.py --cases kitti_seq1/stereo/afe --seeds 0
"""

import argparse
import sys
from pathlib import Path

import cv2
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from aeroinspect.evaluation.vo_accuracy import (
    CASES,
    QUICK,
    SEEDS,
    judge,
    metres,
    read_table,
    run_case,
    write_table,
)

HERE = Path(__file__).resolve().parent
DEFAULT_DATA = HERE.parents[1] / "shared" / "data"
BASELINE = HERE / "accuracy_baseline.json"
console = Console(width=140)


def _fmt_pct(v: float | None) -> str:
    return "—" if v is None else f"{v:.2f} %"


def markdown(rows: list[dict]) -> str:
    lines = [
        "| sequence / mode / front end | tracked | RMS ATE | % of path | first posed frame |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        firsts = sorted({run["first"] for run in r["runs"] if run["first"] is not None})
        lines.append(
            f"| {r['key']} | {r['tracked']}/{r['frames']} | {metres(r['ate'])} | "
            f"{_fmt_pct(r['ate_pct'])} | {', '.join(map(str, firsts)) or '—'} |"
        )
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--cases", help="comma-separated case keys (default: all)")
    parser.add_argument("--quick", action="store_true", help="only the cases `make test` reruns")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    parser.add_argument("--baseline", type=Path, default=BASELINE)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--write-baseline", action="store_true")
    parser.add_argument("--markdown", action="store_true", help="print the README rows")
    parser.add_argument(
        "--from",
        dest="source",
        type=Path,
        help="print the README rows of a saved table, run nothing",
    )
    args = parser.parse_args()
    if args.source is not None:
        print(markdown(list(read_table(args.source).values())))
        return 0
    cv2.setNumThreads(2)
    known = {c.key: c for c in CASES}
    keys = args.cases.split(",") if args.cases else list(QUICK if args.quick else known)
    unknown = [k for k in keys if k not in known]
    if unknown:
        print(f"unknown case(s): {', '.join(unknown)}", file=sys.stderr)
        return 2
    baseline = read_table(args.baseline) if args.baseline.is_file() else {}
    seeds = tuple(args.seeds)
    rows = []
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("VO accuracy", total=len(keys))
        for key in keys:
            progress.update(task, description=key)
            rows.append(run_case(known[key], args.data, seeds))
            if not console.is_terminal:
                r = rows[-1]
                print(f"{key}: tracked {r.tracked}/{r.frames}, ATE {metres(r.ate)}", flush=True)
            progress.advance(task)
    table = Table(title=f"VO accuracy, median of seeds {' '.join(map(str, seeds))}")
    for col in ("case", "tracked", "baseline", "RMS ATE", "baseline", "% path", "verdict"):
        table.add_column(col, justify="left" if col in ("case", "verdict") else "right")
    verdicts = []
    for row in rows:
        d = row.as_dict()
        base = baseline.get(row.key)
        v = judge(d, base)
        verdicts.append(v)
        table.add_row(
            row.key,
            f"{row.tracked}/{row.frames}",
            "—" if base is None else f"{base['tracked']}/{base['frames']}",
            metres(row.ate),
            "—" if base is None else metres(base["ate"]),
            _fmt_pct(row.ate_pct),
            f"{v.status} {v.reason}".strip(),
        )
    console.print(table)
    if args.markdown:
        print(markdown([r.as_dict() for r in rows]))
    if args.json:
        write_table(args.json, rows, seeds)
    if args.write_baseline:
        write_table(args.baseline, rows, seeds)
        console.print(f"baseline written: {args.baseline}")
        return 0
    return 1 if any(v.status in ("lost", "worse") for v in verdicts) else 0


if __name__ == "__main__":
    sys.exit(main())
