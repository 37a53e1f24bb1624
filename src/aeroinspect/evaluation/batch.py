"""Batch evaluation: many independent runs, one after another or as tasks on a Ray cluster.

:func:`execute` is the engine. It calls a module-level function on each of a list of
items — serially by default, or with ``ray`` (``"local"``: a cluster of this machine
started for the batch; else the address of a running one, ``HOST:PORT``) as one Ray task
each, with its own CPU request and the worker's threads pinned to it — and returns one
:class:`Outcome` per item, in the items' order. A run that raises, and a task that Ray
loses (its worker died), come back as an outcome with an ``error``: a failed row, never a
missing one. Ray's usage statistics are off.

On top of it, the VO batch: :class:`Job` is one tracking run (a dataset, a front end, a
seed, a mode), :func:`load_jobs` reads them from a YAML file (sequences × front ends ×
seeds × modes) and :func:`run_job` runs one and gives the record the result tables read
(:mod:`aeroinspect.evaluation.table`). ``aeroinspect eval batch``, ``aeroinspect slam
ablation`` and ``benchmarks/accuracy.py`` run on it.

On a cluster every node needs aeroinspect installed and the datasets at the same paths
(a shared file system), as with any Ray job that reads files.
"""

import contextlib
import os
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aeroinspect.config import load_yaml
from aeroinspect.errors import ConfigError, InputError

MODES = ("auto", "stereo", "mono")


@dataclass(frozen=True)
class Outcome:
    """One item's result (``value``), or why there is none (``error``, one line), and the
    seconds the run took where it ran."""

    value: Any = None
    error: str | None = None
    seconds: float = 0.0


def pin_threads(threads: int) -> None:
    """Hold this process's numeric libraries to ``threads`` threads (a task that asked for
    one CPU must not spread over the node's cores): OpenCV, PyTorch, numba, and the BLAS
    and OpenMP pools (threadpoolctl)."""
    import cv2
    import torch
    from threadpoolctl import threadpool_limits

    cv2.setNumThreads(threads)
    torch.set_num_threads(threads)
    threadpool_limits(threads)
    with contextlib.suppress(ImportError, ValueError):
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))


def guarded(fn: Callable[[Any], Any], item: Any, threads: int) -> Outcome:
    """``fn(item)`` with the threads pinned (not timed); an exception becomes the
    outcome's error."""
    began = time.perf_counter()
    try:
        pin_threads(threads)
        began = time.perf_counter()  # the run's seconds, without the imports above
        value = fn(item)
    except Exception as exc:  # a failed row, with the reason, instead of a lost batch
        last = traceback.extract_tb(exc.__traceback__)[-1]
        where = f" ({Path(last.filename).name}:{last.lineno})"
        message = str(exc).splitlines()[0] if str(exc) else ""
        error = f"{type(exc).__name__}: {message}{where}"
        return Outcome(error=error, seconds=time.perf_counter() - began)
    return Outcome(value=value, seconds=time.perf_counter() - began)


@contextlib.contextmanager
def ray_session(address: str) -> Iterator[Any]:
    """The ``ray`` module, connected to ``address`` (``"local"``: a cluster of this machine,
    shut down at the end); a session already open is used as it is."""
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    try:
        import ray
    except ImportError:
        raise ConfigError("--ray needs Ray: pip install -e '.[scale]' (ray[default])") from None
    if ray.is_initialized():
        yield ray
        return
    kwargs = {"log_to_driver": False, "logging_level": "warning"}
    if address == "local":
        ray.init(address="local", include_dashboard=False, **kwargs)
    else:
        try:
            ray.init(address=address, **kwargs)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise InputError(f"--ray {address}: no Ray cluster there ({reason})") from None
    try:
        yield ray
    finally:
        ray.shutdown()


def execute(
    fn: Callable[[Any], Any],
    items: list[Any],
    ray: str | None = None,
    cpus: float = 1.0,
    threads: int | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    describe: Callable[[Any], str] = str,
    retries: int = 1,
) -> list[Outcome]:
    """``fn`` (a module-level function, so that Ray workers can import it) on each item.

    ``ray``: None runs here, one item after another, with ``threads`` threads (default:
    this machine's cores); else each item is a task asking for ``cpus`` CPUs whose
    worker runs ``threads`` threads (default: ``cpus``, at least 1). ``retries``: how
    often Ray reruns a task whose worker died (a run that raises is not rerun).
    ``progress(done, total, description)`` after each item."""
    total = len(items)
    if ray is None:
        n = threads or os.cpu_count() or 1
        outcomes = []
        for i, item in enumerate(items):
            outcomes.append(guarded(fn, item, n))
            if progress is not None:
                progress(i + 1, total, describe(item))
        return outcomes
    if cpus <= 0:
        raise ConfigError(f"a task must ask for some CPU, got {cpus}")
    n = threads or max(1, int(cpus))
    with ray_session(ray) as rt:
        # the threads are pinned in the task (pin_threads), so the workers Ray starts with
        # the cluster serve it; no runtime environment of its own, which would start new ones
        task = rt.remote(num_cpus=cpus, max_retries=retries)(guarded)
        refs = [task.remote(fn, item, n) for item in items]
        index = {ref: i for i, ref in enumerate(refs)}
        outcomes: list[Outcome | None] = [None] * total
        pending, done = list(refs), 0
        while pending:
            ready, pending = rt.wait(pending, num_returns=1)
            for ref in ready:
                i = index[ref]
                try:
                    outcomes[i] = rt.get(ref)
                except rt.exceptions.RayError as exc:  # the worker, not the run, failed
                    reason = str(exc).strip().splitlines()[-1][:300] if str(exc) else ""
                    outcomes[i] = Outcome(error=f"{type(exc).__name__}: {reason}")
                done += 1
                if progress is not None:
                    progress(done, total, describe(items[i]))
    return [o if o is not None else Outcome(error="no result") for o in outcomes]


@dataclass(frozen=True)
class Job:
    """One VO run: ``dataset`` (a folder :func:`~aeroinspect.datasets.detect.open_dataset`
    reads), ``frontend``, ``seed`` (OpenCV's RANSAC), ``mode`` (stereo, mono, or auto:
    stereo when the data has a right camera), ``label`` (the table's sequence column)."""

    dataset: str
    frontend: str
    seed: int = 0
    mode: str = "auto"
    label: str = ""
    keypoint_model: str | None = None
    run: int = 0  # its index among the runs of one sequence, front end and mode

    def describe(self) -> str:
        return f"{self.label or Path(self.dataset).name} {self.frontend} seed {self.seed}"


def run_job(job: Job) -> dict:
    """Track ``job``'s dataset; the record: sequence, method, mode, seed, RMS ATE (SE(3)
    aligned for stereo, Sim(3) for monocular; None when tracking was lost), frames,
    tracked, lost_at, fps."""
    from aeroinspect.datasets.detect import open_dataset
    from aeroinspect.evaluation.trajectory import Alignment, ape
    from aeroinspect.slam.system import run_mono, run_stereo

    sequence = open_dataset(Path(job.dataset))
    if sequence.groundtruth is None:
        raise InputError(f"{job.dataset}: no ground truth to score the run against")
    monocular = not sequence.rig.stereo if job.mode == "auto" else job.mode == "mono"
    if not monocular and not sequence.rig.stereo:
        raise InputError(f"{job.dataset}: no right camera for a stereo run")
    run = run_mono if monocular else run_stereo
    model = None if job.keypoint_model is None else Path(job.keypoint_model)
    result = run(sequence, job.frontend, seed=job.seed, keypoint_model=model)
    rmse = None
    if result.lost_at is None and len(result.trajectory) >= 3:
        alignment = Alignment.SIM3 if monocular else Alignment.SE3
        err, *_ = ape(sequence.groundtruth, result.trajectory, alignment, max_diff=0.02)
        rmse = float(err.rmse)
    return {
        "rmse": rmse,
        "tracked": len(result.trajectory),
        "frames": len(sequence),
        "lost_at": result.lost_at,
        "mode": "mono" if monocular else "stereo",
        "fps": round(len(result.stats) / max(result.seconds, 1e-9), 2),
    }


TIMING = ("seconds", "fps")  # the columns that differ from run to run; the rest must not


def records(jobs: list[Job], outcomes: list[Outcome]) -> list[dict]:
    """One record per job (failed ones with ``error`` and rmse None), for the tables."""
    out = []
    for job, outcome in zip(jobs, outcomes, strict=True):
        record = {"sequence": job.label or Path(job.dataset).name, "method": job.frontend,
                  "run": job.run, "seed": job.seed, "dataset": job.dataset}  # fmt: skip
        if outcome.error is None:
            record |= outcome.value
        else:
            record |= {"rmse": None, "tracked": 0, "frames": None, "lost_at": None,
                       "mode": job.mode, "fps": None}  # fmt: skip
        record["seconds"] = round(outcome.seconds, 2)
        record["error"] = outcome.error
        out.append(record)
    return out


def load_jobs(path: Path) -> list[Job]:
    """The runs a jobs file asks for::

        sequences:            # dataset folders (relative to this file), or {path, label}
          - ../data/kitti_odom_snippets/KITTI_sequence_1
          - {path: ../data/euroc_v101_micro, label: euroc}
        frontends: [orb, afe]
        seeds: [0, 1, 2]      # or runs: 3 (seeds 0, 1, 2; seed: the first)
        modes: [stereo, mono] # default: [auto], stereo when the data has it
        keypoint_model: net.pt  # the learned front ends' network (default: the shipped)

    A label gets ``/mode`` when more than one mode is asked for."""
    from aeroinspect.features import FRONTENDS

    data = load_yaml(path)
    known = {"sequences", "frontends", "seeds", "runs", "seed", "modes", "keypoint_model"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise InputError(f"{path}: unknown key(s) {', '.join(unknown)}")

    def listed(key: str, default: list | None = None) -> list:
        value = data.get(key, default)
        if not isinstance(value, list) or not value:
            raise InputError(f"{path}: {key} must be a non-empty list")
        return value

    sequences = []
    for entry in listed("sequences"):
        if isinstance(entry, dict) and "path" in entry:
            folder, label = str(entry["path"]), entry.get("label")
        elif isinstance(entry, str):
            folder, label = entry, None
        else:
            raise InputError(f"{path}: a sequence is a folder or {{path, label}}, got {entry!r}")
        folder_path = Path(folder) if Path(folder).is_absolute() else path.parent / folder
        if not folder_path.is_dir():
            raise InputError(f"{path}: sequence {folder}: no such folder")
        sequences.append((str(folder_path.resolve()), str(label or folder_path.name)))
    frontends = [str(f) for f in listed("frontends")]
    bad = [f for f in frontends if f not in FRONTENDS]
    if bad:
        raise InputError(
            f"{path}: unknown front end(s) {', '.join(bad)}; choose from {', '.join(FRONTENDS)}"
        )
    if "seeds" in data:
        seeds = listed("seeds")
    else:
        runs, first = data.get("runs", 1), data.get("seed", 0)
        if not isinstance(runs, int) or runs < 1 or not isinstance(first, int):
            raise InputError(f"{path}: runs must be a whole number ≥ 1 and seed a whole number")
        seeds = list(range(first, first + runs))
    if not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        raise InputError(f"{path}: seeds must be whole numbers, got {seeds}")
    modes = [str(m) for m in listed("modes", ["auto"])]
    if any(m not in MODES for m in modes):
        raise InputError(f"{path}: modes are {', '.join(MODES)}, got {modes}")
    model = data.get("keypoint_model")
    if model is not None:
        model_path = Path(str(model))
        model = str(model_path if model_path.is_absolute() else (path.parent / model_path))
    return [
        Job(
            folder,
            f,
            seed,
            mode,
            label if len(modes) == 1 else f"{label}/{mode}",
            model if FRONTENDS[f].detector == "learned" else None,
            i,
        )
        for folder, label in sequences
        for mode in modes
        for f in frontends
        for i, seed in enumerate(seeds)
    ]
