"""Loop closure (issue 23): the loop mission — laps of a rectangle in the simulated
vessel, 40 m, back to the start each lap — tracked with and without loop closure (stereo,
same frames, same seed), and the rendered room and KITTI_sequence_1, whose paths never
come back, tracked with it.

For each run: RMS ATE (SE3-aligned) of the trajectory as tracked and of the final map's
(each frame on its keyframe, as ORB-SLAM saves it: ``RunResult.corrected``); the loops
closed, each called true when the relative pose it measured between its two keyframes is
within 5 cm and 2° of the truth;
frames per second. The gate: the final map's ATE with closure ≤ 0.6 × without, and no
closure on the room or KITTI.

With ``--mono`` the left camera alone, closed in Sim(3): the ATE is Sim(3)-aligned, and a
loop is called true when its two places are within 0.5 m and its rotation within 2° of
the truth (its translation is in the drifted map's units, which the truth has not).

    python benchmarks/loop_closure.py [--laps 4 --noise 2 --mono --json out.json]
    python benchmarks/loop_closure.py --from out.json        # the README rows
"""

import argparse
import json
import sys
import tempfile
from dataclasses import asdict
from pathlib import Path

import numpy as np

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.datasets.room import photo_room
from aeroinspect.evaluation.trajectory import Alignment, ape
from aeroinspect.sim.glide import loop_route, render_route
from aeroinspect.sim.render import ImageEffects
from aeroinspect.sim.world import PLATES, VesselConfig
from aeroinspect.slam.loop import scale_of
from aeroinspect.slam.system import run_mono, run_stereo
from aeroinspect.slam.tracking import TrackerConfig

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def _ate(sequence, trajectory, mono: bool = False) -> float | None:
    if trajectory is None or len(trajectory) < 3:
        return None
    alignment = Alignment.SIM3 if mono else Alignment.SE3
    err, *_ = ape(sequence.groundtruth, trajectory, alignment, max_diff=0.02)
    return float(err.rmse)


def _truth(sequence, frame_times: dict[int, float], frame: int) -> np.ndarray:
    """The true camera pose (4×4) at a frame."""
    gt = sequence.groundtruth
    return gt.matrices()[int(np.argmin(np.abs(gt.timestamps - frame_times[frame])))]


def run(sequence, frontend: str, loop_closure: bool, seed: int, mono: bool = False) -> dict:
    runner = run_mono if mono else run_stereo
    result = runner(sequence, frontend, TrackerConfig(loop_closure=loop_closure), seed=seed,
                    warm_up=True)  # fmt: skip
    times = {f["frame"]: f["timestamp"] for f in result.stats}
    loops = []
    for c in result.closures:
        row = asdict(c)
        a, b = _truth(sequence, times, c.keyframe_frame), _truth(sequence, times, c.candidate_frame)
        row["places_apart_m"] = float(np.linalg.norm(a[:3, 3] - b[:3, 3]))
        edge = np.asarray(c.edge)
        if mono:  # a similarity: its rotation without the scale
            edge = edge.copy()
            edge[:3, :3] /= scale_of(edge)
        error = np.linalg.inv(np.linalg.inv(a) @ b) @ edge
        row["edge_error_m"] = float(np.linalg.norm(error[:3, 3]))
        row["edge_error_deg"] = float(
            np.degrees(np.arccos(np.clip((np.trace(error[:3, :3]) - 1) / 2, -1, 1)))
        )
        if mono:  # the edge's translation is in map units
            row["true"] = row["places_apart_m"] <= 0.5 and row["edge_error_deg"] <= 2.0
        else:
            row["true"] = row["edge_error_m"] <= 0.05 and row["edge_error_deg"] <= 2.0
        loops.append(row)
    return {
        "loop_closure": loop_closure,
        "frames": result.frames,
        "tracked": len(result.trajectory),
        "lost_at": result.lost_at,
        "ate_tracked_m": _ate(sequence, result.trajectory, mono),
        "ate_final_m": _ate(sequence, result.corrected, mono),
        "loops": loops,
        "fps": result.frames / max(result.seconds, 1e-9),
    }


def _describe(name: str, r: dict) -> str:
    true = sum(lp["true"] for lp in r["loops"])
    return (f"{name}: {r['tracked']}/{r['frames']} tracked, ATE as tracked "
            f"{100 * r['ate_tracked_m']:.2f} cm, final map {100 * r['ate_final_m']:.2f} cm, "
            f"{len(r['loops'])} loop(s) ({true} true), {r['fps']:.1f} fps")  # fmt: skip


def readme_rows(result: dict) -> str:
    on, off = result["loop"]["on"], result["loop"]["off"]
    ratio = on["ate_final_m"] / off["ate_final_m"]
    true = sum(lp["true"] for lp in on["loops"])
    worst = max((lp["edge_error_m"] for lp in on["loops"]), default=float("nan"))
    worst_deg = max((lp["edge_error_deg"] for lp in on["loops"]), default=float("nan"))
    others = "; ".join(
        f"{name} {len(r['loops'])} loop(s)" for name, r in result["negatives"].items()
    )
    held = ratio <= 0.6 and true == len(on["loops"]) and not any(
        r["loops"] for r in result["negatives"].values())  # fmt: skip
    mono = result.get("mono", False)
    laps = f"{result['laps']} lap{'s' if result['laps'] > 1 else ''}"
    mode, align = ("monocular", "Sim3") if mono else ("stereo", "SE3")
    truth = ("the places within 0.5 m, the rotation within 2° of the truth" if mono
             else "the relative pose measured within 5 cm and 2° of the truth")  # fmt: skip
    tiled = result.get("plates", "tiled") == "tiled"  # runs before the key was written: tiled
    command = "python benchmarks/loop_closure.py" + (
        f" --mono --laps {result['laps']} --noise {result['noise']:g}" if mono else "") + (
        " --plates tiled" if tiled else "")  # fmt: skip
    where = " in the vessel of identical plates" if tiled else ""
    return (
        f"| loop closure, the loop mission{where} ({laps}, {result['length_m']:.0f} m, "
        f"noise σ {result['noise']:g}, {mode} `{result['frontend']}`): RMS ATE ({align}) of "
        f"the final map with / without closure (as tracked in brackets); loops closed (true: "
        f"{truth}); fps; closures on paths that never come back "
        f"| {100 * on['ate_final_m']:.2f} / {100 * off['ate_final_m']:.2f} cm = "
        f"**{ratio:.2f}×** ({100 * on['ate_tracked_m']:.2f} / {100 * off['ate_tracked_m']:.2f}"
        f" cm); {len(on['loops'])} loops, {true} true (worst edge "
        f"{f'{worst_deg:.2f}°' if mono else f'{100 * worst:.1f} cm'} off the truth); "
        f"{on['fps']:.1f} / {off['fps']:.1f} fps; {others} (gates ≤ 0.6×, none: "
        f"**{'hold' if held else 'not met'}**) | `{command}` |"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--from", dest="source", type=Path, help="README rows of a saved run")
    parser.add_argument("--laps", type=int, default=4)
    parser.add_argument("--noise", type=float, default=2.0)
    parser.add_argument("--frontend", default="afe")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--keep", type=Path, help="render the mission here (and reuse it)")
    parser.add_argument("--mono", action="store_true", help="the left camera, Sim(3)")
    parser.add_argument("--plates", choices=PLATES, default=PLATES[0],
                        help="the vessel's steel texture (VesselConfig.plates)")  # fmt: skip
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    if args.source:
        print(readme_rows(json.loads(args.source.read_text())))
        return 0
    route = loop_route(args.laps)
    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp) / "loop"
        if not (root / "mav0").is_dir():
            effects = ImageEffects(noise=args.noise, seed=args.seed)
            render_route(root, route, VesselConfig(seed=args.seed, plates=args.plates), effects)
        sequence = open_dataset(root)
        loop = {}
        for on in (False, True):
            loop["on" if on else "off"] = r = run(sequence, args.frontend, on, args.seed,
                                                  args.mono)  # fmt: skip
            print(_describe(f"loop mission, closure {'on' if on else 'off'}", r), flush=True)
    negatives = {}
    for name, make in (("room", lambda: photo_room(args.data)),
                       ("KITTI_sequence_1", lambda: open_dataset(
                           args.data / "kitti_odom_snippets/KITTI_sequence_1"))):  # fmt: skip
        negatives[name] = r = run(make(), args.frontend, True, args.seed, args.mono)
        print(_describe(name, r), flush=True)
    result = {"laps": args.laps, "length_m": route.length(), "noise": args.noise,
              "frontend": args.frontend, "seed": args.seed, "mono": args.mono,
              "plates": args.plates, "loop": loop,
              "negatives": negatives}  # fmt: skip
    print(readme_rows(result))
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
