"""The `learned` front end against `orb` and `afe` in the dark vessel (stereo VO).

Each case is a scripted glide through the simulated vessel (`sim glide`: 0.25 m/s along
the vessel and 0.05 m/s across it, 4°/s of yaw, 20 Hz, rendered open loop, so every front
end sees the same frames) at a light level, a plate contrast (``texture`` below 1: low
texture) and a sensor noise. For each front end: frames tracked before the first loss
(or that tracking never initialised), ATE (SE(3), m) over those frames, and frames per
second, and the length of the estimated path against the true one (a pose that sticks
to random matches shows up as a path far too short). ``--keypoint-model`` picks the
network (default: the shipped one).
"""

import argparse
import json
import tempfile
from pathlib import Path

from rich.console import Console
from rich.table import Table

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.evaluation.trajectory import Alignment, ape
from aeroinspect.sim.glide import Glide, render_glide
from aeroinspect.sim.render import ImageEffects
from aeroinspect.sim.world import PLATES, VesselConfig
from aeroinspect.slam.system import run_stereo

CASES = {  # name: (light, texture, noise σ); a number after the name is the light level
    "dark": (1.0, 1.0, 2.0),
    "darker": (0.5, 1.0, 2.0),
    "dark low-texture": (1.0, 0.35, 2.0),
    "dark low-texture 0.75": (0.75, 0.35, 2.0),
    "dark low-texture 0.6": (0.6, 0.35, 2.0),
    "darker low-texture": (0.5, 0.35, 2.0),
}


def run_case(root: Path, frontends: list[str], keypoint_model: Path | None) -> list[dict]:
    seq = open_dataset(root)
    rows = []
    for name in frontends:
        model = keypoint_model if name == "learned" else None  # the ORB ones take none
        result = run_stereo(seq, name, keypoint_model=model)
        tracked = len(result.trajectory)
        ate = path = truth = None
        if tracked >= 3:
            est = result.trajectory
            stats, *_ = ape(seq.groundtruth, est, Alignment.SE3)
            ate, path = stats.rmse, est.path_length()
            truth = seq.groundtruth.between(est.timestamps[0], est.timestamps[-1]).path_length()
        rows.append({"frontend": name, "tracked": tracked, "frames": len(seq),
                     "lost_at": result.lost_at, "ate_m": ate, "path_m": path,
                     "true_path_m": truth,
                     "fps": result.frames / max(result.seconds, 1e-9)})  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--frontends", default="orb,afe,learned")
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--keypoint-model", type=Path, default=None)
    parser.add_argument("--plates", choices=PLATES, default=PLATES[0],
                        help="the vessel's steel texture (VesselConfig.plates)")  # fmt: skip
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    frontends = [f.strip() for f in args.frontends.split(",")]
    out: dict[str, list[dict]] = {}
    table = Table(title=f"stereo VO on {args.frames}-frame glides through the vessel")
    for col in ("case", "front end", "tracked", "first loss", "ATE (m)", "path / true (m)", "fps"):
        table.add_column(col, justify="left" if col in ("case", "front end") else "right")
    cases = [c.strip() for c in args.cases.split(",")]
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        parser.error(f"unknown case(s) {unknown}; choose from {list(CASES)}")
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases:
            light, texture, noise = CASES[case]
            root = Path(tmp) / case.replace(" ", "_")
            render_glide(root, Glide(frames=args.frames),
                         VesselConfig(light=light, texture=texture, plates=args.plates),
                         ImageEffects(noise=noise, seed=1))  # fmt: skip
            out[case] = run_case(root, frontends, args.keypoint_model)
            for r in out[case]:
                ate = "—" if r["ate_m"] is None else f"{r['ate_m']:.3f}"
                lost = "—" if r["lost_at"] is None else str(r["lost_at"])
                if r["tracked"] == 0:
                    lost = "never initialised"
                path = "—" if r["path_m"] is None else f"{r['path_m']:.2f} / {r['true_path_m']:.2f}"
                table.add_row(case, r["frontend"], f"{r['tracked']}/{r['frames']}", lost, ate,
                              path, f"{r['fps']:.1f}")  # fmt: skip
    Console(width=150).print(table)
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
