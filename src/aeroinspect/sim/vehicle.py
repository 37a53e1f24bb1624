"""The airframe: an Iris-class quadrotor (the PX4 SITL Iris' numbers) and its stereo rig.

Rotor i at ``rotor_xy[i]`` (body frame: x forward, y left, z up) spins in direction
``spin[i]`` (+1 counter-clockwise seen from above); thrust T = k_f ω², drag torque
Q = k_m ω² = (k_m / k_f) T about the rotor axis, against the spin. Motors follow their
command with a first-order lag of ``motor_tau`` s. ω is limited to [ω_min, ω_max].
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Airframe:
    mass: float = 1.5  # kg
    inertia: tuple[float, float, float] = (0.029125, 0.029125, 0.055225)  # kg m²
    rotor_xy: tuple[tuple[float, float], ...] = (
        (0.13, -0.22),
        (-0.13, 0.2),
        (0.13, 0.22),
        (-0.13, -0.2),
    )
    spin: tuple[int, ...] = (1, 1, -1, -1)  # PX4 quad-x: front-right and rear-left CCW
    k_f: float = 5.84e-6  # N / (rad/s)²
    moment_ratio: float = 0.06  # k_m / k_f (m)
    omega_min: float = 100.0  # rad/s (idle)
    omega_max: float = 1100.0
    motor_tau: float = 0.0125  # s
    envelope_radius: float = 0.35  # collision envelope: arms and props (m)
    envelope_half_height: float = 0.06

    @property
    def max_thrust(self) -> float:
        """Per rotor (N)."""
        return self.k_f * self.omega_max**2

    @property
    def min_thrust(self) -> float:
        return self.k_f * self.omega_min**2

    @property
    def hover_thrust(self) -> float:
        """Collective thrust at hover as a fraction of the maximum (PX4's MPC_THR_HOVER)."""
        return self.mass * 9.81 / (4 * self.max_thrust)

    def allocation(self) -> np.ndarray:
        """``(4, 4)`` map from rotor thrusts (N) to [collective thrust, roll, pitch, yaw
        torque] (N, N m) in the body frame."""
        A = np.zeros((4, 4))
        for i, ((x, y), s) in enumerate(zip(self.rotor_xy, self.spin, strict=True)):
            A[:, i] = [1.0, y, -x, -s * self.moment_ratio]
        return A


@dataclass(frozen=True)
class StereoRig:
    """The forward stereo camera (SPEC.md §6): 752×480, f = 376 px, principal point at the
    image centre, 5 cm baseline, 20 Hz; ``offset`` of the left camera in the body frame."""

    width: int = 752
    height: int = 480
    focal: float = 376.0
    baseline: float = 0.05
    rate: float = 20.0
    offset: tuple[float, float, float] = (0.16, 0.025, 0.0)

    @property
    def fovy_deg(self) -> float:
        return float(np.degrees(2 * np.arctan(self.height / 2 / self.focal)))

    @property
    def cx(self) -> float:
        """Principal point in OpenCV's convention (pixel centres at integers): MuJoCo's
        optical axis passes through the centre of the image, between pixels."""
        return self.width / 2 - 0.5

    @property
    def cy(self) -> float:
        return self.height / 2 - 0.5

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.focal, 0, self.cx], [0, self.focal, self.cy], [0, 0, 1.0]])

    def T_body_cam(self, right: bool = False) -> np.ndarray:
        """Pose of the left (or right) camera in the body frame; camera axes as OpenCV's
        (x right, y down, z forward)."""
        T = np.eye(4)
        T[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)  # columns: x, y, z
        T[:3, 3] = self.offset
        if right:
            T[1, 3] -= self.baseline
        return T
