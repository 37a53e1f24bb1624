"""The VO held to its committed accuracy baseline (benchmarks/accuracy_baseline.json)."""

from pathlib import Path

import pytest

from aeroinspect.evaluation.vo_accuracy import CASES, QUICK, judge, read_table, run_case

BASELINE = Path(__file__).resolve().parents[2] / "benchmarks" / "accuracy_baseline.json"
KNOWN = {c.key: c for c in CASES}


def test_the_baseline_covers_every_case() -> None:
    table = read_table(BASELINE)
    assert set(table) == set(KNOWN)
    assert all(len(r["runs"]) == 3 for r in table.values())


@pytest.mark.parametrize("key", QUICK)
def test_no_row_lost_or_worse_than_the_baseline(shared_data: Path, key: str) -> None:
    """Seed 0 of each quick case against the baseline's seed-0 run: never fewer frames
    tracked, never more than 25 % more ATE."""
    base = read_table(BASELINE)[key]
    row = run_case(KNOWN[key], shared_data, seeds=(0,)).as_dict()
    verdict = judge(row, base)
    assert verdict.status not in ("lost", "worse"), verdict.reason


def _row(tracked: int, ate: float | None, seed: int = 0) -> dict:
    run = {"seed": seed, "tracked": tracked, "ate": ate, "ate_pct": None, "first": 0}
    return {"key": "k", "frames": 10, "tracked": tracked, "ate": ate, "runs": [run]}


def test_judge_flags_a_lost_frame_and_a_worse_ate() -> None:
    base = _row(10, 0.10)
    assert judge(_row(10, 0.12), base).status == "ok"
    assert judge(_row(10, 0.13), base).status == "worse"
    assert judge(_row(9, 0.05), base).status == "lost"
    assert judge(_row(10, None), base).status == "worse"
    assert judge(_row(10, 0.05), base).status == "better"
    assert judge(_row(10, 0.05), None).status == "new"
    # the absolute floor: a 0.3 mm ATE may grow to 0.8 mm
    assert judge(_row(10, 0.0007), _row(10, 0.0003)).status == "ok"
