"""The simulated IMU and a small estimator fusing it with the VO (PX4's EKF's role).

IMU: MuJoCo's accelerometer (specific force) and gyro at the body centre, with white
noise and a constant bias per axis (seeded).

Estimator: attitude by integrating the gyro, pulled towards each VO attitude with gain
``k_att`` (the gyro bias learns from the same correction); position, velocity and an
accelerometer bias per world axis in a linear Kalman filter, predicted with the rotated
specific force and updated with each VO position. Nothing here reads the true state.

A VO pose that arrives late (the VO's compute time) is fused at the time its frame was
taken, as PX4's EKF2 fuses external vision on its delayed horizon (``EKF2_EV_DELAY``):
the state after the last prediction before that time is restored, updated, and the IMU
samples since are predicted again (:meth:`Estimator.update` with ``at``).
"""

from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

G = np.array([0.0, 0.0, 9.81])
# each axis's initial (position, velocity, accelerometer bias) covariance, as at take-off
P0 = np.diag([1e-4, 1e-4, 0.01])


@dataclass(frozen=True)
class ImuNoise:
    accel_sigma: float = 0.03  # m/s² per sample
    gyro_sigma: float = 0.003  # rad/s per sample
    accel_bias: float = 0.05  # m/s², σ of the constant bias
    gyro_bias: float = 0.003  # rad/s, σ of the constant bias


class Imu:
    def __init__(self, noise: ImuNoise = ImuNoise(), seed: int = 0) -> None:
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.accel_bias = self.rng.normal(0.0, noise.accel_bias, 3)
        self.gyro_bias = self.rng.normal(0.0, noise.gyro_bias, 3)

    def __call__(self, accel: np.ndarray, gyro: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Measured (specific force, body rates) from the true ones."""
        n = self.noise
        a = accel + self.accel_bias + self.rng.normal(0.0, n.accel_sigma, 3)
        w = gyro + self.gyro_bias + self.rng.normal(0.0, n.gyro_sigma, 3)
        return a, w


@dataclass(frozen=True)
class EstimatorConfig:
    k_att: float = 0.3  # share of the VO attitude error corrected per update
    k_gyro_bias: float = 0.05  # share of it fed to the gyro bias (per second of update gap)
    accel_psd: float = 0.05  # (m/s²)² s, process noise of the acceleration
    bias_psd: float = 1e-4  # (m/s²)² / s, random walk of the accelerometer bias
    vo_sigma: float = 0.01  # m, σ of a VO position
    horizon: float = 1.0  # s of IMU history kept for late VO poses


class Estimator:
    """State: R (body to world), p, v, accelerometer bias b (world); gyro bias."""

    def __init__(self, T_wb: np.ndarray, config: EstimatorConfig = EstimatorConfig()) -> None:
        self.cfg = config
        self.R = T_wb[:3, :3].copy()
        self.x = np.zeros((3, 3))  # per axis: p, v, b
        self.x[:, 0] = T_wb[:3, 3]
        self.P = np.tile(P0, (3, 1, 1))
        self.gyro_bias = np.zeros(3)
        self.rate = np.zeros(3)
        self._clock = 0.0  # the time of the next IMU sample
        # per prediction: (its sample's time, accel, gyro, dt, the state after it)
        self._history: deque[tuple[float, np.ndarray, np.ndarray, float, tuple]] = deque()

    def _state(self) -> tuple:
        return (self.R.copy(), self.x.copy(), self.P.copy(),
                self.gyro_bias.copy(), self.rate.copy())  # fmt: skip

    def _restore(self, state: tuple) -> None:
        R, x, P, bias, rate = state
        self.R, self.x, self.P = R.copy(), x.copy(), P.copy()
        self.gyro_bias, self.rate = bias.copy(), rate.copy()

    @property
    def position(self) -> np.ndarray:
        return self.x[:, 0].copy()

    @property
    def velocity(self) -> np.ndarray:
        return self.x[:, 1].copy()

    def pose(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.R, self.x[:, 0]
        return T

    def predict(self, accel: np.ndarray, gyro: np.ndarray, dt: float) -> None:
        """Propagate with one IMU sample (specific force, body rates) over ``dt``; the
        samples are taken ``dt`` apart from time 0."""
        sampled = self._clock
        self._propagate(accel, gyro, dt)
        self._clock += dt
        self._history.append((sampled, accel, gyro, dt, self._state()))
        while self._history and self._history[0][0] < sampled - self.cfg.horizon:
            self._history.popleft()

    def _propagate(self, accel: np.ndarray, gyro: np.ndarray, dt: float) -> None:
        self.rate = gyro - self.gyro_bias
        self.R = self.R @ Rotation.from_rotvec(self.rate * dt).as_matrix()
        a_world = self.R @ accel - G
        F = np.array([[1.0, dt, -0.5 * dt * dt], [0.0, 1.0, -dt], [0.0, 0.0, 1.0]])
        q = self.cfg.accel_psd
        Q = np.array([[dt**3 / 3, dt**2 / 2, 0.0], [dt**2 / 2, dt, 0.0], [0.0, 0.0, 0.0]]) * q
        Q[2, 2] = self.cfg.bias_psd * dt
        for k in range(3):
            p, v, b = self.x[k]
            a = a_world[k] - b
            self.x[k] = [p + v * dt + 0.5 * a * dt * dt, v + a * dt, b]
            self.P[k] = F @ self.P[k] @ F.T + Q

    def reset(self, T_wb: np.ndarray) -> None:
        """Start from a pose (its velocity zero, the covariances as at take-off), as PX4's
        EKF2 resets its position to the first external-vision fix; the IMU history is
        dropped, so no later pose is fused before it."""
        self.R = T_wb[:3, :3].copy()
        self.x[:, 0], self.x[:, 1] = T_wb[:3, 3], 0.0
        self.P = np.tile(P0, (3, 1, 1))
        self._history.clear()

    def update(self, T_wb_vo: np.ndarray, gap: float, at: float | None = None) -> None:
        """Fuse one VO body pose; ``gap``: seconds between it and the previous VO pose;
        ``at``: the time the pose is of (None: now): it is fused into the state after the
        last IMU sample taken by then, and the samples after it are predicted again. A
        pose older than the kept IMU history is fused now."""
        history = self._history
        if at is None or not history or at >= history[-1][0] - 1e-9:
            self._fuse(T_wb_vo, gap)
            return
        earlier = sum(h[0] <= at + 1e-9 for h in history)
        if earlier == 0:  # older than the horizon
            self._fuse(T_wb_vo, gap)
            return
        self._restore(history[earlier - 1][4])
        self._fuse(T_wb_vo, gap)
        for k in range(earlier, len(history)):
            sampled, accel, gyro, dt, _ = history[k]
            self._propagate(accel, gyro, dt)
            history[k] = (sampled, accel, gyro, dt, self._state())

    def _fuse(self, T_wb_vo: np.ndarray, gap: float) -> None:
        H = np.array([1.0, 0.0, 0.0])
        r2 = self.cfg.vo_sigma**2
        for k in range(3):
            S = H @ self.P[k] @ H + r2
            K = self.P[k] @ H / S
            self.x[k] += K * (T_wb_vo[k, 3] - self.x[k, 0])
            self.P[k] = (np.eye(3) - np.outer(K, H)) @ self.P[k]
        err = Rotation.from_matrix(self.R.T @ T_wb_vo[:3, :3]).as_rotvec()  # body frame
        self.R = self.R @ Rotation.from_rotvec(self.cfg.k_att * err).as_matrix()
        if gap > 0:
            self.gyro_bias -= self.cfg.k_gyro_bias * err / gap
