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
    python benchmarks/accuracy.py --ray local     # each (case, seed) a Ray task
"""

import argparse
import sys
from pathlib import Path

from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from aeroinspect.evaluation.batch import execute
from aeroinspect.evaluation.vo_accuracy import (
    CASES,
    QUICK,
    SEEDS,
    assemble,
    judge,
    metres,
    read_table,
    run_seed,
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
    parser.add_argument("--ray", help="run each (case, seed) as a Ray task: 'local' or HOST:PORT")
    parser.add_argument("--cpus-per-task", type=float, default=1.0)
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
    known = {c.key: c for c in CASES}
    keys = args.cases.split(",") if args.cases else list(QUICK if args.quick else known)
    unknown = [k for k in keys if k not in known]
    if unknown:
        print(f"unknown case(s): {', '.join(unknown)}", file=sys.stderr)
        return 2
    baseline = read_table(args.baseline) if args.baseline.is_file() else {}
    seeds = tuple(args.seeds)
    tasks = [(known[key], args.data, seed) for key in keys for seed in seeds]
    with Progress(console=console, transient=True) as progress:
        bar = progress.add_task("VO accuracy", total=len(tasks))

        def show(done: int, total: int, what: str) -> None:
            progress.update(bar, completed=done, description=what)
            if not console.is_terminal:
                print(f"[{done}/{total}] {what}", flush=True)

        outcomes = execute(run_seed, tasks, ray=args.ray, cpus=args.cpus_per_task,
                           threads=None if args.ray else 2, progress=show,
                           describe=lambda t: f"{t[0].key} seed {t[2]}")  # fmt: skip
    records: dict[str, list[dict]] = {key: [] for key in keys}
    for (case, _, seed), outcome in zip(tasks, outcomes, strict=True):
        value = outcome.value if outcome.error is None else {"seed": seed, "error": outcome.error}
        records[case.key].append(value)
        if outcome.error is not None:
            print(f"{case.key} seed {seed}: {outcome.error}", file=sys.stderr)
    rows = [assemble(known[key], records[key]) for key in keys]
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
