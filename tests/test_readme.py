"""The README's generated result rows match the committed benchmark JSON they come from."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_scale_rows_are_the_committed_results() -> None:
    rows = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks/scale.py"), "--from",
         str(ROOT / "benchmarks/scale_results.json")],
        capture_output=True, text=True, check=True,
    ).stdout.splitlines()  # fmt: skip
    readme = (ROOT / "README.md").read_text().splitlines()
    assert len(rows) == 2 and all(row in readme for row in rows)


def test_the_relocalisation_row_is_the_committed_results() -> None:
    row = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks/relocalise.py"), "--from",
         *(str(ROOT / f"benchmarks/relocalise_{f}.json")
           for f in ("afe", "learned", "afe_imu", "learned_imu"))],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    assert row in (ROOT / "README.md").read_text().splitlines()


def test_the_mission_map_relocalisation_row_is_the_committed_results() -> None:
    row = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks/relocalise.py"), "--from",
         *(str(ROOT / f"benchmarks/relocalise_{f}_mission.json") for f in ("afe", "learned"))],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    assert row in (ROOT / "README.md").read_text().splitlines()


def test_the_mission_map_relocalisation_row_with_gravity_is_the_committed_results() -> None:
    row = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks/relocalise.py"), "--from",
         *(str(ROOT / f"benchmarks/relocalise_{f}_mission_imu.json") for f in ("afe", "learned"))],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    assert row in (ROOT / "README.md").read_text().splitlines()


def test_the_loop_closure_rows_are_the_committed_results() -> None:
    for name in ("loop_closure_results.json", "loop_closure_mono_results.json"):
        row = subprocess.run(
            [sys.executable, str(ROOT / "benchmarks/loop_closure.py"), "--from",
             str(ROOT / "benchmarks" / name)],
            capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
        assert row in (ROOT / "README.md").read_text().splitlines(), name


def test_the_re_inspection_rows_are_the_committed_results() -> None:
    for name in ("reinspect_results.json", "reinspect_map_results.json"):
        row = subprocess.run(
            [sys.executable, str(ROOT / "benchmarks/reinspect.py"), "--from",
             str(ROOT / "benchmarks" / name)],
            capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
        assert row in (ROOT / "README.md").read_text().splitlines(), name
