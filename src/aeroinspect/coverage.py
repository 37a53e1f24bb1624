"""Inspection coverage: which parts of an asset's surface the camera saw, from how far, and at
what pixel footprint; what was never inspected.

The asset is given as surface samples (points with inward normals and the area each stands
for, from its model: for the simulator the vessel's shell and caps), as an inspection
planner takes the asset's CAD model. Each analysed frame adds a camera pose (the one the
drone estimated, camera to map) and, optionally, the stereo points it measured. A sample
counts as **seen** in a frame when it projects inside the image, lies in front of the camera
within ``max_range``, faces it (incidence below ``max_incidence_deg``) and no measured stereo
point near its pixel lies clearly in front of it (an occluder: a pipe, a bar). Its
**footprint** there is the ground sample distance along the surface, distance / (f · cos θ)
(metres a pixel, θ the incidence); its best footprint is the smallest over the frames.

A sample is **inspected** when its best footprint shows the smallest defect the inspection
must find, ``min_defect_m``, on at least ``min_pixels`` pixels (the detector's smallest box
side): footprint ≤ min_defect_m / min_pixels. Seen but coarser is *seen only*; never seen
is *not inspected*. Areas are summed per state and per chart (a flat map of one part of the
surface, e.g. the shell unrolled and the two caps) for the report's figure.

Poses and points come in as arrays, so the simulator and the onboard runtime use it alike.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class CoverageConfig:
    max_range: float = 2.5  # m: farther is not inspected (the held-out evaluation's range)
    min_defect_m: float = 0.10  # the smallest defect the inspection must show
    min_pixels: float = 24.0  # … on at least this many pixels
    max_incidence_deg: float = 75.0  # grazing views show nothing
    occlusion_px: float = 8.0  # stereo points within this radius can hide a sample
    occlusion_margin: float = 0.15  # … when nearer than the sample by this share of its depth

    @property
    def max_footprint(self) -> float:
        """The coarsest footprint (m a pixel) that still inspects."""
        return self.min_defect_m / self.min_pixels


@dataclass
class Surface:
    """Surface samples: ``points`` (N, 3) in the map frame, unit ``normals`` (N, 3) pointing
    to where the camera can be, ``areas`` (N,) m² each, and for the figure each sample's
    ``chart`` index into ``charts`` (names) with its flat coordinates ``uv`` (N, 2) in m."""

    points: np.ndarray
    normals: np.ndarray
    areas: np.ndarray
    chart: np.ndarray
    uv: np.ndarray
    charts: tuple[str, ...]

    def __post_init__(self) -> None:
        n = len(self.points)
        shapes = (self.points.shape, self.normals.shape, self.areas.shape, self.chart.shape,
                  self.uv.shape)  # fmt: skip
        if shapes != ((n, 3), (n, 3), (n,), (n,), (n, 2)):
            raise ValueError(f"surface samples of inconsistent shapes {shapes}")


class CoverageMap:
    """Accumulates what each surface sample's best view was (see the module's docstring)."""

    def __init__(self, surface: Surface, config: CoverageConfig = CoverageConfig()) -> None:
        self.surface, self.config = surface, config
        n = len(surface.points)
        self.views = np.zeros(n, np.int32)
        self.footprint = np.full(n, np.inf)  # best (smallest), m a pixel
        self.distance = np.full(n, np.inf)  # nearest, m
        self.frames = 0

    def add(
        self,
        T_wc: np.ndarray,
        K: np.ndarray,
        size: tuple[int, int],
        pixels: np.ndarray | None = None,
        depths: np.ndarray | None = None,
    ) -> np.ndarray:
        """One frame: its camera pose ``T_wc`` (4×4, camera to map), intrinsics ``K``, image
        ``size`` (w, h), and optionally the stereo points it measured (``pixels`` (M, 2),
        ``depths`` (M,) along the optical axis). Returns which samples it saw."""
        cfg, s = self.config, self.surface
        R, t = T_wc[:3, :3], T_wc[:3, 3]
        p_c = (s.points - t) @ R
        z = p_c[:, 2]
        front = z > 0.05
        uv = np.full((len(z), 2), -1.0)
        uv[front] = (p_c[front, :2] / z[front, None]) @ K[:2, :2].T + K[:2, 2]
        w, h = size
        inside = front & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        dist = np.linalg.norm(p_c, axis=1)
        ray_w = (s.points - t) / np.maximum(dist[:, None], 1e-9)
        cos = -np.einsum("ij,ij->i", ray_w, s.normals)
        seen = inside & (dist <= cfg.max_range) & (cos >= np.cos(np.radians(cfg.max_incidence_deg)))
        if pixels is not None and depths is not None and len(pixels) and seen.any():
            tree = cKDTree(np.asarray(pixels, float))
            idx = np.flatnonzero(seen)
            near = tree.query_ball_point(uv[idx], cfg.occlusion_px)
            depths = np.asarray(depths, float)
            for i, hits in zip(idx, near, strict=True):
                if hits and depths[hits].min() < z[i] * (1.0 - cfg.occlusion_margin):
                    seen[i] = False
        f = float(K[0, 0])
        gsd = dist / (f * np.maximum(cos, 1e-6))
        self.views += seen
        self.footprint[seen] = np.minimum(self.footprint[seen], gsd[seen])
        self.distance[seen] = np.minimum(self.distance[seen], dist[seen])
        self.frames += 1
        return seen

    def states(self) -> np.ndarray:
        """Per sample: 2 inspected, 1 seen only (too coarse), 0 not seen."""
        out = np.zeros(len(self.views), np.int8)
        out[self.views > 0] = 1
        out[self.footprint <= self.config.max_footprint] = 2
        return out

    def summary(self) -> dict[str, object]:
        """Areas (m²) and shares per state, over the whole surface and per chart, and the
        footprints and distances of what was seen."""
        states, a = self.states(), self.surface.areas
        total = float(a.sum())
        seen = self.views > 0
        out: dict[str, object] = {
            "coverage_frames": self.frames,
            "coverage_area_m2": total,
            "coverage_inspected_m2": float(a[states == 2].sum()),
            "coverage_seen_only_m2": float(a[states == 1].sum()),
            "coverage_not_seen_m2": float(a[states == 0].sum()),
            "coverage_inspected_share": float(a[states == 2].sum() / total) if total else 0.0,
            "coverage_max_footprint_mm": 1000 * self.config.max_footprint,
        }
        if seen.any():
            out["coverage_footprint_median_mm"] = 1000 * float(np.median(self.footprint[seen]))
            out["coverage_distance_median_m"] = float(np.median(self.distance[seen]))
        out["coverage_inspected_share_per_part"] = {
            name: float(a[(self.surface.chart == k) & (states == 2)].sum()
                        / max(a[self.surface.chart == k].sum(), 1e-12))
            for k, name in enumerate(self.surface.charts)
        }  # fmt: skip
        return out

    def save(self, path) -> None:
        """The samples' places (map frame) and best footprints (m a pixel, inf where never
        seen) and ``min_pixels``, as ``numpy.savez`` arrays: what :func:`inspected_at`
        reads when two inspections are compared."""
        np.savez_compressed(path, points=self.surface.points.astype(np.float32),
                            footprint=self.footprint.astype(np.float32),
                            min_pixels=np.float32(self.config.min_pixels))  # fmt: skip

    def figure(self) -> bytes:
        """One panel a chart, drawn to scale: each sample's cell coloured by its best
        footprint (mm a pixel) where it was inspected, grey-blue where it was seen too
        coarsely, red where it was never seen: what was not inspected."""
        import matplotlib.pyplot as plt
        from matplotlib import colormaps
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize
        from matplotlib.patches import Patch

        from aeroinspect.report.flight import figure_png

        s, states = self.surface, self.states()
        cell = float(np.sqrt(np.median(s.areas)))
        limit = 1000 * self.config.max_footprint
        norm, cmap = Normalize(0.0, limit), colormaps["viridis_r"]
        spans = [np.ptp(s.uv[s.chart == k], axis=0) + cell for k in range(len(s.charts))]
        height = max(float(sp[1]) for sp in spans)
        widths = [float(sp[0]) for sp in spans]
        scale = 4.0 / height  # inches a metre
        fig, axes = plt.subplots(
            1, len(s.charts), figsize=(scale * sum(widths) + 1.2 * len(s.charts) + 1.5, 5.0),
            gridspec_kw={"width_ratios": widths}, squeeze=False,
        )  # fmt: skip
        for k, (ax, name) in enumerate(zip(axes[0], s.charts, strict=True)):
            m = s.chart == k
            uv, st, fp = s.uv[m], states[m], 1000 * self.footprint[m]
            lo = uv.min(axis=0) - cell / 2
            ij = np.floor((uv - lo) / cell).astype(int)
            image = np.ones((ij[:, 1].max() + 1, ij[:, 0].max() + 1, 4))
            image[..., 3] = 0.0  # outside the part: transparent
            colours = np.empty((len(st), 4))
            colours[st == 0] = (0.84, 0.15, 0.16, 1.0)
            colours[st == 1] = (0.62, 0.70, 0.78, 1.0)
            colours[st == 2] = cmap(norm(fp[st == 2]))
            image[ij[:, 1], ij[:, 0]] = colours
            hi = lo + cell * np.array(image.shape[1::-1])
            ax.imshow(image, origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]),
                      interpolation="nearest")  # fmt: skip
            share = s.areas[m & (states == 2)].sum() / max(s.areas[m].sum(), 1e-12)
            ax.set_title(f"{name}: {100 * share:.0f} % inspected", fontsize=9)
            ax.set_xlabel("m")
        axes[0][0].set_ylabel("m")
        fig.legend(handles=[Patch(color=(0.84, 0.15, 0.16), label="not seen"),
                            Patch(color=(0.62, 0.70, 0.78), label="seen, too coarse")],
                   loc="lower center", fontsize=8, ncol=2)  # fmt: skip
        fig.subplots_adjust(bottom=0.2)
        bar = fig.colorbar(ScalarMappable(norm, cmap), ax=list(axes[0]), shrink=0.8)
        bar.set_label(f"best footprint [mm/px] (inspected: ≤ {limit:.1f})")
        fig.suptitle(
            f"coverage: {self.config.min_defect_m * 100:.0f} cm defects on ≥ "
            f"{self.config.min_pixels:.0f} px within {self.config.max_range:g} m",
            fontsize=10,
        )
        return figure_png(fig)


def load_coverage(path) -> tuple[np.ndarray, np.ndarray, float]:
    """The ``points``, ``footprint`` and ``min_pixels`` a :meth:`CoverageMap.save` wrote;
    ``ValueError`` when the file is not such a map (the caller names the file)."""
    with np.load(path, allow_pickle=False) as data:
        points = np.asarray(data["points"], float)
        footprint = np.asarray(data["footprint"], float)
        min_pixels = float(data["min_pixels"])
    if points.ndim != 2 or points.shape[1] != 3 or footprint.shape != (len(points),):
        raise ValueError(f"points {points.shape} and footprints {footprint.shape} do not pair up")
    if not np.isfinite(points).all() or np.isnan(footprint).any() or (footprint <= 0).any():
        raise ValueError("points must be finite and footprints positive (inf: never seen)")
    if not min_pixels > 0:
        raise ValueError(f"min_pixels {min_pixels} is not positive")
    return points, footprint, min_pixels


def inspected_at(
    points: np.ndarray | cKDTree,
    footprint: np.ndarray,
    min_pixels: float,
    positions: np.ndarray,
    sizes: np.ndarray,
    radius: float = 0.15,
) -> np.ndarray:
    """Per position (M, 3): whether the wall there was seen finely enough to show a defect
    of that size (M,) on ``min_pixels`` pixels — the coverage map's rule for the smallest
    defect, asked for this one — on at least half of the samples within ``radius`` (False
    where no sample lies that near: off the surface). ``points``: the samples, or a
    ``cKDTree`` of them built once for many calls."""
    tree = points if isinstance(points, cKDTree) else cKDTree(points)
    out = np.zeros(len(positions), bool)
    near_all = tree.query_ball_point(np.asarray(positions, float), radius)
    for k, (near, size) in enumerate(zip(near_all, np.asarray(sizes, float), strict=True)):
        out[k] = bool(near) and float(np.mean(footprint[near] <= size / min_pixels)) >= 0.5
    return out
