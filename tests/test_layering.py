"""The import contracts in pyproject.toml (import-linter): detection and odometry never
import each other, no branch imports the simulator, nothing imports the command line."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")


def _lint(src: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(src)}
    command = [str(LINT), "--config", str(ROOT / "pyproject.toml"), "--no-cache"]
    return subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)


def test_the_package_keeps_its_import_contracts() -> None:
    run = _lint(ROOT / "src")
    assert run.returncode == 0, run.stdout + run.stderr
    assert "3 kept, 0 broken" in run.stdout


@pytest.mark.parametrize(
    ("module", "line", "contract"),
    [
        ("detect/localise.py", "import aeroinspect.slam.frame", "parallel branches"),
        ("slam/tracking.py", "import aeroinspect.detect.localise", "parallel branches"),
        ("features/learned/data.py", "import aeroinspect.sim.world", "imports the simulator"),
        ("report/recording.py", "import aeroinspect.cli", "imports the command line"),
    ],
)
def test_a_crossing_import_breaks_its_contract(
    tmp_path: Path, module: str, line: str, contract: str
) -> None:
    src = tmp_path / "src"
    shutil.copytree(ROOT / "src" / "aeroinspect", src / "aeroinspect",
                    ignore=shutil.ignore_patterns("__pycache__", "*.onnx", "*.pt"))  # fmt: skip
    target = src / "aeroinspect" / module
    target.write_text(target.read_text() + f"\n{line}\n")
    run = _lint(src)
    assert run.returncode == 1, run.stdout + run.stderr
    broken = [ln for ln in run.stdout.splitlines() if ln.endswith("BROKEN")]
    assert any(contract in b for b in broken), run.stdout  # (the CLI imports sim: two break)
