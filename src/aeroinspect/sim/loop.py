"""The closed loop: render → enhance → stereo VO → estimator → controller → physics.

Rates: physics 500 Hz, attitude and rate control and the IMU 250 Hz, position control
50 Hz, the camera and VO 20 Hz (the VO is taken as instantaneous in simulated time). The
controller and the waypoint manager see the estimator only, and the estimator sees the
IMU and the VO only; the true state is recorded, never fed back. Until the VO has
initialised the UAV holds its start; the mission fails when the VO does not initialise
within ``init_timeout``, on a collision, a tracking loss, or a timeout.
"""

import time
from collections.abc import Callable
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aeroinspect.errors import ConfigError
from aeroinspect.features import FRONTENDS, ORBConfig, Runner, make_runner
from aeroinspect.sim.control import Controller, PositionSetpoint
from aeroinspect.sim.estimator import Estimator, Imu, ImuNoise
from aeroinspect.sim.mission import Mission, WaypointManager
from aeroinspect.sim.render import ImageEffects
from aeroinspect.sim.scene import Simulation
from aeroinspect.sim.world import VesselConfig
from aeroinspect.slam.frame import StereoCamera as VOCamera
from aeroinspect.slam.frame import StereoFrame, make_stereo_frame
from aeroinspect.slam.geometry import invert
from aeroinspect.slam.tracking import State, StereoTracker, TrackerConfig

POSITION_EVERY = 10  # physics steps (50 Hz)
ATTITUDE_EVERY = 2  # physics steps (250 Hz)


@dataclass
class FrameRecord:
    """What happened at one camera frame."""

    index: int
    time: float
    true_cam: np.ndarray  # T_world_leftcam (truth)
    true_body: np.ndarray
    est_body: np.ndarray  # the estimator's body pose
    vo_cam: np.ndarray | None  # T_world_leftcam from the VO (None: not tracking)
    state: str
    features: int
    stereo: int
    inliers: int
    waypoint: int
    mean_grey: float
    ms_render: float
    ms_vo: float


@dataclass(frozen=True)
class CameraImages:
    """What the camera gave at one frame: grey left and right as the VO got them, the left
    colour frame, and the VO's stereo frame (keypoints, stereo depth)."""

    left: np.ndarray
    right: np.ndarray
    rgb: np.ndarray
    stereo: StereoFrame


@dataclass
class FlightResult:
    mission: Mission
    frontend: str
    frames: list[FrameRecord] = field(default_factory=list)
    outcome: str = "running"  # completed | collision | lost | no_init | timeout
    reason: str = ""
    reached: list[float] = field(default_factory=list)
    sim_time: float = 0.0
    wall_time: float = 0.0

    @property
    def completed(self) -> bool:
        return self.outcome == "completed"


@dataclass(frozen=True)
class FlightConfig:
    frontend: str = "afe"
    light: float = 1.0
    effects: ImageEffects = field(default_factory=ImageEffects)
    imu: ImuNoise = field(default_factory=ImuNoise)
    seed: int = 0
    timeout_factor: float = 3.0  # × the plan's length at cruise speed, plus 20 s
    init_timeout: float = 2.0  # s for the VO to initialise before the mission is abandoned
    vessel: VesselConfig = field(default_factory=VesselConfig)
    keypoint_model: Path | None = None  # the learned front end's network (None: shipped)


def fly(
    mission: Mission,
    config: FlightConfig = FlightConfig(),
    on_frame: Callable[[FrameRecord, CameraImages], None] | None = None,
) -> FlightResult:
    """Fly ``mission`` in the closed loop; ``on_frame(record, images)`` sees every camera
    frame (for video, recording, detections)."""
    if config.frontend not in FRONTENDS:
        raise ConfigError(
            f"unknown front end {config.frontend!r}; choose one of {', '.join(FRONTENDS)}"
        )
    if config.light <= 0:
        raise ConfigError(f"light must be positive, got {config.light}")
    vessel = VesselConfig(**{**config.vessel.__dict__, "light": config.light})
    result = FlightResult(mission, config.frontend)
    # before the renderer's EGL context exists: exporting a learned model imports Triton,
    # which crashes a process that holds one
    runner = make_runner(FRONTENDS[config.frontend], ORBConfig(), config.keypoint_model, 1)
    started = time.perf_counter()
    with (
        Simulation(vessel, tuple(mission.start), config.effects) as sim,
        ThreadPoolExecutor(1, thread_name_prefix="extract-right") as pool,  # the right image
    ):
        yaw = mission.start_yaw
        T_wb0 = np.eye(4)
        T_wb0[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
        T_wb0[:3, 3] = mission.start
        sim.set_pose(T_wb0)
        sim.hover()
        rig = sim.world.rig
        T_bc = rig.T_body_cam()
        # the local frame is fixed at take-off: the start pose is known by definition
        T_w_vo = T_wb0 @ T_bc
        camera = VOCamera(rig.focal, rig.focal, rig.cx, rig.cy, rig.baseline, rig.width, rig.height)
        tracker = StereoTracker(camera, TrackerConfig())
        imu = Imu(config.imu, config.seed)
        est = Estimator(T_wb0)
        ctl = Controller(sim.world.airframe)
        manager = WaypointManager(mission)
        dt = sim.dt
        camera_every = round(1.0 / (rig.rate * dt))
        timeout = config.timeout_factor * mission.length() / mission.cruise + 20.0
        thrusts = np.full(4, sim.world.airframe.mass * 9.81 / 4)
        last_vo = 0.0
        step = 0
        while True:
            t = step * dt
            if step % ATTITUDE_EVERY == 0:
                accel, gyro = imu(*sim.sensors())
                est.predict(accel, gyro, ATTITUDE_EVERY * dt)
            if step % camera_every == 0:
                record, images = _camera_frame(
                    sim, runner, pool, camera, tracker, est, T_w_vo, T_bc, step // camera_every,
                    t, manager.index,
                )  # fmt: skip
                result.frames.append(record)
                if on_frame is not None:
                    on_frame(record, images)
                if record.vo_cam is None and tracker.state is State.LOST:
                    result.outcome, result.reason = "lost", f"VO lost track at t = {t:.2f} s"
                    break
                if tracker.state is State.INITIALISING and t >= config.init_timeout:
                    result.outcome = "no_init"
                    result.reason = (
                        f"the VO did not initialise in {config.init_timeout:.1f} s: "
                        f"{record.stereo} stereo points, it needs {TrackerConfig().min_init_points}"
                    )
                    break
                if record.vo_cam is not None:
                    est.update(record.vo_cam @ invert(T_bc), t - last_vo)
                    last_vo = t
            if step % POSITION_EVERY == 0:
                if tracker.state is State.INITIALISING:  # no position fix yet: hold the start
                    sp = PositionSetpoint(mission.start.copy(), mission.start_yaw)
                else:
                    sp = manager(t, est.position, POSITION_EVERY * dt)
                if manager.done:
                    result.outcome = "completed"
                    break
                ctl.position(sp, est.position, est.velocity, POSITION_EVERY * dt)
            if step % ATTITUDE_EVERY == 0:
                thrusts = ctl.attitude(est.R, est.rate, ATTITUDE_EVERY * dt)
            sim.step(thrusts)
            hit = sim.collision()
            if hit is not None:
                result.outcome, result.reason = "collision", f"hit {hit} at t = {t:.2f} s"
                break
            if t > timeout:
                result.outcome = "timeout"
                result.reason = f"waypoint {manager.index} not reached after {timeout:.0f} s"
                break
            step += 1
        result.reached = list(manager.reached)
        result.sim_time = step * dt
    result.wall_time = time.perf_counter() - started
    return result


def _camera_frame(
    sim: Simulation,
    runner: Runner,
    pool: Executor,
    camera: VOCamera,
    tracker: StereoTracker,
    est: Estimator,
    T_w_vo: np.ndarray,
    T_bc: np.ndarray,
    index: int,
    t: float,
    waypoint: int,
) -> tuple[FrameRecord, CameraImages]:
    t0 = time.perf_counter()
    left, right, rgb = sim.camera.pair(sim.data)
    t1 = time.perf_counter()
    frame = make_stereo_frame(
        runner, camera, left, right, index, t, TrackerConfig().max_depth_baselines, pool
    )
    track = tracker.track(frame)
    t2 = time.perf_counter()
    vo_cam = None if track.T_wc is None else T_w_vo @ track.T_wc
    record = FrameRecord(
        index,
        t,
        sim.camera_pose(),
        sim.body_pose(),
        est.pose(),
        vo_cam,
        track.state.value,
        len(frame.features),
        int(frame.has_depth.sum()),
        track.inliers,
        waypoint,
        float(left.mean()),
        1e3 * (t1 - t0),
        1e3 * (t2 - t1),
    )
    return record, CameraImages(left, right, rgb, frame)
