"""A PX4-style multicopter controller, discretised with its sample time (SPEC.md §6).

World frame x forward (along the vessel), y left, z up; body frame x forward, y left, z up.
The cascade, as PX4's mc_pos_control / mc_att_control / mc_rate_control / control
allocation arrange it:

1. position P → velocity set-point (limited per axis group);
2. velocity PID → acceleration set-point, the derivative on the measured velocity's rate
   (z_d(k) = (z(k) − z(k−1))/Δt) and the integral z_i(k) = z_i(k−1) + e(k)·Δt with anti-windup
   (vertical: stop integrating into a saturated thrust; horizontal: tracking anti-windup);
3. acceleration → thrust vector: the body z axis tilts towards the horizontal acceleration
   (limited to ``tilt_max``), the collective thrust follows from the hover thrust; vertical
   thrust keeps priority over horizontal (``thr_xy_margin``);
4. thrust direction + yaw → attitude set-point → attitude P (tilt first, yaw weighted) →
   body-rate set-point (limited);
5. rate PID → normalised torque (the integral limited);
6. allocation: normalised [roll, pitch, yaw, thrust] → rotor commands in [0, 1], keeping
   roll and pitch when saturated at the cost of yaw and then thrust.

The gains default to current PX4 parameters (names in comments); outputs are normalised
as PX4's are, so the same gains act on this airframe through its allocation matrix.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from aeroinspect.sim.vehicle import Airframe

G = 9.81


@dataclass(frozen=True)
class ControlGains:
    xy_p: float = 0.95  # MPC_XY_P
    z_p: float = 1.0  # MPC_Z_P
    xy_vel_p: float = 1.8  # MPC_XY_VEL_P_ACC
    xy_vel_i: float = 0.4  # MPC_XY_VEL_I_ACC
    xy_vel_d: float = 0.2  # MPC_XY_VEL_D_ACC
    z_vel_p: float = 4.0  # MPC_Z_VEL_P_ACC
    z_vel_i: float = 2.0  # MPC_Z_VEL_I_ACC
    z_vel_d: float = 0.0  # MPC_Z_VEL_D_ACC
    xy_vel_max: float = 0.5  # MPC_XY_VEL_MAX (PX4: 12 m/s; an inspection inside a vessel)
    z_vel_max_up: float = 0.5  # MPC_Z_VEL_MAX_UP (PX4: 3)
    z_vel_max_down: float = 0.5  # MPC_Z_VEL_MAX_DN (PX4: 1.5)
    tilt_max_deg: float = 45.0  # MPC_TILTMAX_AIR
    thr_min: float = 0.12  # MPC_THR_MIN
    thr_max: float = 1.0  # MPC_THR_MAX
    thr_xy_margin: float = 0.3  # MPC_THR_XY_MARG
    roll_p: float = 6.5  # MC_ROLL_P
    pitch_p: float = 6.5  # MC_PITCH_P
    yaw_p: float = 2.8  # MC_YAW_P
    yaw_weight: float = 0.4  # MC_YAW_WEIGHT
    rate_max_deg: tuple[float, float, float] = (220.0, 220.0, 200.0)  # MC_*RATE_MAX
    rate_p: tuple[float, float, float] = (0.15, 0.15, 0.2)  # MC_ROLLRATE_P, …
    rate_i: tuple[float, float, float] = (0.2, 0.2, 0.1)  # MC_ROLLRATE_I, …
    rate_d: tuple[float, float, float] = (0.003, 0.003, 0.0)  # MC_ROLLRATE_D, …
    rate_int_lim: tuple[float, float, float] = (0.3, 0.3, 0.3)  # MC_RR_INT_LIM, …


@dataclass
class PositionSetpoint:
    position: np.ndarray
    yaw: float
    velocity_ff: np.ndarray | None = None


class PositionController:
    """Steps 1–3: position and velocity estimates in, thrust vector (normalised, world
    frame) and yaw set-point out."""

    def __init__(self, gains: ControlGains, hover_thrust: float) -> None:
        self.g, self.hover = gains, hover_thrust
        self.vel_int = np.zeros(3)
        self._prev_vel: np.ndarray | None = None
        self.vel_sp = np.zeros(3)
        self.acc_sp = np.zeros(3)

    def reset(self) -> None:
        self.vel_int[:] = 0.0
        self._prev_vel = None

    def __call__(
        self, sp: PositionSetpoint, pos: np.ndarray, vel: np.ndarray, dt: float
    ) -> np.ndarray:
        g = self.g
        vel_sp = np.array([g.xy_p, g.xy_p, g.z_p]) * (sp.position - pos)
        if sp.velocity_ff is not None:
            vel_sp = vel_sp + sp.velocity_ff
        xy = np.linalg.norm(vel_sp[:2])
        if xy > g.xy_vel_max:
            vel_sp[:2] *= g.xy_vel_max / xy
        vel_sp[2] = np.clip(vel_sp[2], -g.z_vel_max_down, g.z_vel_max_up)
        self.vel_sp = vel_sp
        vel_dot = np.zeros(3) if self._prev_vel is None else (vel - self._prev_vel) / dt
        self._prev_vel = vel.copy()
        err = vel_sp - vel
        kp = np.array([g.xy_vel_p, g.xy_vel_p, g.z_vel_p])
        ki = np.array([g.xy_vel_i, g.xy_vel_i, g.z_vel_i])
        kd = np.array([g.xy_vel_d, g.xy_vel_d, g.z_vel_d])
        acc_sp = kp * err + self.vel_int - kd * vel_dot
        self.acc_sp = acc_sp
        thrust = self._thrust(acc_sp)
        # vertical anti-windup: no integration into a saturated collective thrust
        if (thrust[2] <= g.thr_min and err[2] <= 0) or (thrust[2] >= g.thr_max and err[2] >= 0):
            err[2] = 0.0
        thrust = self._prioritise_vertical(thrust)
        # horizontal tracking anti-windup: unwind by the acceleration the thrust cannot give
        produced = thrust[:2] * (G / self.hover)
        wanted = acc_sp[:2]
        limited = produced if wanted @ wanted > produced @ produced else wanted
        err[:2] -= (2.0 / g.xy_vel_p) * (wanted - limited)
        self.vel_int += ki * err * dt
        return thrust

    def _thrust(self, acc_sp: np.ndarray) -> np.ndarray:
        g = self.g
        body_z = np.array([acc_sp[0], acc_sp[1], G])
        body_z /= np.linalg.norm(body_z)
        tilt = np.arccos(np.clip(body_z[2], -1, 1))
        limit = np.radians(g.tilt_max_deg)
        if tilt > limit:
            horiz = body_z[:2] / max(np.linalg.norm(body_z[:2]), 1e-9)
            body_z = np.array([*(np.sin(limit) * horiz), np.cos(limit)])
        collective = (acc_sp[2] + G) * (self.hover / G) / body_z[2]
        collective = max(collective, g.thr_min)
        return body_z * collective

    def _prioritise_vertical(self, thrust: np.ndarray) -> np.ndarray:
        g = self.g
        xy = np.linalg.norm(thrust[:2])
        allocated = min(xy, g.thr_xy_margin)
        z_max = np.sqrt(max(g.thr_max**2 - allocated**2, 0.0))
        thrust = thrust.copy()
        thrust[2] = min(thrust[2], z_max)
        xy_max = np.sqrt(max(g.thr_max**2 - thrust[2] ** 2, 0.0))
        if xy > xy_max:
            thrust[:2] *= xy_max / xy
        return thrust


def attitude_setpoint(thrust: np.ndarray, yaw: float) -> np.ndarray:
    """Rotation (body to world) whose z axis is along ``thrust`` with heading ``yaw``
    (PX4's bodyzToAttitude)."""
    body_z = thrust / max(np.linalg.norm(thrust), 1e-9)
    y_c = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    body_x = np.cross(y_c, body_z)
    if body_z[2] < 0:
        body_x = -body_x
    body_x /= max(np.linalg.norm(body_x), 1e-9)
    body_y = np.cross(body_z, body_x)
    return np.column_stack([body_x, body_y, body_z])


class AttitudeController:
    """Step 4 (PX4's AttitudeControl): correct the tilt first, then only ``yaw_weight`` of
    the heading error, with the yaw gain divided by that weight; the error is the vector
    part of the error quaternion, doubled."""

    def __init__(self, gains: ControlGains) -> None:
        self.g = gains
        w = min(max(gains.yaw_weight, 0.0), 1.0)
        self.weight = w
        yaw_gain = gains.yaw_p / w if w > 1e-4 else gains.yaw_p
        self.gain = np.array([gains.roll_p, gains.pitch_p, yaw_gain])
        self.limit = np.radians(gains.rate_max_deg)

    def __call__(self, R: np.ndarray, R_sp: np.ndarray) -> np.ndarray:
        q, q_sp = Rotation.from_matrix(R), Rotation.from_matrix(R_sp)
        e_z, e_z_sp = R[:, 2], R_sp[:, 2]
        axis = np.cross(e_z, e_z_sp)
        n = np.linalg.norm(axis)
        if n > 1e-6:
            tilt = Rotation.from_rotvec(axis / n * np.arctan2(n, e_z @ e_z_sp))
            q_red = tilt * q  # the current attitude with only its tilt corrected
        elif e_z @ e_z_sp > 0:
            q_red = q
        else:
            q_red = q_sp  # upside down: take the full set-point
        heading = (q_red.inv() * q_sp).as_rotvec()  # about body z
        q_sp = q_red * Rotation.from_rotvec(self.weight * heading)
        x, y, z, w = (q.inv() * q_sp).as_quat()
        e = 2.0 * (1.0 if w >= 0 else -1.0) * np.array([x, y, z])
        return np.clip(self.gain * e, -self.limit, self.limit)


class RateController:
    """Step 5: rate PID with the derivative on the measured rate and limited integral."""

    def __init__(self, gains: ControlGains) -> None:
        self.g = gains
        self.integral = np.zeros(3)
        self._prev: np.ndarray | None = None

    def __call__(
        self, rate: np.ndarray, rate_sp: np.ndarray, dt: float, saturated: bool
    ) -> np.ndarray:
        g = self.g
        err = rate_sp - rate
        d = np.zeros(3) if self._prev is None else (rate - self._prev) / dt
        self._prev = rate.copy()
        torque = np.array(g.rate_p) * err + self.integral - np.array(g.rate_d) * d
        if not saturated:
            lim = np.array(g.rate_int_lim)
            self.integral = np.clip(self.integral + np.array(g.rate_i) * err * dt, -lim, lim)
        return np.clip(torque, -1.0, 1.0)


class Mixer:
    """Step 6: normalised [roll, pitch, yaw] torque and collective thrust → rotor
    commands in [0, 1] (fractions of the maximum rotor thrust)."""

    def __init__(self, airframe: Airframe) -> None:
        B = airframe.allocation()  # rotor thrusts → [T, roll, pitch, yaw]
        M = np.linalg.pinv(B)  # [T, roll, pitch, yaw] → rotor thrusts
        rp = np.abs(M[:, 1:3]).max()
        self.roll_pitch = M[:, 1:3] / rp
        self.yaw = M[:, 3] / np.abs(M[:, 3]).max()
        self.saturated = False

    def __call__(self, torque: np.ndarray, collective: float) -> np.ndarray:
        rp = self.roll_pitch @ torque[:2]
        y = self.yaw * torque[2]
        self.saturated = False
        spread = float(np.ptp(rp + y))
        if spread > 1.0:  # roll and pitch first: give up yaw until they fit (or yaw is 0)
            self.saturated = True
            lo, hi = 0.0, 1.0
            for _ in range(12):
                k = (lo + hi) / 2
                lo, hi = (k, hi) if np.ptp(rp + k * y) <= max(1.0, np.ptp(rp)) else (lo, k)
            y = lo * y
        base = rp + y
        low, high = -base.min(), 1.0 - base.max()  # collective keeping every rotor in [0, 1]
        c = float(np.clip(collective, low, high)) if low <= high else (low + high) / 2
        self.saturated |= c != collective
        return np.clip(base + c, 0.0, 1.0)


class Controller:
    """The cascade at its rates: position/velocity every call of :meth:`position`,
    attitude and rates every call of :meth:`attitude`."""

    def __init__(self, airframe: Airframe, gains: ControlGains = ControlGains()) -> None:
        self.airframe = airframe
        self.pos = PositionController(gains, airframe.hover_thrust)
        self.att = AttitudeController(gains)
        self.rate = RateController(gains)
        self.mixer = Mixer(airframe)
        self.thrust_sp = np.array([0.0, 0.0, airframe.hover_thrust])
        self.yaw_sp = 0.0

    def position(self, sp: PositionSetpoint, pos: np.ndarray, vel: np.ndarray, dt: float) -> None:
        self.thrust_sp = self.pos(sp, pos, vel, dt)
        self.yaw_sp = sp.yaw

    def attitude(self, R: np.ndarray, rate: np.ndarray, dt: float) -> np.ndarray:
        """Rotor thrusts (N) from the attitude estimate ``R`` (body to world) and the body
        rates ``rate`` (rad/s)."""
        R_sp = attitude_setpoint(self.thrust_sp, self.yaw_sp)
        rate_sp = self.att(R, R_sp)
        torque = self.rate(rate, rate_sp, dt, self.mixer.saturated)
        collective = float(
            np.linalg.norm(self.thrust_sp)
            * (R[:, 2] @ (self.thrust_sp / max(np.linalg.norm(self.thrust_sp), 1e-9)))
        )
        u = self.mixer(torque, max(collective, 0.0))
        return u * self.airframe.max_thrust
