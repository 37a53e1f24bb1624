"""The right image extracted in a worker process: the same bytes as in this process, errors
that say what happened, and nothing left behind."""

import os
import signal
from dataclasses import fields
from functools import partial
from pathlib import Path

import numpy as np
import pytest

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.errors import InputError
from aeroinspect.features import FRONTENDS, ORBConfig
from aeroinspect.features.frontend import make_runner
from aeroinspect.features.matching import SmoothedPyramid
from aeroinspect.features.pair import RightImageWorker, RunnerSpec, stereo_octaves


def _runner(frontend: str):
    return make_runner(FRONTENDS[frontend], ORBConfig(), threads=1)


def _worker(frontend: str, size: tuple[int, int], prepare=None) -> RightImageWorker:
    return RightImageWorker(_runner(frontend), RunnerSpec(FRONTENDS[frontend]), size, prepare)


def _here(image: np.ndarray, prepare, frontend: str = "afe", runner=None) -> tuple:
    runner = runner or _runner(frontend)
    enhanced, features, levels = runner.with_levels(prepare(image))
    smoothed = SmoothedPyramid(runner.extractor, enhanced, levels=levels)
    return features, smoothed.prepare(stereo_octaves(features, 1)), levels


@pytest.mark.parametrize("frontend", ["afe", "learned"])
def test_the_worker_gives_this_process_bytes(shared_data: Path, frontend: str) -> None:
    """Three EuRoC right images through one worker (rectified there): every feature array
    (the learned network's float descriptors too), the thresholds, the pyramid and every
    smoothed level equal those made here."""
    seq = open_dataset(shared_data / "euroc_v101_micro")
    rect = seq.rig.rectifier()
    prepare = partial(rect.rectify_one, side=1)
    runner = _runner(frontend)
    worker = RightImageWorker(runner, RunnerSpec(FRONTENDS[frontend]), seq.rig.left.size, prepare)
    try:
        for i in (0, 10, 20):
            right = seq.frame(i).right
            want, want_smooth, want_levels = _here(right, prepare, frontend, runner)
            got, got_smooth = worker.submit(right).result()
            for f in fields(want):
                assert np.array_equal(getattr(got, f.name), getattr(want, f.name)), f.name
            assert len(got) > 300
            assert sorted(got_smooth.done) == sorted(want_smooth.done)
            for k, level in want_smooth.done.items():
                assert np.array_equal(got_smooth[k], level)
            assert all(
                np.array_equal(a, b) for a, b in zip(got_smooth.levels, want_levels, strict=True)
            )
    finally:
        worker.close()


def test_bad_input_and_a_dead_worker_are_clear_errors(shared_data: Path) -> None:
    """A wrong-sized image is refused before it is sent; a worker killed under the caller
    gives an error naming the process and its exit status, not a hang; close() removes the
    shared block, and the worker can be started again."""
    seq = open_dataset(shared_data / "euroc_v101_micro")
    worker = _worker("orb", seq.rig.left.size)
    right = seq.frame(0).right
    with pytest.raises(InputError, match="expected"):
        worker.submit(right[:100])
    worker.submit(right).result()
    name = worker._shm.name
    os.kill(worker._process.pid, signal.SIGKILL)
    worker._process.wait()
    with pytest.raises(RuntimeError, match=r"extraction process stopped .*-9"):
        worker.submit(right).result()
    worker.close()
    assert not Path("/dev/shm", name).exists()
    features, _ = worker.submit(right).result()  # a fresh worker
    assert len(features) > 500
    worker.close()


def test_an_uncollected_result_is_dropped_and_a_worker_error_is_raised_here(
    shared_data: Path,
) -> None:
    """A caller that failed between submit and result (its own image raised) leaves a
    result in the pipe: the next submit drops it and gets its own image's. An exception
    in the worker (here its rectification) is raised in the caller with its message, and
    the worker goes on."""
    seq = open_dataset(shared_data / "euroc_v101_micro")
    size = seq.rig.left.size
    worker = _worker("orb", size)
    try:
        a, b = seq.frame(0).right, seq.frame(30).right
        worker.submit(a)  # never collected
        got, _ = worker.submit(b).result()
        want, _, _ = _here(b, lambda image: image, "orb")
        assert np.array_equal(got.xy, want.xy)
    finally:
        worker.close()
    failing = _worker("orb", size, _refuse_odd_frames)
    try:
        with pytest.raises(RuntimeError, match="right-image extraction failed: ValueError: odd"):
            failing.submit(np.ones_like(a)).result()
        assert len(failing.submit(a & 0xFE).result()[0]) > 100
    finally:
        failing.close()


def _refuse_odd_frames(image: np.ndarray) -> np.ndarray:
    if image[0, 0] % 2:
        raise ValueError("odd frame")
    return image
