"""Closed-loop simulation speed: the real-time factor of the whole loop (render → enhance
→ stereo VO → estimator → control → physics) and where the time goes.

Flies the first two legs of the default mission (the square's start, about 10 s of
flight) with the ``afe`` front end and reports: real-time factor (simulated seconds per
wall second), median milliseconds per camera frame for rendering the stereo pair and for
the VO (enhancement, extraction, stereo matching, tracking), and — the anchor, timed in
the same run — the real-time factor of the same physics and control without camera or
VO (the cost of the simulation itself). ``--lockstep`` runs the VO on every frame with no
latency (issue 21's gate: the loop's wall time per simulated second ≤ 20× the anchor's);
by default the loop is latency-faithful (a frame that comes while the VO is busy waits
in a one-frame slot, one replaced there is dropped), and the VO rate, drops and the
latency the estimator saw are reported too.
"""

import argparse
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from aeroinspect.sim.control import Controller
from aeroinspect.sim.loop import FlightConfig, fly
from aeroinspect.sim.mission import Mission, WaypointManager, square_then_helix
from aeroinspect.sim.scene import Simulation
from aeroinspect.sim.world import PLATES, VesselConfig


def physics_only(mission: Mission, seconds: float) -> float:
    """Real-time factor of physics + control at the loop's rates, on the true state."""
    with Simulation(start=tuple(mission.start)) as sim:
        sim.hover()
        ctl = Controller(sim.world.airframe)
        manager = WaypointManager(mission)
        dt = sim.dt
        thrusts = np.full(4, sim.world.airframe.mass * 9.81 / 4)
        start = time.perf_counter()
        for k in range(int(seconds / dt)):
            T = sim.body_pose()
            _, gyro = sim.sensors()
            if k % 10 == 0:
                sp = manager(k * dt, T[:3, 3], 10 * dt)
                ctl.position(sp, T[:3, 3], sim.data.qvel[:3].copy(), 10 * dt)
            if k % 2 == 0:
                thrusts = ctl.attitude(T[:3, :3], gyro, 2 * dt)
            sim.step(thrusts)
        return seconds / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frontend", default="afe")
    parser.add_argument("--lockstep", action="store_true", help="The VO on every frame.")
    parser.add_argument("--cpu-factor", type=float, default=1.0)
    parser.add_argument("--plates", choices=PLATES, default=PLATES[0],
                        help="the vessel's steel texture (VesselConfig.plates)")  # fmt: skip
    args = parser.parse_args()
    full = square_then_helix()
    mission = Mission("bench", full.start, full.start_yaw, full.waypoints[:2])
    vessel = VesselConfig(plates=args.plates)
    config = FlightConfig(frontend=args.frontend, lockstep=args.lockstep,
                          cpu_factor=args.cpu_factor, vessel=vessel)  # fmt: skip
    result = fly(mission, config)
    rtf = result.sim_time / result.wall_time
    render = float(np.median([f.ms_render for f in result.frames]))
    done = result.processed
    vo = float(np.median([f.ms_vo for f in done]))
    cpu = float(np.median([f.ms_vo_cpu for f in done]))
    ages = [f.ms_age for f in done if np.isfinite(f.ms_age)]
    anchor = physics_only(mission, result.sim_time)
    mode = "lockstep" if args.lockstep else f"latency-faithful, CPU × {args.cpu_factor:g}"
    table = Table(title=f"closed loop, {args.frontend}, {mode}, {result.sim_time:.1f} s simulated")
    for col in ("what", "value"):
        table.add_column(col, justify="left" if col == "what" else "right")
    table.add_row("outcome", result.outcome)
    table.add_row("VO frames processed / dropped", f"{len(done)} / {result.dropped}")
    table.add_row("VO rate, Hz (simulated time)", f"{len(done) / result.sim_time:.1f}")
    table.add_row("VO thread CPU per frame, median ms", f"{cpu:.1f}")
    if ages:
        table.add_row("pose age at the estimator, median / p95 ms",
                      f"{np.median(ages):.0f} / {np.percentile(ages, 95):.0f}")  # fmt: skip
    table.add_row("real-time factor, whole loop", f"{rtf:.3f}")
    table.add_row("camera frames", str(len(result.frames)))
    table.add_row("render stereo pair, median ms", f"{render:.1f}")
    table.add_row("VO per frame, median ms", f"{vo:.1f}")
    table.add_row("real-time factor, physics + control only (anchor)", f"{anchor:.2f}")
    table.add_row("whole loop / anchor (time ratio)", f"{anchor / rtf:.1f}×")
    if args.lockstep:
        verdict = "holds" if anchor / rtf <= 20 else "not met"
        table.add_row("issue 21 gate: ≤ 20× (lockstep)", verdict)
    Console(width=110).print(table)


if __name__ == "__main__":
    main()
