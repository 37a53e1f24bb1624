"""Relocalisation in a saved map (issue 23): a glide through the simulated vessel is
mapped and saved; then short glides start from poses drawn from a seed, each at least
``--offset`` m off the mapped path, and each localises in the saved map
(``VisualOdometry.load_map``). A start counts as localised when its first tracked pose,
within ``--frames`` frames of its first frame, lies within 5 cm and 2° of the truth (the
truth taken into the map's frame through the first flight's first camera pose): a first
pose further off counts as a wrong pose, even where tracking then settles nearer.

With ``--mapping mission`` the map is of the whole default inspection mission
(``sim record --lockstep``: a closed-loop flight on the VO, the same every run), and each
start looks the way the nearest mapped frame looked, ±20°.

With ``--imu`` each frame carries gravity as an ideal IMU gives it (from the true
attitude) and the map its up direction, so that relocalisation refuses poses whose gravity
is not the IMU's (``TrackerConfig.reloc_gravity_deg``).

``--plates tiled`` flies the vessel of identical plates (``VesselConfig.plates``; the
default until session 43), which repeats itself every 3.3 m along the shell and from plate
to plate, where a start can look exactly like a place 3.3 m away; the default ``unique``
vessel has no two places alike.

    python benchmarks/relocalise.py [--starts 5 --seeds 0 1 2 --frontend afe --imu --json out.json]
    python benchmarks/relocalise.py --from A.json B.json      # the README row of saved runs
"""

import argparse
import json
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.sim.glide import Glide, render_glide
from aeroinspect.sim.world import PLATES, VesselConfig
from aeroinspect.slam.system import VisualOdometry, _track
from aeroinspect.slam.tracking import State, TrackerConfig

MAPPING = Glide(start=(1.0, 0.0, 0.0), heading=0.0, velocity=(0.3, 0.0, 0.0), yaw_rate=0.0,
                frames=80)  # fmt: skip


def _distance_to_path(p: np.ndarray, path: np.ndarray) -> float:
    return float(np.min(np.linalg.norm(path - p, axis=1)))


def starts(rng: np.random.Generator, path: np.ndarray, n: int, offset: float) -> list[Glide]:
    """``n`` glides of a few frames, each starting ``offset`` to 2 × ``offset`` m off the
    mapped ``path`` (camera centres), heading within ±20° of the mapping glide's, drifting
    slowly."""
    out = []
    while len(out) < n:
        base = path[rng.integers(0, len(path))]
        direction = rng.normal(size=3)
        direction[0] *= 0.5  # mostly sideways and up or down: the vessel is a tube along x
        p = base + direction / np.linalg.norm(direction) * rng.uniform(offset, 2 * offset)
        if _distance_to_path(p, path) < offset or np.hypot(p[1], p[2]) > 0.8:
            continue
        v = rng.normal(0, 0.05, 3)
        out.append(Glide(start=tuple(map(float, p)), heading=float(rng.uniform(-20, 20)),
                         velocity=tuple(map(float, v)), yaw_rate=float(rng.uniform(-3, 3)),
                         frames=0))  # fmt: skip
    return out


def _heading(mapped: np.ndarray, start) -> float:
    """The yaw (deg) of the mapped camera (``mapped``: their poses, K × 4 × 4) nearest
    ``start``: where its optical axis points."""
    near = int(np.argmin(np.linalg.norm(mapped[:, :3, 3] - np.asarray(start), axis=1)))
    axis = mapped[near][:3, 2]
    return float(np.degrees(np.arctan2(axis[1], axis[0])))


def pose_error(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    dt = float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3]))
    dR = T_est[:3, :3].T @ T_true[:3, :3]
    return dt, float(np.degrees(Rotation.from_matrix(dR).magnitude()))


def _seeds(result: dict) -> list[int]:
    return result.get("seeds", [result["seed"]])


def readme_row(results: list[dict]) -> str:
    """The README row of saved runs (one per front end): per seed, the starts localised."""
    first = results[0]
    parts, wrong = [], []
    for r in results:
        imu = " with an IMU's gravity" if r.get("imu") else ""
        counts = []
        for seed in _seeds(r):
            rows = [s for s in r["starts"] if s.get("seed", seed) == seed]
            counts.append(f"{sum(s['ok'] for s in rows)}/{len(rows)}")
        parts.append(f"`{r['frontend']}`{imu} {', '.join(counts)}")
        bad = [s for s in r["starts"] if s["error_m"] is not None and not s["ok"]]
        if bad:
            wrong.append(f"`{r['frontend']}`{imu} gave {len(bad)} wrong pose(s), " + ", ".join(
                f"{100 * s['error_m']:.1f} cm / {s['error_deg']:.2f}°" for s in bad))  # fmt: skip
    note = f" ({'; '.join(wrong)})" if wrong else ", no wrong pose"
    where = ("the default inspection mission (`--mapping mission`)"
             if first.get("mapping") == "mission" else "a vessel glide")  # fmt: skip
    tiled = first.get("plates", "tiled") == "tiled"  # runs before the key was written: tiled
    if tiled:
        where += ", in the vessel of identical plates (`--plates tiled`)"
    seeds = _seeds(first)
    n = len(first["starts"]) // len(seeds)
    label = f"seed {seeds[0]}" if len(seeds) == 1 else "seeds " + ", ".join(map(str, seeds))
    return (f"| relocalisation in a saved map of {where}: {n} starts "
            f"{first['offset_m']:g}–{2 * first['offset_m']:g} m off the mapped path ({label}"
            f"), localised within 5 cm and 2° in {first['frames']} frames "
            f"(gate ≥ 4/5) | {' / '.join(parts)}{note} | `python benchmarks/relocalise.py "
            f"--frontend F{' --mapping mission' if first.get('mapping') == 'mission' else ''}"
            f" [--imu]{'' if len(seeds) == 1 else ' --seeds ' + ' '.join(map(str, seeds))}"
            f"{' --plates tiled' if tiled else ''}"
            "` |")  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--from", dest="sources", type=Path, nargs="+",
                        help="print the README row of saved --json runs")  # fmt: skip
    parser.add_argument("--starts", type=int, default=5)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0],
                        help="draw --starts starts from each")  # fmt: skip
    parser.add_argument("--offset", type=float, default=0.5)
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--frontend", default="afe")
    parser.add_argument("--imu", action="store_true", help="gravity from the true attitude")
    parser.add_argument("--mapping", choices=("glide", "mission"), default="glide")
    parser.add_argument("--plates", choices=PLATES, default=PLATES[0],
                        help="the vessel's steel texture (VesselConfig.plates)")  # fmt: skip
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    if args.sources:
        print(readme_row([json.loads(p.read_text()) for p in args.sources]))
        return 0
    vessel = VesselConfig(plates=args.plates)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        if args.mapping == "mission":
            subprocess.run([sys.executable, "-m", "aeroinspect", "sim", "record", "-o",
                            str(root / "map"), "--lockstep", "--plates", args.plates], check=True,
                           stdout=subprocess.DEVNULL)  # fmt: skip
        else:
            render_glide(root / "map", MAPPING, vessel)
        first = open_dataset(root / "map")
        config = TrackerConfig(mapping="inline")
        truth = first.groundtruth
        mapped_poses = truth.matrices()
        T0 = mapped_poses[0]  # the map's frame: the first camera pose
        up = tuple(T0[:3, :3].T @ [0.0, 0.0, 1.0]) if args.imu else None  # in the map's frame
        with VisualOdometry(first.rig, args.frontend, config, where="map glide") as vo:
            mapped = _track(first, vo, None)
            vo.save_map(root / "vessel.aimap", up=up)
        path = truth.positions
        print(f"mapping {args.mapping}: {len(mapped.trajectory)}/{len(first)} frames tracked, "
              f"{len(vo.tracker.map.keyframes)} keyframes", flush=True)  # fmt: skip
        drawn = [(seed, k, glide) for seed in args.seeds
                 for k, glide in enumerate(starts(np.random.default_rng(seed), path,
                                                  args.starts, args.offset))]  # fmt: skip
        for seed, k, glide in drawn:
            if args.mapping == "mission":  # the drawn heading about the nearest mapped view's
                glide = replace(glide, heading=glide.heading + _heading(mapped_poses, glide.start))
            folder = root / f"seed{seed}_start{k}"
            render_glide(folder, replace(glide, frames=args.frames), vessel)
            seq = open_dataset(folder)
            truth_map = np.linalg.inv(T0) @ seq.groundtruth.matrices()
            row = {"seed": seed, "start": glide.start, "heading": glide.heading,
                   "off_path_m": _distance_to_path(np.asarray(glide.start), path),
                   "localised_at": None, "error_m": None, "error_deg": None}  # fmt: skip
            with VisualOdometry(seq.rig, args.frontend, config, where=str(folder)) as second:
                second.load_map(root / "vessel.aimap")
                for i, frame in enumerate(seq):
                    if args.imu:  # where gravity points in the camera, as an IMU says
                        frame = replace(frame, down=truth_map[i][:3, :3].T @ -np.asarray(up))
                    step = second.process(frame)
                    if step.state is State.TRACKING and step.T_wc is not None:
                        dt, dr = pose_error(step.T_wc, truth_map[i])
                        row.update(localised_at=i, error_m=dt, error_deg=dr)
                        break
            row["ok"] = row["error_m"] is not None and row["error_m"] <= 0.05 and \
                row["error_deg"] <= 2.0  # fmt: skip
            rows.append(row)
            where = "not localised" if row["localised_at"] is None else (
                f"localised at frame {row['localised_at']}, {100 * row['error_m']:.1f} cm, "
                f"{row['error_deg']:.2f}°")  # fmt: skip
            print(f"seed {seed} start {k}: {row['off_path_m']:.2f} m off the path, heading "
                  f"{glide.heading:+.0f}°: {where}", flush=True)  # fmt: skip
    good = sum(r["ok"] for r in rows)
    for seed in args.seeds:
        mine = [r for r in rows if r["seed"] == seed]
        print(f"seed {seed}: localised within 5 cm and 2° in {args.frames} frames: "
              f"{sum(r['ok'] for r in mine)}/{len(mine)} "
              f"(gate ≥ {int(np.ceil(0.8 * len(mine)))})")  # fmt: skip
    if args.json is not None:
        result = {"seed": args.seeds[0], "seeds": args.seeds, "offset_m": args.offset,
                  "frames": args.frames,
                  "frontend": args.frontend, "imu": args.imu, "mapping": args.mapping,
                  "plates": args.plates,
                  "localised": good,
                  "starts": rows}  # fmt: skip
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
