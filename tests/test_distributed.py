"""Data-parallel training (issue 24): the shards, and two real gloo processes launched by
torchrun, for the detector and for the keypoint network (tests/ddp_harness.py is a
rank)."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aeroinspect.distributed import Context, shard

HERE = Path(__file__).resolve().parent
HARNESS = HERE / "ddp_harness.py"
TORCHRUN = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2"]


@pytest.mark.parametrize("world", [1, 2, 3])
def test_the_shards_cover_every_sample_once_an_epoch(world: int) -> None:
    for n in range(world, 40):
        for batch in (1, 3, 4, 16):
            ranks = [shard(n, Context(rank=r, world=world), batch, 7, 2) for r in range(world)]
            steps = {len(b) for b in ranks}
            assert len(steps) == 1  # every rank reaches every gradient reduction
            seen = np.concatenate([np.concatenate(b) for b in ranks])
            assert sorted(seen.tolist()) == list(range(n))  # once each, none padded
            sizes = [len(x) for b in ranks for x in b]
            extra = int(n % world != 0)  # a rank with one of the n mod world extras
            assert min(sizes) >= 1 and max(sizes) <= batch + extra
            assert max(sizes) - min(sizes) <= 1
    one = shard(20, Context(), 4, 7, 0)
    assert [x.tolist() for x in one] == [x.tolist() for x in shard(20, Context(), 4, 7, 0)]
    assert [x.tolist() for x in one] != [x.tolist() for x in shard(20, Context(), 4, 7, 1)]


def test_fewer_samples_than_ranks_is_a_clear_error() -> None:
    from aeroinspect.errors import ConfigError

    with pytest.raises(ConfigError, match="3 training samples cannot be shared by 4"):
        shard(3, Context(rank=0, world=4), 2, 0, 0)


def _ranks(task: str, *args: str, timeout: float = 240) -> None:
    proc = subprocess.run([*TORCHRUN, str(HARNESS), task, *args], capture_output=True,
                          text=True, timeout=timeout)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]


def _reports(folder: Path) -> list[dict]:
    return [json.loads((folder / f"rank{r}.json").read_text()) for r in (0, 1)]


@pytest.fixture(scope="module")
def synth(tmp_path_factory) -> Path:
    from aeroinspect.detect.synth import write_synth

    return write_synth(tmp_path_factory.mktemp("synth"), {"train": 16, "val": 4}, size=160, seed=3)


@pytest.mark.slow
def test_two_ranks_train_the_detector_alike_and_only_rank_0_writes(
    synth: Path, tmp_path: Path
) -> None:
    _ranks("detect", str(synth), str(tmp_path / "out"), str(tmp_path / "rep"), "--epochs", "2")
    a, b = _reports(tmp_path / "rep")
    assert a["weights"] == b["weights"]  # identical after every step's averaged update
    assert a["epochs"] == b["epochs"] == 2 and a["steps_per_epoch"] == 2
    assert len(a["losses"]) == len(b["losses"]) == 4 and a["losses"] != b["losses"]
    for epoch in (1, 2):  # shards[0] is the step count's look at epoch 0
        assert sorted(a["shards"][epoch] + b["shards"][epoch]) == list(range(16))
    assert not (tmp_path / "out" / "rank1").exists()
    written = sorted(p.name for p in (tmp_path / "out" / "rank0").iterdir())
    assert written == ["best.pt", "last.pt", "log.csv", "loss.png"]


@pytest.mark.slow
def test_under_a_time_budget_both_ranks_stop_at_the_same_step(synth: Path, tmp_path: Path) -> None:
    """Rank 1 is slowed: its clock runs out first, and rank 0 stops with it."""
    _ranks("detect", str(synth), str(tmp_path / "out"), str(tmp_path / "rep"),
           "--epochs", "50", "--budget", "0.5", "--slow", timeout=120)  # fmt: skip
    a, b = _reports(tmp_path / "rep")
    assert a["epochs"] == b["epochs"] < 50
    assert len(a["losses"]) == len(b["losses"])
    with (tmp_path / "out" / "rank0" / "log.csv").open() as handle:
        assert len(list(csv.DictReader(handle))) == a["epochs"]


@pytest.mark.slow
def test_resuming_the_detector_gives_the_uninterrupted_runs_next_losses(
    synth: Path, tmp_path: Path
) -> None:
    whole, cut, rest = (tmp_path / k for k in ("whole", "cut", "rest"))
    _ranks("detect", str(synth), str(whole / "out"), str(whole), "--epochs", "3")
    # stopped before step 5 (the third epoch's first): last.pt holds epoch 1
    _ranks("detect", str(synth), str(cut / "out"), str(cut), "--epochs", "3", "--stop-at", "5")
    last = cut / "out" / "rank0" / "last.pt"
    _ranks("detect", str(synth), str(rest / "out"), str(rest), "--epochs", "3",
           "--resume", str(last))  # fmt: skip
    for w, r in zip(_reports(whole), _reports(rest), strict=True):
        assert len(w["losses"]) == 6 and len(r["losses"]) == 2
        np.testing.assert_allclose(r["losses"], w["losses"][4:], rtol=1e-6)
        assert r["weights"] == w["weights"]


@pytest.mark.slow
def test_two_ranks_train_the_keypoint_network_alike_and_resume(tmp_path: Path) -> None:
    whole, cut, rest = (tmp_path / k for k in ("whole", "cut", "rest"))
    _ranks("keypoints", str(whole / "out"), str(whole), "--steps", "6")
    a, b = _reports(whole)
    assert a["weights"] == b["weights"] and a["steps"] == b["steps"] == 6
    for epoch in (1, 2):  # five images, two ranks, two pairs a step: 2 steps an epoch
        assert sorted(a["shards"][epoch] + b["shards"][epoch]) == list(range(5))
    assert not (whole / "out" / "rank1").exists()
    assert sorted(p.name for p in (whole / "out" / "rank0").iterdir()) == [
        "last.pt", "log.csv", "loss.png"]  # fmt: skip
    # a crash before step 5: last.pt was saved at step 4 (every 2 steps)
    _ranks("keypoints", str(cut / "out"), str(cut), "--steps", "6", "--stop-at", "5")
    _ranks("keypoints", str(rest / "out"), str(rest), "--steps", "6",
           "--resume", str(cut / "out" / "rank0" / "last.pt"))  # fmt: skip
    for w, r in zip(_reports(whole), _reports(rest), strict=True):
        np.testing.assert_allclose(r["losses"], w["losses"][4:], rtol=1e-6)
        assert r["weights"] == w["weights"]


@pytest.mark.slow
def test_the_command_line_under_torchrun(synth: Path, tmp_path: Path) -> None:
    """`torchrun … -m aeroinspect detect train`: one run folder, one log row an epoch."""
    out = tmp_path / "run"
    proc = subprocess.run(
        [*TORCHRUN, "-m", "aeroinspect", "detect", "train", str(synth), "-o",
         str(out), "--epochs", "2", "--batch", "4", "--imgsz", "160"],
        capture_output=True, text=True, timeout=240,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "data-parallel over 2 processes (gloo)" in proc.stderr
    assert proc.stdout.count("best val mAP@0.5") == 1  # rank 0 alone reports
    assert sorted(p.name for p in out.iterdir()) == ["best.pt", "last.pt", "log.csv", "loss.png"]
    with (out / "log.csv").open() as handle:
        assert [int(float(r["epoch"])) for r in csv.DictReader(handle)] == [0, 1]
