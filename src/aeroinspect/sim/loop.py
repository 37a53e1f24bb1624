"""The closed loop: render → enhance → stereo VO → estimator → controller → physics.

Rates: physics 500 Hz, attitude and rate control and the IMU 250 Hz, position control
50 Hz, the camera 20 Hz. The controller and the waypoint manager see the estimator only,
and the estimator sees the IMU and the VO only; the true state is recorded, never fed back.
Until the VO has initialised the UAV holds its start; the mission fails when the VO does
not initialise within ``init_timeout``, on a collision, a tracking loss, or a timeout.

The VO is the product's own :class:`~aeroinspect.slam.system.VisualOdometry`, as onboard
and in ``slam run``. By default the loop is **latency-faithful**: a frame's pose reaches
the estimator only after the VO's compute time — the CPU time the VO's thread spent on
it (and any wait for a local BA result due at that frame or for the right image, which
is extracted on the other core) × ``cpu_factor`` (1: this computer), so that the result
depends little on what else the machine runs (only the waits are wall time). A frame
that arrives while the VO is still busy waits in a one-frame slot, as onboard (a
drop-oldest queue of one): when the VO is free it takes the newest waiting frame, and a frame
replaced in the slot is dropped and counted (it is still rendered, recorded and offered
to the detector; every frame reaches ``on_frame`` once, in order, when it has been
processed or dropped).
The estimator fuses a late pose at the time its frame was taken, as PX4's EKF2 does with
``EKF2_EV_DELAY`` (:meth:`Estimator.update`). ``latency_trace`` replays the latencies
of an earlier flight (per frame index) instead of measuring them; ``lockstep`` makes the
VO instantaneous in simulated time (every frame processed, no delay).
"""

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aeroinspect.datasets.base import Frame
from aeroinspect.errors import ConfigError
from aeroinspect.features import FRONTENDS
from aeroinspect.features.frame import StereoFrame
from aeroinspect.sim.control import Controller, PositionSetpoint
from aeroinspect.sim.estimator import Estimator, Imu, ImuNoise
from aeroinspect.sim.glide import stereo_rig
from aeroinspect.sim.mission import Mission, WaypointManager
from aeroinspect.sim.render import ImageEffects
from aeroinspect.sim.scene import Simulation
from aeroinspect.sim.world import VesselConfig
from aeroinspect.slam.geometry import invert
from aeroinspect.slam.system import Step, VisualOdometry
from aeroinspect.slam.tracking import State, TrackerConfig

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
    ms_vo: float  # wall time of the VO on this frame (0 when dropped)
    ms_vo_cpu: float = 0.0  # CPU time of the VO's thread on it
    ms_latency: float = 0.0  # the VO's latency on it: its CPU time × cpu_factor (or replayed)
    ms_age: float = float("nan")  # the pose's age when the estimator fused it (NaN: never),
    # the wait in the slot included
    dropped: bool = False  # arrived while the VO was busy: never processed


@dataclass
class CameraImages:
    """What the camera gave at one frame: grey left and right as the VO got them, the left
    colour frame, and the VO's stereo frame (keypoints, stereo depth; None when the frame
    was dropped)."""

    left: np.ndarray
    right: np.ndarray
    rgb: np.ndarray
    stereo: StereoFrame | None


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
    lockstep: bool = False
    cpu_factor: float = 1.0
    replayed: int = 0  # latencies taken from the trace
    replay_missing: int = 0  # processed frames the trace had no latency for (measured)
    localised_at: float | None = None  # s: when a loaded map's first pose arrived
    map_saved: Path | None = None
    loops_closed: int | None = None  # with the VO's loop closure on

    @property
    def processed(self) -> list[FrameRecord]:
        return [f for f in self.frames if not f.dropped]

    @property
    def dropped(self) -> int:
        return sum(f.dropped for f in self.frames)

    def latency_trace(self) -> dict[str, object]:
        """The per-frame latencies, for ``latency_trace`` to replay."""
        return {
            "cpu_factor": self.cpu_factor,
            "lockstep": self.lockstep,
            "latency_ms": {str(f.index): round(f.ms_latency, 3) for f in self.processed},
        }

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
    lockstep: bool = False  # the VO instantaneous in simulated time (no delay, no drops)
    cpu_factor: float = 1.0  # latency = the VO thread's CPU time × this
    latency_trace: dict[int, float] | None = None  # frame index → ms, replayed
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    load_map: Path | None = None  # localise in this map (saved by a flight: the vessel's frame)
    save_map: Path | None = None  # written, in the vessel's frame, when the mission completes
    localise_timeout: float = 5.0  # s for the VO to localise in a loaded map


def fly(
    mission: Mission,
    config: FlightConfig = FlightConfig(),
    on_frame: Callable[[FrameRecord, CameraImages], None] | None = None,
) -> FlightResult:
    """Fly ``mission`` in the closed loop; ``on_frame(record, images)`` sees every camera
    frame (for video, recording, detections), dropped ones included."""
    if config.frontend not in FRONTENDS:
        raise ConfigError(
            f"unknown front end {config.frontend!r}; choose one of {', '.join(FRONTENDS)}"
        )
    if config.light <= 0:
        raise ConfigError(f"light must be positive, got {config.light}")
    if not config.cpu_factor > 0:
        raise ConfigError(f"cpu factor must be positive, got {config.cpu_factor}")
    vessel = VesselConfig(**{**config.vessel.__dict__, "light": config.light})
    result = FlightResult(
        mission, config.frontend, lockstep=config.lockstep, cpu_factor=config.cpu_factor
    )
    tracker_config = config.tracker
    # before the renderer's EGL context exists: exporting a learned model imports Triton,
    # which crashes a process that holds one
    vo = VisualOdometry(
        stereo_rig(), config.frontend, tracker_config, seed=config.seed,
        where="the simulated camera", keypoint_model=config.keypoint_model,
    )  # fmt: skip
    if config.load_map is not None:
        vo.load_map(config.load_map)
    vo.warm_up()  # the drone's software is up before take-off
    started = time.perf_counter()
    with vo, Simulation(vessel, tuple(mission.start), config.effects) as sim:
        yaw = mission.start_yaw
        T_wb0 = np.eye(4)
        T_wb0[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
        T_wb0[:3, 3] = mission.start
        sim.set_pose(T_wb0)
        sim.hover()
        rig = sim.world.rig
        T_bc = rig.T_body_cam()
        # the local frame is fixed at take-off: the start pose is known by definition; a
        # loaded map is in the vessel's frame (a flight saves it there), and so its poses
        T_w_vo = np.eye(4) if config.load_map is not None else T_wb0 @ T_bc
        imu = Imu(config.imu, config.seed)
        est = Estimator(T_wb0)
        ctl = Controller(sim.world.airframe)
        manager = WaypointManager(mission)
        dt = sim.dt
        camera_every = round(1.0 / (rig.rate * dt))
        timeout = config.timeout_factor * mission.length() / mission.cruise + 20.0
        thrusts = np.full(4, sim.world.airframe.mass * 9.81 / 4)
        last_vo = 0.0
        busy_until = -np.inf  # simulated time at which the VO takes the next frame
        # due, record, state, whether it was still localising in a loaded map
        in_flight: tuple[float, FrameRecord, State, bool] | None = None
        vo_state = State.INITIALISING  # the VO's state as the estimator has heard it
        localising = config.load_map is not None  # no pose in the loaded map yet
        waiting: tuple[FrameRecord, CameraImages] | None = None  # came while it was busy

        def arrive(t: float) -> tuple[str, str] | None:
            """Fuse the pose in flight if it is due; the mission's end if it says so."""
            nonlocal in_flight, vo_state, last_vo, localising
            if in_flight is None or t < in_flight[0] - 1e-9:
                return None
            _, record, vo_state, localising = in_flight
            in_flight = None
            record.ms_age = 1e3 * (t - record.time)
            if localising and t >= config.localise_timeout:
                return "no_init", (
                    f"the VO did not localise in the map {config.load_map} in "
                    f"{config.localise_timeout:.1f} s"
                )
            if record.vo_cam is None and vo_state is State.LOST and not localising:
                return "lost", f"VO lost track at t = {record.time:.2f} s"
            first_fix = record.vo_cam is not None and result.localised_at is None
            if first_fix and config.load_map is not None:  # the first pose in the map
                result.localised_at = t
                est.reset(record.vo_cam @ invert(T_bc))
                last_vo = record.time
                return None
            if vo_state is State.INITIALISING and t >= config.init_timeout:
                return "no_init", (
                    f"the VO did not initialise in {config.init_timeout:.1f} s: "
                    f"{record.stereo} stereo points, it needs {tracker_config.min_init_points}"
                )
            if record.vo_cam is not None:
                est.update(record.vo_cam @ invert(T_bc), record.time - last_vo, record.time)
                last_vo = record.time
            return None

        def take(record: FrameRecord, images: CameraImages, t: float) -> tuple[str, str] | None:
            """The VO processes a frame now; its pose flies until its latency has passed."""
            nonlocal busy_until, in_flight
            # where the estimator says gravity points, in the camera (the IMU's attitude)
            down = (est.R @ T_bc[:3, :3]).T @ np.array([0.0, 0.0, -1.0])
            latency = _process(vo, record, images, T_w_vo, t, config, result, down)
            busy_until = t + latency
            in_flight = (t + latency, record, vo.tracker.state, vo.localising)
            if on_frame is not None:
                on_frame(record, images)
            return arrive(t)

        step = 0
        while True:
            t = step * dt
            if step % ATTITUDE_EVERY == 0:
                accel, gyro = imu(*sim.sensors())
                est.predict(accel, gyro, ATTITUDE_EVERY * dt)
            # a pose due now arrives before the next frame is taken (which would replace
            # it in flight), and a lockstep pose at once after its frame
            ended = arrive(t)
            if ended is None and waiting is not None and t >= busy_until - 1e-9:
                ended = take(*waiting, t)  # the VO is free: it takes the newest frame
                waiting = None
            if ended is None and step % camera_every == 0:
                record, images = _capture(sim, est, step // camera_every, t, manager.index)
                result.frames.append(record)
                if config.lockstep or t >= busy_until - 1e-9:
                    ended = take(record, images, t)
                else:  # one slot, as onboard: a newer frame drops the one waiting
                    if waiting is not None and on_frame is not None:
                        on_frame(*waiting)
                    waiting = (record, images)
            if ended is not None:
                result.outcome, result.reason = ended
                break
            if step % POSITION_EVERY == 0:
                if vo_state is State.INITIALISING or localising:  # no fix yet: hold the start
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
        if waiting is not None and on_frame is not None:  # never processed
            on_frame(*waiting)
        result.reached = list(manager.reached)
        result.sim_time = step * dt
        if tracker_config.loop_closure:
            result.loops_closed = vo.loops_closed
        if config.save_map is not None and result.completed:
            vo.save_map(config.save_map, f"sim run of mission {mission.name!r}", frame=T_w_vo,
                        up=(0.0, 0.0, 1.0))  # fmt: skip
            result.map_saved = config.save_map
    result.wall_time = time.perf_counter() - started
    return result


def _capture(
    sim: Simulation, est: Estimator, index: int, t: float, waypoint: int
) -> tuple[FrameRecord, CameraImages]:
    """Render the pair; the record says "dropped" until the VO takes the frame."""
    t0 = time.perf_counter()
    left, right, rgb = sim.camera.pair(sim.data)
    ms_render = 1e3 * (time.perf_counter() - t0)
    record = FrameRecord(
        index, t, sim.camera_pose(), sim.body_pose(), est.pose(), None, "dropped", 0, 0, 0,
        waypoint, float(left.mean()), ms_render, 0.0, 0.0, float("nan"), float("nan"), True,
    )  # fmt: skip
    return record, CameraImages(left, right, rgb, None)


def _process(
    vo: VisualOdometry,
    record: FrameRecord,
    images: CameraImages,
    T_w_vo: np.ndarray,
    now: float,
    config: FlightConfig,
    result: FlightResult,
    down: np.ndarray | None = None,
) -> float:
    """Run the VO on a captured frame at simulated time ``now`` (its capture time, or
    later when it waited for the VO); fill in the record and the images' stereo frame.
    Returns the VO's latency (s): its thread's CPU time (and the time it waited for a
    local BA result due at this frame, and for the right image extracted on the other
    core) × ``cpu_factor``, the trace's value, or 0 in
    lockstep."""
    t0, c0 = time.perf_counter(), time.thread_time()
    step: Step = vo.process(Frame(record.index, record.time, images.left, images.right, down))
    # waiting takes no CPU: a local BA result due, the right image's process or thread
    waits = step.row["ba_wait_ms"] + step.row.get("right_wait_ms", 0.0)
    cpu = time.thread_time() - c0 + waits / 1e3
    latency = cpu * config.cpu_factor
    if config.lockstep:
        latency = 0.0
    elif config.latency_trace is not None:
        if record.index in config.latency_trace:
            latency = config.latency_trace[record.index] / 1e3
            result.replayed += 1
        else:
            result.replay_missing += 1
    record.vo_cam = None if step.T_wc is None else T_w_vo @ step.T_wc
    record.state = step.state.value
    record.features = len(step.frame.features)
    record.stereo = int(step.frame.has_depth.sum())
    record.inliers = step.row["inliers"]
    record.ms_vo = 1e3 * (time.perf_counter() - t0)
    record.ms_vo_cpu = 1e3 * cpu
    record.ms_latency = 1e3 * latency
    record.dropped = False
    images.stereo = step.frame
    return latency
