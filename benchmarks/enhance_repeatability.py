"""FAST corner repeatability of every enhancement method on darkened real frames.

This is a report, not a gate: it prints numbers and always exits 0 once it has run; it
checks no thresholds.

What is measured. Fifteen real grey frames are used, five spread evenly over each of
EuRoC V1_01 (cam0), TUM RGB-D fr2/desk (rgb, converted to grey) and KITTI odometry
(image_l). For each frame:

* the *reference* corners are FAST corners (threshold 20, non-maximum suppression) of the
  original frame;
* the frame is darkened to ``clip(round(0.1 * frame + N(0, 2)), 0, 255)`` (uint8), with
  ``numpy.random.default_rng(seed + frame_index)`` noise;
* every method in :data:`aeroinspect.enhance.METHODS` enhances the darkened frame with its
  default config, and FAST (same settings) gives the *test* corners.

Per frame and method it records ``n_ref``, ``n_test`` and, with a match radius of 2 px
(nearest neighbour through :class:`scipy.spatial.cKDTree`):

* ``re_found``: fraction of reference corners with a test corner within 2 px;
* ``precision``: fraction of test corners with a reference corner within 2 px;
* ``repeatability`` (Mikolajczyk): reference corners re-found / ``min(n_ref, n_test)``.
  No one-to-one matching is done, so it can exceed 1 when several reference corners
  share one test corner.

A fraction with an empty denominator is NaN (JSON ``null``), except that a frame where the
method yields no corners at all scores 0 for re-found and repeatability. The table shows
medians over frames (NaN ignored), plus the re-found median per dataset.
"""

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table
from scipy.spatial import cKDTree

from aeroinspect.enhance import METHODS, to_grey

REPO = Path(__file__).resolve().parent.parent
DEFAULT_DATA = REPO.parent / "shared" / "data"

# Dataset name -> image folder under the data root.
DATASETS: dict[str, Path] = {
    "euroc": Path("euroc_v101_micro/mav0/cam0/data"),
    "tum": Path("tum_rgbd_snippets/fr2_desk_10hz_20f/rgb"),
    "kitti": Path("kitti_odom_snippets/KITTI_sequence_1/image_l"),
}
FRAMES_PER_DATASET = 5
FAST_THRESHOLD = 20
DARKEN_GAIN = 0.1
NOISE_SIGMA = 2.0
MATCH_RADIUS_PX = 2.0

console = Console()
err_console = Console(stderr=True)


@dataclass(frozen=True)
class Frame:
    """One real grey frame and where it came from."""

    dataset: str
    path: Path
    index: int
    grey: np.ndarray


@dataclass(frozen=True)
class Score:
    """Corner agreement between one enhanced frame and its reference."""

    n_test: int
    re_found: float
    precision: float
    repeatability: float


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data",
        type=Path,
        default=DEFAULT_DATA,
        help=f"data root holding the dataset snippets (default: {DEFAULT_DATA})",
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="noise seed; frame i uses seed + i (default: 0)"
    )
    parser.add_argument("--json", type=Path, default=None, help="write every number to FILE")
    return parser.parse_args(argv)


def spread(items: list[Path], count: int) -> list[Path]:
    """``count`` items evenly spread from the first to the last (all of them if fewer)."""
    if len(items) <= count:
        return items
    picks = np.linspace(0, len(items) - 1, count).round().astype(int)
    return [items[i] for i in picks]


def load_frames(data: Path) -> list[Frame]:
    """The evenly spread grey frames of every dataset, in dataset order."""
    frames: list[Frame] = []
    for dataset, folder in DATASETS.items():
        paths = spread(sorted((data / folder).glob("*.png")), FRAMES_PER_DATASET)
        if not paths:
            raise FileNotFoundError(f"no PNG frames in {data / folder}")
        for path in paths:
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if image is None:
                raise FileNotFoundError(f"cannot read {path}")
            frames.append(Frame(dataset, path, len(frames), to_grey(image)))
    return frames


def darken(grey: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``clip(round(gain * grey + N(0, sigma)), 0, 255)`` as uint8."""
    noisy = grey.astype(np.float64) * DARKEN_GAIN + rng.normal(0.0, NOISE_SIGMA, grey.shape)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def corners(detector: cv2.FastFeatureDetector, grey: np.ndarray) -> np.ndarray:
    """FAST corner positions as an ``(N, 2) float64`` array of (x, y)."""
    points = [kp.pt for kp in detector.detect(grey, None)]
    return np.asarray(points, dtype=np.float64).reshape(-1, 2)


def matched(queries: np.ndarray, targets: np.ndarray) -> int:
    """How many ``queries`` have a ``targets`` point within the match radius."""
    if len(queries) == 0 or len(targets) == 0:
        return 0
    distances, _ = cKDTree(targets).query(queries, k=1)
    return int(np.count_nonzero(distances <= MATCH_RADIUS_PX))


def ratio(num: int, den: int) -> float:
    return num / den if den > 0 else math.nan


def score(ref: np.ndarray, test: np.ndarray) -> Score:
    """Re-found, precision and repeatability of ``test`` corners against ``ref`` corners."""
    n_ref, n_test = len(ref), len(test)
    ref_hits = matched(ref, test)
    test_hits = matched(test, ref)
    repeatability = 0.0 if n_test == 0 and n_ref > 0 else ratio(ref_hits, min(n_ref, n_test))
    return Score(n_test, ratio(ref_hits, n_ref), ratio(test_hits, n_test), repeatability)


def measure(frames: list[Frame], seed: int) -> list[dict[str, Any]]:
    """Per-frame records: the reference count and one :class:`Score` per method."""
    detector = cv2.FastFeatureDetector_create(threshold=FAST_THRESHOLD, nonmaxSuppression=True)
    records: list[dict[str, Any]] = []
    progress = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err_console,
        transient=True,
    )
    with progress:
        task = progress.add_task("repeatability", total=len(frames) * len(METHODS))
        for frame in frames:
            ref = corners(detector, frame.grey)
            dark = darken(frame.grey, np.random.default_rng(seed + frame.index))
            scores: dict[str, Score] = {}
            for name, method in METHODS.items():
                progress.update(task, description=f"{frame.dataset} #{frame.index} {name}")
                enhanced = to_grey(method.fn(dark, method.config_type()))
                scores[name] = score(ref, corners(detector, enhanced))
                progress.advance(task)
            records.append({"frame": frame, "n_ref": len(ref), "scores": scores})
    return records


def median(values: list[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return float(np.median(finite)) if finite else math.nan


def summarise(records: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Per method: medians over frames, and the re-found median of each dataset."""
    summary: dict[str, dict[str, float]] = {}
    n_ref = median([r["n_ref"] for r in records])
    for name in METHODS:
        scores = [r["scores"][name] for r in records]
        row = {
            "n_ref": n_ref,
            "n_test": median([s.n_test for s in scores]),
            "re_found": median([s.re_found for s in scores]),
            "precision": median([s.precision for s in scores]),
            "repeatability": median([s.repeatability for s in scores]),
        }
        for dataset in DATASETS:
            row[f"re_found_{dataset}"] = median(
                [r["scores"][name].re_found for r in records if r["frame"].dataset == dataset]
            )
        summary[name] = row
    return summary


def fmt(value: float, digits: int = 3) -> str:
    return "–" if math.isnan(value) else f"{value:.{digits}f}"


def table(summary: dict[str, dict[str, float]], n_frames: int, seed: int) -> Table:
    """Medians per method; the median ``n_ref`` is the same for every method, so it is titled."""
    n_ref = next(iter(summary.values()))["n_ref"] if summary else math.nan
    title = (
        f"FAST θ={FAST_THRESHOLD}, {n_frames} real frames ×{DARKEN_GAIN} + N(0, {NOISE_SIGMA:g}), "
        f"seed {seed}: medians; n_ref {fmt(n_ref, 0)}"
    )
    caption = (
        f"match radius {MATCH_RADIUS_PX:g} px; repeat. = re-found / min(n_ref, n_test); "
        f"{' / '.join(DATASETS)} = re-found per dataset"
    )
    out = Table(title=title, caption=caption)
    for col in ("method", "n_test", "re-found", "precision", "repeat.", *DATASETS):
        out.add_column(col, justify="left" if col == "method" else "right")
    for name, row in summary.items():
        out.add_row(
            name,
            fmt(row["n_test"], 0),
            fmt(row["re_found"]),
            fmt(row["precision"]),
            fmt(row["repeatability"]),
            *(fmt(row[f"re_found_{d}"]) for d in DATASETS),
        )
    return out


def no_nan(value: Any) -> Any:
    """``value`` with every NaN float replaced by None (strict JSON)."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: no_nan(v) for k, v in value.items()}
    if isinstance(value, list):
        return [no_nan(v) for v in value]
    return value


def payload(
    records: list[dict[str, Any]], summary: dict[str, dict[str, float]], data: Path, seed: int
) -> dict[str, Any]:
    frames = [
        {
            "dataset": r["frame"].dataset,
            "index": r["frame"].index,
            "path": str(r["frame"].path.relative_to(data)),
            "n_ref": r["n_ref"],
            "methods": {name: asdict(s) for name, s in r["scores"].items()},
        }
        for r in records
    ]
    settings = {
        "data": str(data),
        "seed": seed,
        "fast_threshold": FAST_THRESHOLD,
        "darken_gain": DARKEN_GAIN,
        "noise_sigma": NOISE_SIGMA,
        "match_radius_px": MATCH_RADIUS_PX,
        "frames_per_dataset": FRAMES_PER_DATASET,
    }
    return no_nan({"settings": settings, "frames": frames, "summary": summary})


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    data: Path = args.data.resolve()
    if not data.is_dir():
        print(f"data root {data} not found (pass --data)", file=sys.stderr)
        return 2
    try:
        frames = load_frames(data)
    except FileNotFoundError as exc:
        print(f"missing data: {exc}", file=sys.stderr)
        return 2
    records = measure(frames, args.seed)
    summary = summarise(records)
    console.print(table(summary, len(frames), args.seed))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps(payload(records, summary, data, args.seed), indent=2) + "\n"
        )
        console.print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
