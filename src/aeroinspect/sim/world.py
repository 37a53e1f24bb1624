"""The vessel world as MJCF: a horizontal cylindrical pressure vessel (axis along x, from
x = 0 to ``length``, centred on y = z = 0) built from thin textured boxes, with end caps,
horizontal bars, vertical pipes and corrosion patches whose 3-D extents are known; and the
quadrotor with its stereo camera, IMU and the spotlight under it. No ambient light and no
headlight: the spotlight is the only light (SPEC.md §6)."""

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from aeroinspect.sim.vehicle import Airframe, StereoRig
from aeroinspect.textures import (
    CORROSION_CLASSES,
    corrosion_texture,
    paint_texture,
    plate_texture,
    png,
)


@dataclass(frozen=True)
class CorrosionPatch:
    """A flat rectangular patch on the shell: class, centre, unit axes ``u`` (along the
    vessel) and ``v`` (around it), half-sizes along them (m), and the inward normal."""

    name: str
    kind: str
    centre: np.ndarray
    u: np.ndarray
    v: np.ndarray
    half: tuple[float, float]
    normal: np.ndarray

    def corners(self) -> np.ndarray:
        """``(4, 3)`` world corners."""
        hu, hv = self.half
        return np.array(
            [
                self.centre + a * hu * self.u + b * hv * self.v
                for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))
            ]
        )


@dataclass(frozen=True)
class VesselConfig:
    """The vessel of SPEC.md §6 (7 m × 2.5 m × 2.5 m); ``light`` scales the spotlight
    (1.0 = the default dark level); ``texture`` scales the contrast of the shell and cap
    plates (below 1: a low-texture vessel)."""

    length: float = 7.0
    radius: float = 1.25
    segments: int = 32
    thickness: float = 0.02
    bars: tuple[tuple[float, float], ...] = ((-0.75, -0.55), (0.75, -0.55))  # (y, z) of each bar
    bar_span: tuple[float, float] = (0.8, 6.2)
    bar_half: float = 0.03
    pipes: tuple[tuple[float, float], ...] = ((5.28, -0.12), (5.28, 0.12), (5.48, 0.0))  # (x, y)
    pipe_radius: float = 0.05
    patches: int = 12
    light: float = 1.0
    texture: float = 1.0
    spot_cutoff: float = 80.0
    pipe_sides: int = 10
    seed: int = 0


@dataclass
class VesselWorld:
    xml: str
    assets: dict[str, bytes]
    patches: list[CorrosionPatch]
    config: VesselConfig
    airframe: Airframe
    rig: StereoRig


def _fmt(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def _patches(cfg: VesselConfig) -> list[CorrosionPatch]:
    """Patches spread along the shell where the missions look: sides and lower half."""
    rng = np.random.default_rng(cfg.seed + 1)
    out = []
    xs = np.linspace(1.0, cfg.length - 1.0, cfg.patches)
    for i, x in enumerate(xs):
        kind = CORROSION_CLASSES[i % len(CORROSION_CLASSES)]
        phi = float(rng.uniform(-2.4, 2.4)) if i % 3 else float(rng.choice([-1.57, 1.57]))
        hu, hv = (0.22, 0.08) if kind == "bar" else (float(rng.uniform(0.08, 0.14)),) * 2
        r = cfg.radius - cfg.thickness / 2 - 0.012
        radial = np.array([0.0, np.cos(phi), np.sin(phi)])
        tangent = np.array([0.0, -np.sin(phi), np.cos(phi)])
        centre = np.array([x + rng.uniform(-0.2, 0.2), 0.0, 0.0]) + r * radial
        out.append(
            CorrosionPatch(
                f"patch{i}", kind, centre, np.array([1.0, 0, 0]), tangent, (hu, hv), -radial
            )
        )
    return out


def _uav(air: Airframe, rig: StereoRig, start: np.ndarray, cfg: VesselConfig) -> str:
    ix, iy, iz = air.inertia
    rotors = []
    for i, (x, y) in enumerate(air.rotor_xy):
        rotors.append(f'<site name="rotor{i}" pos="{x} {y} 0.03" size="0.01"/>')
        rotors.append(
            f'<geom name="prop{i}" type="cylinder" size="0.12 0.005" pos="{x} {y} 0.04"'
            ' rgba="0.1 0.1 0.1 1" contype="0" conaffinity="0" group="2" mass="0"/>'
        )
    ox, oy, oz = rig.offset
    view = f'xyaxes="0 -1 0 0 0 1" fovy="{rig.fovy_deg:.6f}"'
    cams = (
        f'<camera name="left" pos="{ox} {oy} {oz}" {view}/>'
        f'<camera name="right" pos="{ox} {oy - rig.baseline} {oz}" {view}/>'
    )
    light = 0.54 * cfg.light  # 1.0: the default dark vessel (first frame mean grey ≈ 10)
    return f"""
    <body name="uav" pos="{_fmt(start)}">
      <freejoint name="uav"/>
      <inertial pos="0 0 0" mass="{air.mass}" diaginertia="{ix} {iy} {iz}"/>
      <geom name="uav_envelope" type="cylinder"
            size="{air.envelope_radius} {air.envelope_half_height}"
            contype="2" conaffinity="1" group="3" mass="0" rgba="1 0 0 0.2"/>
      <geom name="uav_frame" type="box" size="0.09 0.06 0.03" rgba="0.15 0.15 0.15 1"
            contype="0" conaffinity="0" group="2" mass="0"/>
      {"".join(rotors)}
      <site name="imu" pos="0 0 0" size="0.01"/>
      {cams}
      <light name="spot" pos="0.12 0 -0.05" dir="1 0 -0.08" mode="fixed" directional="false"
             cutoff="{cfg.spot_cutoff}" exponent="1" attenuation="0.2 0.0 0.35"
             diffuse="{light} {light} {light}" specular="0.1 0.1 0.1" ambient="0 0 0"
             castshadow="false"/>
    </body>"""


def build_world(
    config: VesselConfig = VesselConfig(),
    start: tuple[float, float, float] = (1.0, 0.0, 0.0),
    airframe: Airframe = Airframe(),
    rig: StereoRig = StereoRig(),
) -> VesselWorld:
    """The MJCF text, its texture assets and the corrosion patches."""
    cfg = config
    assets = {
        "plate.png": png(plate_texture(cfg.seed, contrast=cfg.texture)),
        "cap.png": png(plate_texture(cfg.seed + 7, contrast=cfg.texture)),
        "pipe.png": png(paint_texture(cfg.seed + 3)),
        "bar.png": png(paint_texture(cfg.seed + 4, rgb=(0.6, 0.55, 0.45))),
    }
    patches = _patches(cfg)
    textures = [
        '<texture name="plate" type="2d" file="plate.png"/>',
        '<texture name="cap" type="2d" file="cap.png"/>',
        '<texture name="pipe" type="2d" file="pipe.png"/>',
        '<texture name="bar" type="2d" file="bar.png"/>',
    ]
    materials = [
        '<material name="plate" texture="plate" texrepeat="0.6 0.6" texuniform="true"'
        ' specular="0.05" shininess="0.05"/>',
        '<material name="cap" texture="cap" texrepeat="0.6 0.6" texuniform="true"'
        ' specular="0.05" shininess="0.05"/>',
        '<material name="pipe" texture="pipe" texrepeat="2 2" texuniform="true" specular="0.05"'
        ' shininess="0.05"/>',
        '<material name="bar" texture="bar" texrepeat="2 2" texuniform="true" specular="0.05"'
        ' shininess="0.05"/>',
    ]
    for i, p in enumerate(patches):
        assets[f"{p.name}.png"] = png(corrosion_texture(p.kind, cfg.seed + 100 + i))
        textures.append(f'<texture name="{p.name}" type="2d" file="{p.name}.png"/>')
        materials.append(f'<material name="{p.name}" texture="{p.name}" specular="0.05"/>')
    geoms = []
    chord = 2 * cfg.radius * np.tan(np.pi / cfg.segments) * 1.02
    ex = np.array([1.0, 0.0, 0.0])
    for k in range(cfg.segments):
        phi = 2 * np.pi * k / cfg.segments
        radial = np.array([0.0, np.cos(phi), np.sin(phi)])
        tangent = np.array([0.0, -np.sin(phi), np.cos(phi)])
        geoms.append(
            _plate(f"shell{k}", cfg.length / 2 * ex + cfg.radius * radial, ex, tangent,
                   (cfg.length / 2, chord / 2, cfg.thickness / 2), "plate")
        )  # fmt: skip
    ey, ez = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    geoms.append(
        _plate("cap0", np.zeros(3), ey, ez, (cfg.radius,) * 2 + (cfg.thickness / 2,), "cap")
    )
    geoms.append(
        _plate("cap1", cfg.length * ex, ey, -ez, (cfg.radius,) * 2 + (cfg.thickness / 2,), "cap")
    )
    x0, x1 = cfg.bar_span
    for i, (y, z) in enumerate(cfg.bars):
        geoms.append(
            f'<geom name="bar{i}" type="box" size="{(x1 - x0) / 2} {cfg.bar_half} {cfg.bar_half}"'
            f' pos="{(x0 + x1) / 2} {y} {z}" material="bar"/>'
        )
    for i, (x, y) in enumerate(cfg.pipes):
        geoms += _pipe(f"pipe{i}", x, y, cfg)
    for p in patches:
        geoms.append(_plate(p.name, p.centre, p.u, p.v, (*p.half, 0.002), p.name, collide=False))
    xml = f"""<mujoco model="pressure_vessel">
  <compiler angle="radian"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <visual>
    <global offwidth="{rig.width}" offheight="{rig.height}"/>
    <headlight active="0" ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/>
    <quality shadowsize="0"/>
    <map znear="0.01" zfar="20"/>
  </visual>
  <asset>
    {"".join(textures)}
    {"".join(materials)}
  </asset>
  <worldbody>
    {"".join(geoms)}
    {_uav(airframe, rig, np.asarray(start, float), cfg)}
  </worldbody>
  <actuator>
    {_actuators(airframe)}
  </actuator>
  <sensor>
    <accelerometer name="accel" site="imu"/>
    <gyro name="gyro" site="imu"/>
  </sensor>
</mujoco>"""
    return VesselWorld(xml, assets, patches, cfg, airframe, rig)


def _plate(
    name: str,
    centre: np.ndarray,
    x_axis: np.ndarray,
    y_axis: np.ndarray,
    half: tuple[float, float, float],
    material: str,
    collide: bool = True,
) -> str:
    """A thin box whose local x, y axes are given (z = x × y is its thin direction, the
    side the texture is laid on as a plane: MuJoCo maps 2-D textures well on ±z faces)."""
    R = np.column_stack([x_axis, y_axis, np.cross(x_axis, y_axis)])
    extra = "" if collide else ' contype="0" conaffinity="0"'
    return (
        f'<geom name="{name}" type="box" size="{_fmt(half)}" pos="{_fmt(centre)}"'
        f' quat="{_fmt(_mat_to_quat(R))}" material="{material}"{extra}/>'
    )


def _pipe(name: str, x: float, y: float, cfg: VesselConfig) -> list[str]:
    """A vertical pipe from floor to ceiling as a prism of ``pipe_sides`` thin plates (a
    2-D texture wraps a plate properly, not a MuJoCo cylinder); the first face carries the
    pipe's name."""
    half = np.sqrt(cfg.radius**2 - y**2)
    n = cfg.pipe_sides
    face = 2 * cfg.pipe_radius * np.tan(np.pi / n) * 1.02
    out = []
    for k in range(n):
        phi = 2 * np.pi * k / n
        normal = np.array([np.cos(phi), np.sin(phi), 0.0])
        tangent = np.array([-np.sin(phi), np.cos(phi), 0.0])
        centre = np.array([x, y, 0.0]) + cfg.pipe_radius * normal
        label = name if k == 0 else f"{name}_{k}"
        out.append(
            _plate(label, centre, tangent, np.array([0, 0, 1.0]), (face / 2, half, 0.004), "pipe")
        )
    return out


def _actuators(air: Airframe) -> str:
    out = []
    for i, s in enumerate(air.spin):
        out.append(
            f'<general name="motor{i}" site="rotor{i}" gear="0 0 1 0 0 {-s * air.moment_ratio}"'
            f' dyntype="filter" dynprm="{air.motor_tau}"'
            f' ctrlrange="{air.min_thrust} {air.max_thrust}"'
            ' ctrllimited="true"/>'
        )
    return "".join(out)


def _mat_to_quat(R: np.ndarray) -> np.ndarray:
    """MuJoCo quaternion (w, x, y, z) of a rotation matrix."""
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])
