"""``aeroinspect demo --quick``: the comparison, one image per method and the stats (the
full demo is the simulated flight, tested in tests/sim)."""

import json
from pathlib import Path

from aeroinspect.enhance import METHODS


def test_demo_writes_everything(run, tmp_path: Path) -> None:
    out = tmp_path / "demo"
    result = run("demo", "--quick", "-o", out, "--json", tmp_path / "s.json")
    assert result.code == 0
    assert (out / "compare.png").stat().st_size > 10_000
    assert {p.stem for p in out.glob("*.png")} == {*METHODS, "compare"}
    stats = json.loads((tmp_path / "s.json").read_text())["methods"]
    assert stats["identity"]["mean"] < 30  # the scene is dark
    assert stats["afe"]["fast_corners"] > 5 * stats["identity"]["fast_corners"]
    assert stats["afe"]["contrast"] > stats["identity"]["contrast"]
    assert json.loads((out / "stats.json").read_text())["methods"] == stats
    assert not list(tmp_path.glob(".*partial*"))
