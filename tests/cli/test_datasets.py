"""``aeroinspect datasets info``."""

import json
from pathlib import Path


def test_info_describes_euroc(run, shared_data: Path, tmp_path: Path) -> None:
    result = run(
        "datasets", "info", shared_data / "euroc_v101_micro", "--json", tmp_path / "i.json"
    )
    assert result.code == 0, result.err
    assert "euroc (stereo)" in result.out and "752×480" in result.out
    info = json.loads((tmp_path / "i.json").read_text())
    assert info["frames"] == 50 and abs(info["baseline_m"] - 0.110) < 0.002


def test_info_errors_are_one_line(run, tmp_path: Path) -> None:
    result = run("datasets", "info", tmp_path / "missing")
    assert result.code == 2 and result.err.count("\n") == 1 and "no such file" in result.err
