"""Scale (issue 24): the batch engine serially and on Ray, and data-parallel training.

1. The same 8-run VO batch (two real sequences × orb/afe × two seeds) one run after
   another in this process with 1 thread, then as Ray tasks on a local cluster of 2
   single-threaded workers: the wall-time ratio (with and without the cluster's start,
   and the same batch again on the workers, whose imports are done), and whether the
   accuracy columns agree.
2. `aeroinspect detect train` on generated data with 1 process and with 2 (torchrun,
   gloo, 1 thread each, the same batch per process): training images a second, from
   the run's log (epochs after the first, validation on 4 images included).

    python benchmarks/scale.py [--json benchmarks/scale_results.json]
    python benchmarks/scale.py --from benchmarks/scale_results.json   # the README rows
"""

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from aeroinspect.evaluation.batch import TIMING, Job, execute, ray_session, records, run_job

HERE = Path(__file__).resolve().parent
DATA = HERE.parents[1] / "shared" / "data"
SEQUENCES = ("kitti_odom_snippets/KITTI_sequence_1", "tum_rgbd_snippets/fr2_desk_10hz_20f")


def batch(data: Path) -> dict:
    jobs = [Job(str((data / s).resolve()), f, seed, "auto", Path(s).name, None, seed)
            for s in SEQUENCES for f in ("orb", "afe") for seed in (0, 1)]  # fmt: skip
    began = time.perf_counter()
    serial = records(jobs, execute(run_job, jobs, threads=1))
    serial_s = time.perf_counter() - began
    print(f"serial, 1 thread: {serial_s:.1f} s", flush=True)
    began = time.perf_counter()
    with ray_session("local") as ray:
        started_s = time.perf_counter() - began
        workers = int(ray.cluster_resources().get("CPU", 0))
        began_batch = time.perf_counter()
        on_ray = records(jobs, execute(run_job, jobs, ray="local", cpus=1, threads=1))
        batch_s = time.perf_counter() - began_batch
        ray_s = time.perf_counter() - began
        began_warm = time.perf_counter()  # again on the same workers (imports done)
        again = records(jobs, execute(run_job, jobs, ray="local", cpus=1, threads=1))
        warm_s = time.perf_counter() - began_warm
    same = all(
        {k: v for k, v in a.items() if k not in TIMING}
        == {k: v for k, v in b.items() if k not in TIMING}
        for a, b in zip(serial + serial, on_ray + again, strict=True)
    )
    print(f"Ray, {workers} workers: {ray_s:.1f} s ({started_s:.1f} s to start the cluster); "
          f"again on the same workers {warm_s:.1f} s")  # fmt: skip
    return {"runs": len(jobs), "serial_s": serial_s, "ray_s": ray_s, "ray_start_s": started_s,
            "ray_batch_s": batch_s, "ray_warm_s": warm_s, "ray_workers": workers,
            "accuracy_equal": same,
            "failed": sum(r["error"] is not None for r in serial + on_ray + again)}  # fmt: skip


def ddp(processes: int, folder: Path, data_yaml: Path, epochs: int, train_images: int) -> dict:
    out = folder / f"run{processes}"
    command = [sys.executable, "-m", "aeroinspect", "detect", "train", str(data_yaml), "-o",
               str(out), "--epochs", str(epochs), "--batch", "16", "--imgsz", "320",
               "--threads", str(processes)]  # fmt: skip
    if processes > 1:
        command[1:3] = ["-m", "torch.distributed.run", "--standalone", "--nproc-per-node",
                        str(processes), "-m", "aeroinspect"]  # fmt: skip
    env = dict(os.environ, OMP_NUM_THREADS="1")
    began = time.perf_counter()
    subprocess.run(command, check=True, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - began
    with (out / "log.csv").open() as handle:
        seconds = [float(r["seconds"]) for r in csv.DictReader(handle)]
    rate = train_images * (len(seconds) - 1) / (seconds[-1] - seconds[0])
    print(f"detect train, {processes} process(es): {rate:.1f} images/s ({wall:.0f} s)", flush=True)
    return {"processes": processes, "images_per_s": rate, "wall_s": wall, "epochs": len(seconds)}


def rows(result: dict) -> str:
    b = result["batch"]
    one, two = result["ddp"]
    return "\n".join([
        f"| VO batch, {b['runs']} runs: serial (1 thread) / Ray ({b['ray_workers']} workers, "
        f"1 thread each) wall time | {b['serial_s']:.1f} s / {b['ray_s']:.1f} s = "
        f"**{b['serial_s'] / b['ray_s']:.2f}×** with the cluster's {b['ray_start_s']:.1f} s "
        f"start ({b['serial_s'] / b['ray_batch_s']:.2f}× without it; the same batch again on "
        f"the same workers {b['ray_warm_s']:.1f} s, {b['serial_s'] / b['ray_warm_s']:.2f}×); "
        f"accuracy equal: "
        f"{'yes' if b['accuracy_equal'] else 'NO'} | `python benchmarks/scale.py` |",
        f"| AMCD training throughput, 1 / 2 DDP processes (gloo, 1 thread each) | "
        f"{one['images_per_s']:.1f} / {two['images_per_s']:.1f} images/s = "
        f"**{two['images_per_s'] / one['images_per_s']:.2f}×** | `python benchmarks/scale.py` |",
    ])  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--from", dest="source", type=Path, help="print the README rows")
    parser.add_argument("--epochs", type=int, default=4)
    parser.add_argument("--images", type=int, default=128, help="generated training images")
    args = parser.parse_args()
    if args.source is not None:
        print(rows(json.loads(args.source.read_text())))
        return 0
    from aeroinspect.detect.synth import write_synth

    result = {"cpus": os.cpu_count(), "batch": batch(args.data)}
    with tempfile.TemporaryDirectory() as tmp:
        data_yaml = write_synth(Path(tmp) / "synth", {"train": args.images, "val": 4}, 320, 0)
        result["ddp"] = [ddp(p, Path(tmp), data_yaml, args.epochs, args.images) for p in (1, 2)]
    print(rows(result))
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
