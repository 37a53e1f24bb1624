"""Detector training data from the simulator: views of randomised vessels, labelled from
the patches the world knows (``aeroinspect sim dataset``).

Each vessel seed builds a vessel with a random patch layout (:class:`VesselConfig`'s
``random`` layout: class, size, aspect, rotation, rust colour) and random plate texture
contrast; each view places the camera in front of a patch (most views, the patch anywhere
in the frame or cut off by its edge) or anywhere in the vessel (views with few or no
patches, which teach the detector what is not corrosion), under a random spotlight level
(log-uniform: as many views from ×0.6 to ×1.9 the dark default as from ×1.9 to ×6), with
sensor noise, blur and motion blur — each of the three applied with probability
``effects``, so that half the views are as sharp and clean as the simulator's own frames —
and enhanced as the front end enhances the frames the detector sees onboard.

Labels come from MuJoCo's segmentation: a patch's box is the box of its *visible* pixels.
A second segmentation without the pipes, the bars and the UAV's own geoms gives the pixels
the patch would cover unoccluded within the frame; a patch less than ``min_visible`` of
which is visible there is left unlabelled (occluded), as is one whose visible box is
smaller than ``min_side`` pixels. A patch cut off by the frame's edge is labelled with
VOC's ``truncated`` flag.

Vessel seeds 1000–1099 are reserved for evaluation (:data:`HELD_OUT`): a training dataset
never uses them and a held-out one uses only them."""

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from aeroinspect.datasets.media import write_image
from aeroinspect.detect.data import write_labels
from aeroinspect.enhance import enhance
from aeroinspect.errors import ConfigError
from aeroinspect.sim.scene import Simulation
from aeroinspect.sim.world import PLATES, CorrosionPatch, VesselConfig
from aeroinspect.textures import CORROSION_CLASSES

HELD_OUT = range(1000, 1100)  # vessel seeds kept for evaluation


@dataclass(frozen=True)
class Label:
    """One patch labelled in a view: its index in the world, class, box of its visible
    pixels (x1, y1, x2, y2; pixel edges), the share of its in-frame pixels that is
    visible, and whether the frame's edge cuts it off."""

    index: int
    kind: str
    box: tuple[float, float, float, float]
    visible: float
    truncated: bool


@dataclass(frozen=True)
class DatasetConfig:
    """``vessels`` seeds from ``first_seed``, ``views`` per vessel; ``patches`` per
    vessel; ``aimed``: share of views placed in front of a patch; distances (m) to it;
    spotlight gain range (× the default dark level), drawn log-uniform (``light_log``;
    False: uniform, as before session 46, when 7 % of the views were as dark as a flight
    at the default light 1); noise σ (grey levels), blur σ (px) and motion-blur length
    (px) ranges, each effect applied with probability ``effects`` (1: always, as before
    session 46, when the classifier learned bars from blurred views and named the sharp
    bars of a flight nubby); ``enhancer``: the enhancement the detector's
    input gets onboard (``identity``: none); ``width``: the written images' width (the
    camera's 752 × 480 scaled; the detector letterboxes to its input anyway); ``plates``:
    the plate texturings (``VesselConfig.plates``) each vessel's is drawn from, on a stream
    of its own (``("tiled",)``, ``effects=1`` and ``light_log=False`` write the views of
    the datasets before session 43 exactly)."""

    vessels: int = 40
    views: int = 50
    first_seed: int = 0
    patches: int = 14
    aimed: float = 0.85
    distance: tuple[float, float] = (0.35, 2.5)
    light: tuple[float, float] = (0.6, 6.0)
    noise: tuple[float, float] = (0.0, 4.0)
    blur: tuple[float, float] = (0.0, 1.2)
    motion_blur: tuple[float, float] = (0.0, 9.0)
    effects: float = 0.5
    light_log: bool = True
    enhancer: str = "afe"
    width: int = 376
    min_visible: float = 0.5
    min_side: float = 10.0
    val_share: float = 0.1
    held_out: bool = False
    plates: tuple[str, ...] = PLATES

    @property
    def seeds(self) -> tuple[int, ...]:
        return tuple(range(self.first_seed, self.first_seed + self.vessels))

    def __post_init__(self) -> None:
        if self.vessels < 1 or self.views < 1:
            raise ConfigError("a dataset needs at least one vessel and one view a vessel")
        if not self.plates or any(p not in PLATES for p in self.plates):
            raise ConfigError(f"plates are drawn from {', '.join(PLATES)}, got {self.plates}")
        if not 0.0 <= self.effects <= 1.0:
            raise ConfigError(f"effects is a probability in [0, 1], got {self.effects}")
        if not 0 < self.light[0] <= self.light[1]:
            raise ConfigError(f"light is a range of positive gains, got {self.light}")
        if self.first_seed < 0:
            raise ConfigError(f"vessel seeds are ≥ 0, got {self.first_seed}")
        seeds = self.seeds
        reserved = [s for s in seeds if s in HELD_OUT]
        if self.held_out and len(reserved) != len(seeds):
            raise ConfigError(
                f"a held-out dataset uses only the reserved vessel seeds {HELD_OUT.start}–"
                f"{HELD_OUT.stop - 1}; seeds {seeds[0]}–{seeds[-1]} are not all among them"
            )
        if not self.held_out and reserved:
            raise ConfigError(
                f"vessel seeds {HELD_OUT.start}–{HELD_OUT.stop - 1} are reserved for evaluation;"
                f" seeds {seeds[0]}–{seeds[-1]} include {reserved[0]} (use --held-out for a"
                " test split of them)"
            )


def label_view(sim: Simulation, min_visible: float = 0.5, min_side: float = 10.0) -> list[Label]:
    """The patches the left camera sees in the simulation's current state (see the
    module's docstring for the rules)."""
    seg = sim.camera.segmentation(sim.data)
    clear = sim.camera.segmentation(sim.data, hide=(1, 2))
    h, w = seg.shape
    out = []
    for i, patch in enumerate(sim.world.patches):
        gid = sim.model.geom(patch.name).id
        inside = clear == gid
        n_inside = int(inside.sum())
        if n_inside == 0:
            continue
        shown = seg == gid
        visible = float(shown.sum()) / n_inside
        ys, xs = np.nonzero(shown)
        if visible < min_visible or len(xs) == 0:
            continue
        box = (float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1))
        if min(box[2] - box[0], box[3] - box[1]) < min_side:
            continue
        iy, ix = np.nonzero(inside)
        truncated = bool(ix.min() == 0 or iy.min() == 0 or ix.max() == w - 1 or iy.max() == h - 1)
        truncated = truncated or _behind(sim, patch)
        out.append(Label(i, patch.kind, box, visible, truncated))
    return out


def _behind(sim: Simulation, patch: CorrosionPatch) -> bool:
    """Whether a corner of the patch lies behind the camera (cut off by the image plane)."""
    T_cw = np.linalg.inv(sim.camera_pose())
    z = patch.corners() @ T_cw[2, :3] + T_cw[2, 3]
    return bool(np.any(z <= 0.01))


def _look_at(eye: np.ndarray, target: np.ndarray, roll: float) -> np.ndarray:
    """Camera-to-world pose (OpenCV axes: z forward, y down) at ``eye`` looking at
    ``target``, rolled by ``roll`` rad about its axis."""
    z = target - eye
    z /= np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.95 else np.array([1.0, 0.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.column_stack([x, y, z]) @ Rotation.from_rotvec([0, 0, roll]).as_matrix()
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, eye
    return T


def _inside(cfg: VesselConfig, p: np.ndarray, margin: float = 0.2) -> np.ndarray:
    """``p`` moved inside the vessel, ``margin`` from its shell and end caps."""
    q = p.copy()
    q[0] = np.clip(q[0], margin, cfg.length - margin)
    r = np.hypot(q[1], q[2])
    limit = cfg.radius - margin
    if r > limit:
        q[1:] *= limit / r
    return q


def camera_pose(
    rng: np.random.Generator, cfg: VesselConfig, patches: list[CorrosionPatch], dc: DatasetConfig
) -> np.ndarray:
    """A random camera pose for one view: aimed at a patch (the patch's centre anywhere
    up to ~1.2 half-fields from the image centre, so some are cut off) or anywhere."""
    if patches and rng.random() < dc.aimed:
        p = patches[int(rng.integers(len(patches)))]
        d = float(rng.uniform(*dc.distance))
        side = rng.normal(0.0, 0.35, 2) * d  # off the patch's normal
        eye = _inside(cfg, p.centre + d * p.normal + side[0] * p.u + side[1] * p.v)
        to = p.centre - eye
        dist = float(np.linalg.norm(to))
        # aim off the centre: up to ~the half field of view at that distance
        aim = p.centre + rng.uniform(-0.6, 0.6, 3) * dist * np.array([0.9, 0.9, 0.6])
        return _look_at(eye, aim, float(rng.uniform(-0.5, 0.5)))
    r, phi = (cfg.radius - 0.3) * np.sqrt(rng.random()), rng.uniform(0, 2 * np.pi)
    eye = np.array([rng.uniform(0.4, cfg.length - 0.4), r * np.cos(phi), r * np.sin(phi)])
    return _look_at(eye, eye + rng.normal(size=3), float(rng.uniform(-0.5, 0.5)))


def _motion_blur(image: np.ndarray, length: float, angle: float) -> np.ndarray:
    n = int(round(length))
    if n < 2:
        return image
    kernel = np.zeros((n, n), np.float32)
    c = (n - 1) / 2
    dx, dy = np.cos(angle) * c, np.sin(angle) * c
    cv2.line(kernel, (round(c - dx), round(c - dy)), (round(c + dx), round(c + dy)), 1.0, 1)
    return cv2.filter2D(image, -1, kernel / kernel.sum())


def degrade(rng: np.random.Generator, bgr: np.ndarray, dc: DatasetConfig) -> np.ndarray:
    """The sensor's effects on a colour frame: motion blur (random direction), Gaussian
    blur and Gaussian noise, each applied with probability ``dc.effects`` and then drawn
    from its range."""

    def applied() -> bool:  # no draw when every effect applies: the old views exactly
        return dc.effects >= 1 or bool(rng.random() < dc.effects)

    out = bgr
    if applied():
        length = float(rng.uniform(*dc.motion_blur))
        out = _motion_blur(out, length, float(rng.uniform(0, np.pi)))
    blur = float(rng.uniform(*dc.blur)) if applied() else 0.0
    if blur > 0.05:
        out = cv2.GaussianBlur(out, (0, 0), blur)
    noise = float(rng.uniform(*dc.noise)) if applied() else 0.0
    if noise > 0:
        out = np.clip(np.rint(out + rng.normal(0.0, noise, out.shape)), 0, 255).astype(np.uint8)
    return out


def light_gain(rng: np.random.Generator, dc: DatasetConfig) -> float:
    """A view's spotlight gain, drawn from ``dc.light`` (one draw either way)."""
    if dc.light_log:
        lo, hi = np.log(dc.light)
        return float(np.exp(rng.uniform(lo, hi)))
    return float(rng.uniform(*dc.light))


def plating(dc: DatasetConfig, seed: int) -> str:
    """Vessel ``seed``'s plate texturing, drawn from ``dc.plates`` on its own stream."""
    return dc.plates[int(np.random.default_rng([seed, 8]).integers(len(dc.plates)))]


def views(dc: DatasetConfig, seed: int) -> Iterator[tuple[np.ndarray, list[Label]]]:
    """One vessel's ``dc.views`` views: the enhanced BGR image (at the camera's size)
    and its labels."""
    rng = np.random.default_rng([seed, 7])
    texture = float(rng.uniform(0.5, 1.3))
    vessel = VesselConfig(seed=seed, layout="random", patches=dc.patches, texture=texture,
                          plates=plating(dc, seed))  # fmt: skip
    with Simulation(vessel) as sim:
        spot = sim.model.light("spot").id
        base = sim.model.light_diffuse[spot].copy()
        T_cam_body = np.linalg.inv(sim.world.rig.T_body_cam())
        for _ in range(dc.views):
            T_wc = camera_pose(rng, vessel, sim.world.patches, dc)
            sim.set_pose(T_wc @ T_cam_body)
            sim.model.light_diffuse[spot] = base * light_gain(rng, dc)
            rgb = sim.camera.colour(sim.data)
            labels = label_view(sim, dc.min_visible, dc.min_side)
            bgr = degrade(rng, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), dc)
            yield enhance(bgr, dc.enhancer), labels


def write_dataset(
    root: Path, dc: DatasetConfig, progress: Callable[[int], None] | None = None
) -> Path:
    """Write the views under ``root`` (images/<split>, YOLO labels/<split>, VOC
    annotations/<split>), the dataset YAML ``data.yaml`` and ``labels.csv`` (one row a
    label, with its visibility); returns the YAML. Splits by vessel: the last
    ``val_share`` of the vessels (at least one when there are two or more) are ``val``;
    a held-out dataset is all ``test``."""
    names = tuple(CORROSION_CLASSES)
    if dc.held_out:
        split_of = dict.fromkeys(dc.seeds, "test")
    else:
        n_val = max(1, round(dc.val_share * len(dc.seeds))) if len(dc.seeds) > 1 else 0
        split_of = {s: ("val" if k >= len(dc.seeds) - n_val else "train")
                    for k, s in enumerate(dc.seeds)}  # fmt: skip
    rows = ["image,split,vessel,patch,class,x1,y1,x2,y2,visible,truncated"]
    counts = dict.fromkeys(names, 0)
    for seed in dc.seeds:
        split = split_of[seed]
        for k, (image, labels) in enumerate(views(dc, seed)):
            name = f"v{seed:04d}_{k:04d}"
            h, w = image.shape[:2]
            size = (dc.width, round(h * dc.width / w))
            small = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
            write_image(root / "images" / split / f"{name}.png", small)
            scale = np.array([size[0] / w, size[1] / h] * 2)
            boxes = [(names.index(lb.kind), *(scale * np.asarray(lb.box))) for lb in labels]
            write_labels(root, split, name, f"{name}.png", size, boxes, names,
                         [lb.truncated for lb in labels])  # fmt: skip
            for lb, box in zip(labels, boxes, strict=True):
                counts[lb.kind] += 1
                rows.append(
                    f"{name},{split},{seed},{lb.index},{lb.kind},"
                    + ",".join(f"{v:.1f}" for v in box[1:])
                    + f",{lb.visible:.3f},{int(lb.truncated)}"
                )
            if progress is not None:
                progress(1)
    (root / "labels.csv").write_text("\n".join(rows) + "\n")
    spec = {"path": ".", "names": list(names)}
    spec |= {s: f"images/{s}" for s in ("train", "val", "test") if s in split_of.values()}
    path = root / "data.yaml"
    header = (
        f"# aeroinspect sim dataset: vessel seeds {dc.seeds[0]}–{dc.seeds[-1]}, {dc.views} views"
        f" each, enhancer {dc.enhancer}; labels per class {counts}\n"
    )
    path.write_text(header + yaml.safe_dump(spec, sort_keys=False))
    return path
