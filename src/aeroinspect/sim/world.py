"""The vessel world as MJCF: a horizontal cylindrical pressure vessel (axis along x, from
x = 0 to ``length``, centred on y = z = 0) built from thin textured boxes, with end caps,
horizontal bars, vertical pipes and corrosion patches whose 3-D extents are known; and the
quadrotor with its stereo camera, IMU and the spotlight under it. No ambient light and no
headlight: the spotlight is the only light (SPEC.md §6)."""

from dataclasses import dataclass, replace

import cv2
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
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)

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
class PatchSpec:
    """A corrosion patch to place on the shell: class, position along the axis (m) and
    round it (``phi``, rad; 0 is +y, π/2 the ceiling), half-sizes (m) along and round the
    shell before the in-plane rotation ``angle`` (rad), and the gain on the rust colour's
    red, green and blue (``tint``)."""

    kind: str
    x: float
    phi: float
    half: tuple[float, float]
    angle: float = 0.0
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)


LAYOUTS = ("mission", "random")
PLATES = ("unique", "tiled")  # the first is the default
# px per m of the plate texture: MuJoCo lays a uniform 2-D texture once over 2 / texrepeat
# m, so the tiled plates' 1024-px tile (texrepeat 0.6) spans 3.33 m
TEXTURE_DENSITY = 1024 * 0.6 / 2


@dataclass(frozen=True)
class VesselConfig:
    """The vessel of SPEC.md §6 (7 m × 2.5 m × 2.5 m); ``light`` scales the spotlight
    (1.0 = the default dark level); ``texture`` scales the contrast of the shell and cap
    plates (below 1: a low-texture vessel). ``layout``: where the ``patches`` lie —
    ``mission``, spread along the sides and the lower half where the missions look, or
    ``random``, anywhere on the shell with random class, size, aspect, in-plane rotation
    and rust colour (domain randomisation for training data); ``placed`` lists the
    patches explicitly instead. ``plates``: how the steel is textured — ``unique`` (the
    default), one texture unrolled over the whole shell, each plate a strip of it, and
    each cap its own (no two places alike, as on a real vessel whose plates differ in
    stains, pitting and repairs), or ``tiled``, one 3.3 m tile repeated over every shell
    plate and both caps (the vessel looks the same every 3.3 m along it and from plate to
    plate: a worst case of repetition, and the default before session 43); the same
    density and kinds of structure either way."""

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
    layout: str = "mission"
    placed: tuple[PatchSpec, ...] | None = None
    grow: tuple[tuple[int, float], ...] = ()
    add: tuple[PatchSpec, ...] = ()
    marker: tuple[int, float, float, float] | None = None  # ArUco (id, side m, y, z) on the far cap
    plates: str = PLATES[0]

    def __post_init__(self) -> None:
        if self.layout not in LAYOUTS:
            raise ValueError(f"unknown patch layout {self.layout!r}: one of {', '.join(LAYOUTS)}")
        if self.plates not in PLATES:
            raise ValueError(f"unknown plate texturing {self.plates!r}: one of {', '.join(PLATES)}")
        if any(f <= 0 for _, f in self.grow):
            raise ValueError("a patch grows by a factor > 0")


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


def patch_layout(cfg: VesselConfig) -> list[CorrosionPatch]:
    """The configured layout's patches, grown and added to (see :class:`VesselConfig`)."""
    out = _layout(cfg)
    for i, f in cfg.grow:
        if not 0 <= i < len(out):
            raise ValueError(f"no patch {i} to grow: the vessel has {len(out)}")
        hu, hv = out[i].half
        out[i] = replace(out[i], half=(hu * f, hv * f))
    out += [_placed(f"patch{len(out) + k}", spec, cfg) for k, spec in enumerate(cfg.add)]
    return out


def _layout(cfg: VesselConfig) -> list[CorrosionPatch]:
    if cfg.placed is not None:
        return [_placed(f"patch{i}", spec, cfg) for i, spec in enumerate(cfg.placed)]
    if cfg.layout == "random":
        return [_placed(f"patch{i}", spec, cfg) for i, spec in enumerate(_random_layout(cfg))]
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


def _placed(name: str, spec: PatchSpec, cfg: VesselConfig) -> CorrosionPatch:
    if spec.kind not in CORROSION_CLASSES:
        raise ValueError(f"unknown corrosion class {spec.kind!r}")
    r = cfg.radius - cfg.thickness / 2 - 0.012
    radial = np.array([0.0, np.cos(spec.phi), np.sin(spec.phi)])
    tangent = np.array([0.0, -np.sin(spec.phi), np.cos(spec.phi)])
    ex = np.array([1.0, 0.0, 0.0])
    c, s = np.cos(spec.angle), np.sin(spec.angle)
    centre = np.array([spec.x, 0.0, 0.0]) + r * radial
    return CorrosionPatch(
        name, spec.kind, centre, c * ex + s * tangent, -s * ex + c * tangent,
        spec.half, -radial, spec.tint,
    )  # fmt: skip


def texture_seed(cfg: VesselConfig, purpose: int, index: int = 0) -> int:
    """The seed of one of the vessel's random draws (``purpose``: 0 plate, 1 cap, 2 pipe,
    3 bar, 4 layout, 5 rust of patch ``index``, 6 the far cap of ``unique`` plates). The
    mission layout keeps its historical offsets of the vessel seed; the random layout
    hashes (seed, purpose, index), so that no two vessels share a texture or a layout draw
    (the offsets make neighbouring seeds share some: vessel 993's caps are vessel 1000's
    plates)."""
    if cfg.layout == "mission" and cfg.placed is None:
        return cfg.seed + (0, 7, 3, 4, 1, 100 + index, 9)[purpose]
    return int(np.random.SeedSequence([cfg.seed, purpose, index]).generate_state(1)[0])


def _random_layout(cfg: VesselConfig) -> list[PatchSpec]:
    """``cfg.patches`` patches anywhere on the shell, none overlapping another: class
    uniform; half-size 4–18 cm (``bar`` 0.2–0.45 as wide as long, the others 0.6–1.4; a
    larger flat patch would reach behind the next of the shell's flat plates), a ``bar``
    up to 30 cm long (as long as the mission layout's, 22 cm) but then, longer than a
    plate's half-width, laid along the plate (within ±18° of the axis); any in-plane
    rotation; the rust 0.6–1.4 as bright, its red, green and blue each ±20 % on top (from
    orange to dark brown)."""
    rng = np.random.default_rng(texture_seed(cfg, 4))
    specs: list[PatchSpec] = []
    for _ in range(50 * cfg.patches):
        if len(specs) == cfg.patches:
            break
        kind = str(rng.choice(CORROSION_CLASSES))
        hu = float(rng.uniform(0.04, 0.18))
        hv = hu * float(rng.uniform(0.2, 0.45) if kind == "bar" else rng.uniform(0.6, 1.4))
        x = float(rng.uniform(0.3 + hu, cfg.length - 0.3 - hu))
        phi = float(rng.uniform(-np.pi, np.pi))
        angle = float(rng.uniform(-np.pi, np.pi))
        gain = float(rng.uniform(0.6, 1.4)) * rng.uniform(0.8, 1.2, 3)
        if kind == "bar":  # the same draws stretched: the other patches keep their layout
            longer = 0.04 + (hu - 0.04) * (0.30 - 0.04) / (0.18 - 0.04)
            hu, hv = longer, hv * longer / hu  # the same aspect
            half_plate = np.pi * cfg.radius / cfg.segments
            if hu > half_plate:
                angle = float(angle / 10 + (np.pi if angle > 0 else 0.0))  # ±18° of x
        spec = PatchSpec(kind, x, phi, (hu, hv), angle, tuple(float(g) for g in gain))
        arc = lambda a, b: abs(np.angle(np.exp(1j * (a - b)))) * cfg.radius  # noqa: E731
        if all(
            np.hypot(spec.x - o.x, arc(spec.phi, o.phi)) > np.hypot(*spec.half) + np.hypot(*o.half)
            for o in specs
        ):
            specs.append(spec)
    return specs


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
    chord = 2 * cfg.radius * np.tan(np.pi / cfg.segments) * 1.02
    assets: dict[str, bytes] = {}
    textures: list[str] = []
    materials: list[str] = []
    steel = ' specular="0.05" shininess="0.05"/>'

    def textured(name: str, attributes: str) -> None:  # a texture from name.png, its material
        textures.append(f'<texture name="{name}" type="2d" file="{name}.png"/>')
        materials.append(f'<material name="{name}" texture="{name}"' + attributes)

    if cfg.plates == "tiled":
        shell_materials = ["plate"] * cfg.segments
        cap_materials = ["cap", "cap"]
        assets["plate.png"] = png(plate_texture(texture_seed(cfg, 0), contrast=cfg.texture))
        assets["cap.png"] = png(plate_texture(texture_seed(cfg, 1), contrast=cfg.texture))
        for name in ("plate", "cap"):
            textured(name, ' texrepeat="0.6 0.6" texuniform="true"' + steel)
    else:  # each texture laid once over its whole plate, at the tiled texture's density
        rows, cols = max(8, round(chord * TEXTURE_DENSITY)), round(cfg.length * TEXTURE_DENSITY)
        shell = plate_texture(texture_seed(cfg, 0), (cfg.segments * rows, cols), cfg.texture)
        side = round(2 * cfg.radius * TEXTURE_DENSITY)
        images = {f"shell{k}": shell[k * rows : (k + 1) * rows] for k in range(cfg.segments)}
        for k, purpose in enumerate((1, 6)):
            images[f"cap{k}"] = plate_texture(texture_seed(cfg, purpose), side, cfg.texture)
        for name, image in images.items():
            assets[f"{name}.png"] = png(image)
            textured(name, ' texrepeat="1 1" texuniform="false"' + steel)
        shell_materials = [f"shell{k}" for k in range(cfg.segments)]
        cap_materials = ["cap0", "cap1"]
    assets["pipe.png"] = png(paint_texture(texture_seed(cfg, 2)))
    assets["bar.png"] = png(paint_texture(texture_seed(cfg, 3), rgb=(0.6, 0.55, 0.45)))
    for name in ("pipe", "bar"):
        textured(name, ' texrepeat="2 2" texuniform="true"' + steel)
    patches = patch_layout(cfg)
    for i, p in enumerate(patches):
        rust = corrosion_texture(p.kind, texture_seed(cfg, 5, i))
        if p.tint != (1.0, 1.0, 1.0):
            rust = np.clip(rust * np.asarray(p.tint), 0, 255).astype(np.uint8)
        assets[f"{p.name}.png"] = png(rust)
        textured(p.name, ' specular="0.05"/>')
    geoms = []
    ex = np.array([1.0, 0.0, 0.0])
    for k in range(cfg.segments):
        phi = 2 * np.pi * k / cfg.segments
        radial = np.array([0.0, np.cos(phi), np.sin(phi)])
        tangent = np.array([0.0, -np.sin(phi), np.cos(phi)])
        geoms.append(
            _plate(f"shell{k}", cfg.length / 2 * ex + cfg.radius * radial, ex, tangent,
                   (cfg.length / 2, chord / 2, cfg.thickness / 2), shell_materials[k])
        )  # fmt: skip
    ey, ez = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    half = (cfg.radius,) * 2 + (cfg.thickness / 2,)
    geoms.append(_plate("cap0", np.zeros(3), ey, ez, half, cap_materials[0]))
    geoms.append(_plate("cap1", cfg.length * ex, ey, -ez, half, cap_materials[1]))
    x0, x1 = cfg.bar_span
    for i, (y, z) in enumerate(cfg.bars):
        geoms.append(
            f'<geom name="bar{i}" type="box" size="{(x1 - x0) / 2} {cfg.bar_half} {cfg.bar_half}"'
            f' pos="{(x0 + x1) / 2} {y} {z}" material="bar" group="1"/>'
        )
    for i, (x, y) in enumerate(cfg.pipes):
        geoms += _pipe(f"pipe{i}", x, y, cfg)
    for p in patches:
        geoms.append(_plate(p.name, p.centre, p.u, p.v, (*p.half, 0.002), p.name, collide=False))
    if cfg.marker is not None:
        assets["marker.png"] = png(_marker_texture(cfg.marker[0]))
        textures.append('<texture name="marker" type="2d" file="marker.png"/>')
        materials.append('<material name="marker" texture="marker" specular="0.05"/>')
        T = marker_pose(cfg)
        half = cfg.marker[1] * MARKER_MARGIN / 2
        geoms.append(_plate("marker", T[:3, 3], T[:3, 0], T[:3, 1], (half, half, 0.002),
                            "marker", collide=False))  # fmt: skip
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


MARKER_DICTIONARY = "DICT_4X4_50"
MARKER_MARGIN = 1.5  # the white plate's side / the marker's (a quiet zone a quarter wide)


def marker_pose(cfg: VesselConfig) -> np.ndarray:
    """The ArUco marker's pose in the vessel (4×4, OpenCV's marker frame: x to the right
    and y up as a camera looking down the vessel sees it, z towards that camera), on the
    far end cap at (y, z) of ``cfg.marker``."""
    if cfg.marker is None:
        raise ValueError("the vessel has no marker")
    _, _, y, z = cfg.marker
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])
    T[:3, 3] = [cfg.length - cfg.thickness / 2 - 0.004, y, z]
    return T


def _marker_texture(marker_id: int, px: int = 240) -> np.ndarray:
    """The marker (DICT_4X4_50) on a white plate ``MARKER_MARGIN`` times its side, RGB."""
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, MARKER_DICTIONARY))
    code = cv2.aruco.generateImageMarker(dictionary, marker_id, px)
    side = int(round(px * MARKER_MARGIN))
    plate = np.full((side, side), 255, np.uint8)
    o = (side - px) // 2
    plate[o : o + px, o : o + px] = code
    return np.repeat(plate[:, :, None], 3, axis=2)


def _plate(
    name: str,
    centre: np.ndarray,
    x_axis: np.ndarray,
    y_axis: np.ndarray,
    half: tuple[float, float, float],
    material: str,
    collide: bool = True,
    group: int = 0,
) -> str:
    """A thin box whose local x, y axes are given (z = x × y is its thin direction, the
    side the texture is laid on as a plane: MuJoCo maps 2-D textures well on ±z faces).
    ``group``: its geom group (pipes and bars are in 1, so that a render can leave out
    what stands in front of the walls)."""
    R = np.column_stack([x_axis, y_axis, np.cross(x_axis, y_axis)])
    extra = "" if collide else ' contype="0" conaffinity="0"'
    extra += f' group="{group}"' if group else ""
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
        size = (face / 2, half, 0.004)
        out.append(_plate(label, centre, tangent, np.array([0, 0, 1.0]), size, "pipe", group=1))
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


def wall_surface(cfg: VesselConfig, cell: float = 0.1):
    """The vessel's inner surface as coverage samples about ``cell`` apart: the shell
    (charted unrolled: x along the axis, arc length round it from the +y wall, towards the
    top) and the two end caps (charted in y, z), normals pointing inwards."""
    from aeroinspect.coverage import Surface

    r = cfg.radius - cfg.thickness / 2
    nx = max(1, int(round(cfg.length / cell)))
    na = max(8, int(round(2 * np.pi * r / cell)))
    x = (np.arange(nx) + 0.5) * cfg.length / nx
    ang = (np.arange(na) + 0.5) * 2 * np.pi / na - np.pi
    X, A = np.meshgrid(x, ang, indexing="ij")
    X, A = X.ravel(), A.ravel()
    radial = np.stack([np.zeros_like(A), np.cos(A), np.sin(A)], 1)
    shell = np.column_stack([X, r * radial[:, 1], r * radial[:, 2]])
    parts = [(shell, -radial, np.full(len(X), (cfg.length / nx) * (2 * np.pi * r / na)),
              np.zeros(len(X), int), np.column_stack([X, A * r]))]  # fmt: skip
    g = np.arange(-r, r, cell) + cell / 2
    Y, Z = (v.ravel() for v in np.meshgrid(g, g, indexing="ij"))
    disc = np.hypot(Y, Z) <= r
    Y, Z = Y[disc], Z[disc]
    for k, (x0, nxs) in enumerate(
        ((cfg.thickness / 2, 1.0), (cfg.length - cfg.thickness / 2, -1.0))
    ):
        pts = np.column_stack([np.full(len(Y), x0), Y, Z])
        normals = np.tile([nxs, 0.0, 0.0], (len(Y), 1))
        parts.append((pts, normals, np.full(len(Y), cell * cell), np.full(len(Y), k + 1),
                      np.column_stack([Y, Z])))  # fmt: skip
    cols = [np.concatenate([p[i] for p in parts]) for i in range(5)]
    return Surface(*cols, charts=("shell (unrolled)", "cap x = 0", f"cap x = {cfg.length:g} m"))
