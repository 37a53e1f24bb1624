"""Thesis-style result tables: median RMS ATE per sequence and method over runs.

Input records: ``{"sequence": str, "method": str, "rmse": float | null}`` (null: the run
failed, e.g. tracking was lost), one per run, from any number of JSON files (a record, a
list of records, or ``{"runs": [...]}``).
"""

import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from aeroinspect.errors import InputError


def load_records(paths: list[Path]) -> list[dict]:
    records = []
    for path in paths:
        if not path.is_file():
            raise InputError(f"{path}: no such file")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: not JSON ({exc.msg} at line {exc.lineno})") from None
        items = data.get("runs", [data]) if isinstance(data, dict) else data
        for i, item in enumerate(items):
            if not isinstance(item, dict) or not {"sequence", "method", "rmse"} <= set(item):
                raise InputError(f"{path}: record {i} lacks sequence, method or rmse")
            rmse = item["rmse"]
            if rmse is not None and not (isinstance(rmse, int | float) and math.isfinite(rmse)):
                raise InputError(f"{path}: record {i} has rmse {rmse!r}")
            records.append(
                {
                    "sequence": str(item["sequence"]),
                    "method": str(item["method"]),
                    "rmse": None if rmse is None else float(rmse),
                }
            )
    if not records:
        raise InputError("no result records given")
    return records


def summarise(records: list[dict]) -> tuple[list[str], list[str], dict[tuple[str, str], dict]]:
    """Sequences, methods (first-seen order) and per cell: median, runs, failures."""
    runs: dict[tuple[str, str], list[float | None]] = defaultdict(list)
    sequences, methods = [], []
    for r in records:
        if r["sequence"] not in sequences:
            sequences.append(r["sequence"])
        if r["method"] not in methods:
            methods.append(r["method"])
        runs[(r["sequence"], r["method"])].append(r["rmse"])
    cells = {}
    for key, values in runs.items():
        ok = [v for v in values if v is not None]
        failed = len(values) - len(ok)
        median = float(np.median(ok)) if ok and failed * 2 <= len(values) else None
        cells[key] = {"median": median, "runs": len(values), "failed": failed}
    return sequences, methods, cells


def markdown(records: list[dict], digits: int = 3) -> str:
    """The table: ``-`` where most runs failed (or none ran), ``*`` where some did; the
    average row covers the sequences where every method has a value."""
    sequences, methods, cells = summarise(records)
    lines = ["| sequence | " + " | ".join(methods) + " |", "| --- |" + " --- |" * len(methods)]
    complete = []
    for seq in sequences:
        row, values = [], []
        for m in methods:
            cell = cells.get((seq, m))
            if cell is None or cell["median"] is None:
                row.append("-")
                continue
            star = "*" if cell["failed"] else ""
            row.append(f"{cell['median']:.{digits}f}{star}")
            values.append(cell["median"])
        if len(values) == len(methods):
            complete.append(values)
        lines.append(f"| {seq} | " + " | ".join(row) + " |")
    if complete:
        avg = np.mean(np.array(complete), axis=0)
        lines.append(
            f"| average ({len(complete)}) | " + " | ".join(f"{v:.{digits}f}" for v in avg) + " |"
        )
    return "\n".join(lines)
