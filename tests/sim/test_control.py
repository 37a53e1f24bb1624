"""The PX4-style cascade on the simulated Iris (true state fed back: these test the
controller, not the estimator), the mixer and its limits, and the missions."""

from itertools import pairwise

import numpy as np
import pytest

from aeroinspect.errors import ConfigError
from aeroinspect.sim.control import Controller, Mixer, PositionSetpoint, attitude_setpoint
from aeroinspect.sim.mission import (
    WaypointManager,
    distance_to_plan,
    load_mission,
    square_then_helix,
)
from aeroinspect.sim.scene import Simulation
from aeroinspect.sim.vehicle import Airframe
from aeroinspect.sim.world import VesselConfig


def fly_true_state(sim: Simulation, setpoints, seconds: float) -> np.ndarray:
    """Close the loop on the true state; rows of (t, x, y, z, yaw, max rotor command)."""
    ctl = Controller(sim.world.airframe)
    dt = sim.dt
    sim.hover()
    thrusts = np.full(4, sim.world.airframe.mass * 9.81 / 4)
    rows = []
    for k in range(int(seconds / dt)):
        t = k * dt
        T = sim.body_pose()
        _, gyro = sim.sensors()
        if k % 10 == 0:
            ctl.position(setpoints(t), T[:3, 3], sim.data.qvel[:3].copy(), 10 * dt)
        if k % 2 == 0:
            thrusts = ctl.attitude(T[:3, :3], gyro, 2 * dt)
        sim.step(thrusts)
        assert sim.collision() is None
        rows.append((t, *T[:3, 3], np.arctan2(T[1, 0], T[0, 0]), thrusts.max()))
    return np.array(rows)


@pytest.fixture(scope="module")
def sim():
    with Simulation(VesselConfig(patches=0), start=(2.0, 0.0, 0.0)) as s:
        yield s


def test_hover_holds_altitude(sim) -> None:
    sim.set_pose(np.array([[1, 0, 0, 2.0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]))
    rows = fly_true_state(sim, lambda t: PositionSetpoint(np.array([2.0, 0, 0]), 0.0), 4.0)
    assert np.abs(rows[:, 3]).max() < 0.02 and np.abs(rows[:, 1] - 2.0).max() < 0.02


def test_a_one_metre_step_settles_with_bounded_overshoot(sim) -> None:
    sim.set_pose(np.array([[1, 0, 0, 2.0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]))
    rows = fly_true_state(sim, lambda t: PositionSetpoint(np.array([3.0, 0, 0]), 0.0), 10.0)
    x = rows[:, 1]
    assert x.max() < 3.0 + 0.15  # overshoot under 15 %
    assert np.abs(x[rows[:, 0] > 7.0] - 3.0).max() < 0.05  # settled
    assert np.abs(rows[:, 3]).max() < 0.1  # altitude held through the manoeuvre


def test_thrust_never_leaves_the_rotor_limits(sim) -> None:
    sim.set_pose(np.array([[1, 0, 0, 2.0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]))
    rows = fly_true_state(sim, lambda t: PositionSetpoint(np.array([2.0, 0, 0.6]), 1.0), 3.0)
    assert rows[:, 5].max() <= Airframe().max_thrust + 1e-9


def test_mixer_keeps_commands_in_range_and_roll_pitch_first() -> None:
    mixer = Mixer(Airframe())
    rng = np.random.default_rng(0)
    for _ in range(200):
        u = mixer(rng.uniform(-1, 1, 3), float(rng.uniform(0, 1)))
        assert u.min() >= 0.0 and u.max() <= 1.0
    # a pure roll command gives a pure roll torque (the left rotors, y > 0, push harder)
    u = mixer(np.array([0.2, 0.0, 0.0]), 0.5)
    B = Airframe().allocation()
    wrench = B @ u
    assert wrench[1] > 0 and abs(wrench[2]) < 1e-9 and abs(wrench[3]) < 1e-9
    # saturated: full roll and yaw at hover: roll survives, yaw gives way
    u = mixer(np.array([1.0, 0.0, 1.0]), 0.5)
    assert mixer.saturated and u.min() >= 0 and u.max() <= 1
    assert (B @ u)[1] > 0.9 * (B @ mixer(np.array([1.0, 0.0, 0.0]), 0.5))[1]


def test_attitude_setpoint_points_the_thrust_and_keeps_the_heading() -> None:
    R = attitude_setpoint(np.array([0.1, 0.0, 0.5]), np.radians(30))
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-9)
    assert np.allclose(R[:, 2], np.array([0.1, 0, 0.5]) / np.linalg.norm([0.1, 0, 0.5]))
    heading = np.arctan2(R[1, 0], R[0, 0])
    assert abs(heading - np.radians(30)) < np.radians(3)


def test_default_mission_stays_clear_of_the_structure() -> None:
    mission = square_then_helix()
    cfg = VesselConfig()
    envelope = Airframe().envelope_radius
    plan = mission.plan()
    dense = np.vstack([np.linspace(a, b, 20) for a, b in pairwise(plan)])
    radial = np.hypot(dense[:, 1], dense[:, 2])
    assert (cfg.radius - radial).min() > envelope + 0.1
    for x, y in cfg.pipes:
        gap = np.hypot(dense[:, 0] - x, dense[:, 1] - y) - cfg.pipe_radius
        assert gap.min() > envelope + 0.1
    assert dense[:, 0].min() > envelope and dense[:, 0].max() < cfg.length - envelope
    assert mission.length() > 10.0
    yaws = [w.yaw for w in mission.waypoints[5:]]
    assert len(set(np.round(yaws, 3))) > 8  # the helix looks at the pipes from all round


def test_waypoint_manager_advances_on_the_estimate_and_slews_the_heading() -> None:
    mission = square_then_helix()
    manager = WaypointManager(mission)
    sp = manager(0.0, mission.start, 0.02)
    assert manager.index == 0 and np.allclose(sp.position, mission.waypoints[0].position)
    manager(0.02, mission.waypoints[0].position, 0.02)
    assert manager.index == 1 and manager.reached == [0.02]
    for i in range(5):
        manager(0.04 + i, mission.waypoints[i + 1].position, 0.02)
    before = manager._yaw
    after = manager(10.0, mission.waypoints[5].position + 1.0, 0.02).yaw
    assert abs(after - before) <= mission.yaw_rate * 0.02 + 1e-12


def test_distance_to_plan() -> None:
    plan = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 1.0, 0]])
    d = distance_to_plan(np.array([[0.5, 0.2, 0], [1.3, 0.5, 0], [2.0, 2.0, 0]]), plan)
    assert np.allclose(d, [0.2, 0.3, np.sqrt(2.0)])


def test_mission_yaml(tmp_path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text("start: [1.5, 0, 0]\nwaypoints:\n  - [2.0, 0.2, 0.1, 90]\n  - [2.5, 0, 0, 0]\n")
    m = load_mission(str(path))
    assert m.name == "m" and len(m.waypoints) == 2 and abs(m.waypoints[0].yaw - np.pi / 2) < 1e-12
    path.write_text("start: [1.5, 0]\nwaypoints: [[1, 2, 3, 0]]\n")
    with pytest.raises(ConfigError, match="three coordinates"):
        load_mission(str(path))
    with pytest.raises(ConfigError, match="unknown mission"):
        load_mission("spiral")
