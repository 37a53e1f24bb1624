"""A rank of the DDP tests (tests/test_distributed.py), launched by torchrun.

    torchrun --standalone --nproc-per-node 2 tests/ddp_harness.py detect DATA OUT REPORT [opts]
    torchrun --standalone --nproc-per-node 2 tests/ddp_harness.py keypoints OUT REPORT [opts]

Each rank trains into ``OUT/rank<r>`` (so the test sees whether a rank other than 0
wrote anything) and writes what the test checks into ``REPORT/rank<r>.json``: its
weights' digest, the epochs it ran, every step's loss, and the sample indices of the
shards it trained on. ``--stop-at N`` ends the run (every rank, before its N-th step's
loss) as a crash would; ``--resume``: go on from rank 0's ``last.pt``; ``--slow``: rank 1
sleeps a little before each step (its clock runs ahead of rank 0's).
"""

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from aeroinspect import distributed


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("task", choices=("detect", "keypoints"))
    parser.add_argument("paths", nargs="+", type=Path)
    parser.add_argument("--epochs", type=int, default=1)
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--budget", type=float)
    parser.add_argument("--stop-at", type=int)
    parser.add_argument("--resume", type=Path)
    parser.add_argument("--slow", action="store_true")
    args = parser.parse_args()
    with distributed.session() as ctx:
        losses: list[float] = []
        shards: list[list[int]] = []
        original_shard = distributed.shard

        def recording_shard(n, c, batch, seed, epoch):
            batches = original_shard(n, c, batch, seed, epoch)
            shards.append(sorted(int(i) for b in batches for i in b))
            return batches

        distributed.shard = recording_shard

        def record(value: float) -> None:
            if args.stop_at is not None and len(losses) + 1 == args.stop_at:
                sys.exit(0)  # every rank at the same step: nothing waits for it
            if args.slow and ctx.rank == 1:
                time.sleep(0.05)
            losses.append(value)

        if args.task == "detect":
            summary = _detect(args, ctx, record)
        else:
            summary = _keypoints(args, ctx, record)
        report = args.paths[-1]
        report.mkdir(parents=True, exist_ok=True)
        payload = {"rank": ctx.rank, "world": ctx.world, "losses": losses,
                   "shards": shards, **summary}  # fmt: skip
        (report / f"rank{ctx.rank}.json").write_text(json.dumps(payload))


def _detect(args, ctx, record) -> dict:
    from dataclasses import replace

    import aeroinspect.detect.train as training
    from aeroinspect.detect.data import Augment, load_dataset

    data, out = args.paths[0], args.paths[1]
    loss_fn = training.amcd_loss

    def recorded_loss(*a, **k):
        loss, parts = loss_fn(*a, **k)
        record(float(loss.detach()))
        return loss, parts

    training.amcd_loss = recorded_loss
    cfg = training.TrainConfig(epochs=args.epochs, batch=4, input_size=160, threads=2,
                               augment=replace(Augment(), mosaic=0.5),
                               time_budget_s=args.budget, close_mosaic=1)  # fmt: skip
    summary = training.train(load_dataset(data), out / f"rank{ctx.rank}", cfg, args.resume)
    return {"epochs": summary["epochs"], "weights": summary["weights"],
            "steps_per_epoch": summary["steps_per_epoch"]}  # fmt: skip


def _keypoints(args, ctx, record) -> dict:
    import torch

    import aeroinspect.features.learned.train as training
    from aeroinspect.datasets.synthetic import inspection_scene

    out = args.paths[0]
    torch.set_num_threads(1)
    images = [inspection_scene(96, 128, seed=s) for s in range(5)]
    fast = cv2.FastFeatureDetector_create(40)
    labels = [np.array([k.pt for k in fast.detect(im)][:60], np.float32) for im in images]
    loss_fn = training.detector_loss
    calls = [0]

    def recorded_loss(*a, **k):  # twice a step (images a and b): record the pair's sum
        value = loss_fn(*a, **k)
        calls[0] += 1
        if calls[0] % 2 == 0:
            record(float(value.detach()) + recorded_loss.first)
        else:
            recorded_loss.first = float(value.detach())
        return value

    training.detector_loss = recorded_loss
    config = training.TrainConfig(steps=args.steps, batch=2, crop=(64, 96), log_every=1,
                                  save_every=2, darkest=1.0, seconds=args.budget)  # fmt: skip
    digests = []
    digest = distributed.digest

    def recorded_digest(model):  # the ranks compare their weights at every save
        digests.append(digest(model))
        return digests[-1]

    distributed.digest = recorded_digest
    rows = training.train(images, labels, out / f"rank{ctx.rank}", config, resume=args.resume)
    return {"steps": rows[-1]["step"], "weights": digests[-1]}


if __name__ == "__main__":
    main()
