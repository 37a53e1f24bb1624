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


def _row(script: str, *results: str) -> str:
    """What ``benchmarks/SCRIPT --from`` prints for the committed JSON ``results``."""
    return subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / script), "--from",
         *(str(ROOT / "benchmarks" / r) for r in results)],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip


def test_the_relocalisation_rows_are_the_committed_results() -> None:
    readme = (ROOT / "README.md").read_text().splitlines()
    runs = {
        "glide": ("afe", "learned", "afe_imu", "learned_imu"),
        "mission with gravity": ("afe_mission_imu", "learned_mission_imu"),
        "glide, tiled plates": ("afe_tiled", "learned_tiled", "afe_imu_tiled", "learned_imu_tiled"),
        "mission, tiled plates": ("afe_mission_tiled", "learned_mission_tiled"),
        "mission with gravity, tiled plates": (
            "afe_mission_imu_tiled",
            "learned_mission_imu_tiled",
        ),
    }
    for name, runs_of in runs.items():
        row = _row("relocalise.py", *(f"relocalise_{f}.json" for f in runs_of))
        assert row in readme, name


def test_the_loop_closure_rows_are_the_committed_results() -> None:
    readme = (ROOT / "README.md").read_text().splitlines()
    for plates in ("", "_tiled"):
        for mode in ("", "_mono"):
            name = f"loop_closure{mode}{plates}_results.json"
            assert _row("loop_closure.py", name) in readme, name


def test_the_re_inspection_rows_are_the_committed_results() -> None:
    readme = (ROOT / "README.md").read_text().splitlines()
    names = ("reinspect_results.json", "reinspect_map_results.json")
    for name in (*names, *(n.replace("_results", "_tiled_results") for n in names)):
        assert _row("reinspect.py", name) in readme, name
