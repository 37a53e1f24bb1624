"""Data-parallel training over processes: PyTorch's DistributedDataParallel, launched by
``torchrun`` (one process per core or GPU, on one machine or many).

A trainer asks :func:`current` for its place in the group (a single process is rank 0 of
a world of 1, and every helper here is then a no-op), wraps its network with :func:`wrap`,
takes each epoch's batches from :func:`shard` and agrees with the other ranks through
:func:`agree_max` and :func:`gather`. Only rank 0 writes files. The command line opens the
group with :func:`session`, from the variables torchrun sets (``RANK``, ``WORLD_SIZE``,
``LOCAL_RANK``, ``LOCAL_WORLD_SIZE``, ``MASTER_ADDR``, ``MASTER_PORT``), over gloo: the
trainers run on CPUs (GPU training, with NCCL and SyncBatchNorm, is not built yet).
"""

import contextlib
import hashlib
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import timedelta

import numpy as np
import torch
import torch.distributed as dist

from aeroinspect.errors import ConfigError


@dataclass(frozen=True)
class Context:
    """This process's place: ``rank`` of ``world``, ``local_rank`` of the ``local_world``
    processes on this machine."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0
    local_world: int = 1
    backend: str | None = None

    @property
    def main(self) -> bool:
        """Rank 0: the one that validates, logs and writes checkpoints."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world > 1

    def threads(self, requested: int) -> int:
        """The threads each process uses: ``requested`` shared by the processes on this
        machine (at least one each), so that N ranks on N cores do not oversubscribe."""
        return max(1, requested // self.local_world)


def _grouped() -> bool:
    """Whether this process is in a process group (else every helper is a no-op)."""
    return dist.is_available() and dist.is_initialized()


def current() -> Context:
    """The context of the process group this process is in (a world of 1 when none)."""
    if not _grouped():
        return Context()
    world = dist.get_world_size()
    return Context(
        rank=dist.get_rank(),
        world=world,
        local_rank=int(os.environ.get("LOCAL_RANK", "0")),
        local_world=int(os.environ.get("LOCAL_WORLD_SIZE", str(world))),
        backend=str(dist.get_backend()),
    )


@contextlib.contextmanager
def session(timeout_s: float = 1800.0) -> Iterator[Context]:
    """Join the group torchrun started (``WORLD_SIZE`` > 1), leave it at the end; without
    torchrun, a world of 1. ``timeout_s``: how long a rank waits for the others at a
    collective before it fails (rank 0 validating an epoch is the longest wait)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1 or _grouped():
        yield current()
        return
    missing = [k for k in ("RANK", "MASTER_ADDR", "MASTER_PORT") if k not in os.environ]
    if missing:
        raise ConfigError(
            f"WORLD_SIZE is {world} but {', '.join(missing)} not set: launch with torchrun"
        )
    dist.init_process_group("gloo", timeout=timedelta(seconds=timeout_s))
    try:
        yield current()
    finally:
        dist.destroy_process_group()


def wrap(model: torch.nn.Module, ctx: Context) -> torch.nn.Module:
    """The network to train: ``model`` itself in a single process, else wrapped in
    DistributedDataParallel (gradients averaged over the ranks in backward, batch-norm
    buffers broadcast from rank 0 at each forward). Each rank normalises its own batch:
    PyTorch's SyncBatchNorm runs on GPUs only, and YOLOv5 and YOLOv8 train on CPUs
    without it too. The parameters stay shared with ``model``."""
    if not ctx.distributed:
        return model
    return torch.nn.parallel.DistributedDataParallel(model)


def shard(n: int, ctx: Context, batch: int, seed: int, epoch: int) -> list[np.ndarray]:
    """Epoch ``epoch``'s batches of this rank, as arrays of indices into ``n`` samples.

    The ranks shuffle alike (the permutation is drawn from ``(seed, epoch)``, as
    DistributedSampler draws it from ``seed + epoch``), and rank r takes every world-th
    sample from the r-th on, so that the ranks together see each sample exactly once an
    epoch (DistributedSampler pads with repeats instead). Every rank makes the same
    number of batches, ``⌈⌊n / world⌋ / batch⌉``, so that no rank waits at a gradient
    reduction the others never reach; their sizes are within one of each other and at most
    ``batch`` (``batch + 1`` on the ranks holding one of the ``n mod world`` extra samples)."""
    if n < ctx.world:
        raise ConfigError(f"{n} training samples cannot be shared by {ctx.world} processes")
    if batch < 1:
        raise ConfigError(f"batch must be at least 1, got {batch}")
    order = np.random.default_rng((seed, epoch)).permutation(n)
    mine = order[ctx.rank :: ctx.world]
    steps = math.ceil((n // ctx.world) / batch)
    return np.array_split(mine, steps)


def agree_max(value: float) -> float:
    """The largest ``value`` of all ranks, on every rank (a clock or a stop flag that all
    ranks then act on alike)."""
    if not _grouped():
        return float(value)
    t = torch.tensor([float(value)], dtype=torch.float64)
    dist.all_reduce(t, op=dist.ReduceOp.MAX)
    return float(t.item())


def mean_over_ranks(values: list[float]) -> list[float]:
    """Each of ``values`` averaged over the ranks (the epoch's losses rank 0 logs)."""
    if not _grouped():
        return [float(v) for v in values]
    t = torch.tensor([float(v) for v in values], dtype=torch.float64)
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return (t / dist.get_world_size()).tolist()


def gather(obj: object) -> list[object]:
    """Every rank's ``obj`` (picklable), in rank order, on every rank."""
    if not _grouped():
        return [obj]
    out: list[object] = [None] * dist.get_world_size()
    dist.all_gather_object(out, obj)
    return out


def digest(model: torch.nn.Module) -> str:
    """A short hash of a network's parameters (equal across ranks after each step: DDP
    averages the gradients, and every rank applies the same update). Batch-norm buffers
    are left out: each rank's last forward updated them from its own batch, and DDP
    broadcasts rank 0's at the next forward."""
    h = hashlib.sha256()
    for key, value in model.named_parameters():
        h.update(key.encode())
        h.update(value.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def check_in_step(model: torch.nn.Module) -> None:
    """Raise when the ranks' weights differ (called once an epoch; cheap, and a silent
    divergence would train N different networks while logging one)."""
    digests = gather(digest(model))
    if len(set(digests)) > 1:
        raise RuntimeError(f"the ranks' weights diverged: {digests}")


def random_state(rng: np.random.Generator) -> dict:
    """A numpy generator's state as plain numbers (its 128-bit words as text), which a
    weights-only checkpoint can hold; :func:`set_random_state` puts it back."""
    state = rng.bit_generator.state
    return {"bit_generator": state["bit_generator"],
            "state": {k: str(v) for k, v in state["state"].items()},
            "has_uint32": state["has_uint32"], "uinteger": state["uinteger"]}  # fmt: skip


def set_random_state(rng: np.random.Generator, saved: dict) -> None:
    state = dict(saved)
    state["state"] = {k: int(v) for k, v in saved["state"].items()}
    rng.bit_generator.state = state
