"""Keypoint evaluation on the HPatches protocol (SuperPoint §6 / thesis §6.3.2):
repeatability and mean localisation error on 300 keypoints, and on 1000 keypoints the
nearest-neighbour descriptor mAP, the matching score and the homography accuracy at
ε = 1, 3, 5 px (RANSAC); a keypoint is correct within 3 px.

Image pairs come from a folder in HPatches layout (``i_*/v_*`` scenes with ``1.ppm`` …
``6.ppm`` and ``H_1_k``), from pairs with homography files (``1/NAME``, ``2/NAME``,
``h/NAME.txt`` as in ../shared/data/evd_homography_pairs), or are generated: random
homographies (corners moved by up to 15 % of the image) with photometric changes (gamma
0.5–2.5, gain 0.2–1.2, noise) applied to real images. Every image is resized to 320×240
(the networks' size) and the homography follows.
"""

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from aeroinspect.datasets.media import read_image
from aeroinspect.enhance import to_grey
from aeroinspect.errors import InputError
from aeroinspect.features.learned.homography import (
    inside,
    random_homography,
    warp_image,
    warp_points,
)

SIZE = (320, 240)


@dataclass(frozen=True)
class Pair:
    name: str
    a: np.ndarray  # grey (240, 320)
    b: np.ndarray
    H: np.ndarray  # pixels of a → pixels of b


# a detector: grey image, count → (xy (N, 2), descriptors (N, D) float or uint8, or None)
Detector = Callable[[np.ndarray, int], tuple[np.ndarray, np.ndarray | None]]


def _resized(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    grey = to_grey(image)
    h, w = grey.shape
    S = np.diag([SIZE[0] / w, SIZE[1] / h, 1.0])
    return cv2.resize(grey, SIZE, interpolation=cv2.INTER_AREA), S


def _pair(name: str, a: np.ndarray, b: np.ndarray, H: np.ndarray) -> Pair:
    ra, Sa = _resized(a)
    rb, Sb = _resized(b)
    return Pair(name, ra, rb, Sb @ H @ np.linalg.inv(Sa))


def _homography_file(path: Path) -> np.ndarray:
    try:
        H = np.loadtxt(path).reshape(3, 3)
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not a 3×3 homography ({exc})") from None
    return H


def hpatches_pairs(root: Path) -> Iterator[Pair]:
    scenes = sorted(p for p in root.iterdir() if p.is_dir() and p.name[:2] in ("i_", "v_"))
    if not scenes:
        raise InputError(f"{root}: no i_* / v_* scene folders (HPatches layout)")
    for scene in scenes:
        first = read_image(scene / "1.ppm")
        for k in range(2, 7):
            yield _pair(f"{scene.name}/{k}", first, read_image(scene / f"{k}.ppm"),
                        _homography_file(scene / f"H_1_{k}"))  # fmt: skip


def homography_pairs(root: Path) -> Iterator[Pair]:
    files = sorted((root / "h").glob("*.txt"))
    if not files:
        raise InputError(f"{root}: no h/*.txt homography files")
    for h in files:
        a = next((root / "1").glob(f"{h.stem}.*"), None)
        b = next((root / "2").glob(f"{h.stem}.*"), None)
        if a is None or b is None:
            raise InputError(f"{root}: {h.stem} lacks its image in 1/ or 2/")
        yield _pair(h.stem, read_image(a), read_image(b), _homography_file(h))


def photometric_change(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Gamma 0.5–2.5, gain 0.2–1.2 and Gaussian noise σ 0–5."""
    x = (image.astype(np.float64) / 255.0) ** rng.uniform(0.5, 2.5)
    x = x * 255.0 * rng.uniform(0.2, 1.2) + rng.normal(0, rng.uniform(0, 5), x.shape)
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)


def generated_pairs(images: list[Path], per_image: int = 5, seed: int = 0) -> Iterator[Pair]:
    rng = np.random.default_rng(seed)
    for path in images:
        a, _ = _resized(read_image(path))
        for k in range(per_image):
            H = random_homography(rng, SIZE, shift=0.15, max_angle=np.pi / 12, scale=(0.9, 1.1))
            b = photometric_change(warp_image(a, H), rng)
            yield Pair(f"{path.stem}/{k}", a, b, H)


def _visible(xy: np.ndarray, H: np.ndarray) -> np.ndarray:
    return inside(warp_points(xy, H), SIZE)


def repeatability(xa: np.ndarray, xb: np.ndarray, H: np.ndarray, eps: float = 3.0):
    """SuperPoint's repeatability: keypoints of each image that the other also sees, and
    the share of those with a keypoint of the other within ``eps`` after warping; and the
    mean localisation error of those correct ones. None when nothing is shared."""
    xa = xa[_visible(xa, H)]
    xb = xb[_visible(xb, np.linalg.inv(H))]
    if len(xa) == 0 or len(xb) == 0:
        return None, None
    d = np.linalg.norm(warp_points(xa, H)[:, None] - xb[None], axis=2)
    a_ok, b_ok = d.min(1) <= eps, d.min(0) <= eps
    rep = (a_ok.sum() + b_ok.sum()) / (len(xa) + len(xb))
    errors = np.concatenate([d.min(1)[a_ok], d.min(0)[b_ok]])
    return float(rep), float(errors.mean()) if len(errors) else None


def _distances(da: np.ndarray, db: np.ndarray) -> np.ndarray:
    if da.dtype == np.uint8:  # binary descriptors: Hamming
        bits = np.unpackbits(da[:, None, :] ^ db[None, :, :], axis=2)
        return bits.sum(2).astype(np.float64)
    return np.linalg.norm(da[:, None].astype(np.float64) - db[None], axis=2)


def _average_precision(correct: np.ndarray, order: np.ndarray) -> float:
    c = correct[order]
    if c.sum() == 0:
        return 0.0
    precision = np.cumsum(c) / np.arange(1, len(c) + 1)
    return float((precision * c).sum() / c.sum())


def matching(xa, da, xb, db, H, eps: float = 3.0) -> dict[str, float]:
    """Mutual nearest-neighbour matching: descriptor mAP (the NN matches ranked by
    distance), matching score (correct matches / keypoints in the shared view) and the
    RANSAC homography's mean corner error."""
    va, vb = _visible(xa, H), _visible(xb, np.linalg.inv(H))
    shared = max((va.sum() + vb.sum()) / 2, 1)
    if len(xa) < 4 or len(xb) < 4:
        return {"map": 0.0, "matching_score": 0.0, "corner_error": np.inf}
    dist = _distances(da, db)
    nn_ab, nn_ba = dist.argmin(1), dist.argmin(0)
    mutual = nn_ba[nn_ab] == np.arange(len(xa))
    ia, ib = np.flatnonzero(mutual), nn_ab[mutual]
    err = np.linalg.norm(warp_points(xa[ia], H) - xb[ib], axis=1)
    correct = err <= eps
    ap = _average_precision(correct, np.argsort(dist[ia, ib], kind="stable"))
    corner_error = np.inf
    if len(ia) >= 4:
        Hest, _ = cv2.findHomography(xa[ia], xb[ib], cv2.RANSAC, 3.0)
        if Hest is not None:
            w, h = SIZE
            corners = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], np.float64)
            corner_error = float(np.linalg.norm(
                warp_points(corners, Hest) - warp_points(corners, H), axis=1).mean())  # fmt: skip
    return {"map": ap, "matching_score": float(correct.sum() / shared),
            "corner_error": corner_error}  # fmt: skip


def evaluate(detector: Detector, pairs: list[Pair], n_rep: int = 300, n_match: int = 1000):
    """The protocol's means over ``pairs`` for one detector."""
    reps, mles, maps, scores, corners = [], [], [], [], []
    for p in pairs:
        (xa, _), (xa_all, da) = detector(p.a, n_rep), detector(p.a, n_match)
        (xb, _), (xb_all, db) = detector(p.b, n_rep), detector(p.b, n_match)
        rep, mle = repeatability(xa, xb, p.H)
        if rep is not None:
            reps.append(rep)
        if mle is not None:
            mles.append(mle)
        xa, xb = xa_all, xb_all
        if da is None or db is None:
            continue
        m = matching(xa, da, xb, db, p.H)
        maps.append(m["map"])
        scores.append(m["matching_score"])
        corners.append(m["corner_error"])
    out: dict[str, float | None] = {
        "repeatability": float(np.mean(reps)) if reps else None,
        "mle": float(np.mean(mles)) if mles else None,
    }
    c = np.array(corners)
    for key, values in (("map", maps), ("matching_score", scores)):
        out[key] = float(np.mean(values)) if values else None
    for eps in (1, 3, 5):
        out[f"homography@{eps}"] = float((c <= eps).mean()) if len(c) else None
    return out


def opencv_detector(kind: str) -> Detector:
    """``orb`` (cv2.ORB_create, Hamming) or ``sift`` (cv2.SIFT_create, L2)."""

    def run(image: np.ndarray, n: int):
        algo = cv2.ORB_create(n) if kind == "orb" else cv2.SIFT_create(n)
        kps, desc = algo.detectAndCompute(image, None)
        kps, desc = kps[:n], (desc[:n] if desc is not None else None)
        xy = np.array([k.pt for k in kps], np.float64).reshape(-1, 2)
        if desc is None:
            desc = np.zeros(
                (0, 32 if kind == "orb" else 128), np.uint8 if kind == "orb" else np.float32
            )
        return xy, desc

    return run


def network_detector(model, nms_radius: int = 4, threshold: float = 0.001) -> Detector:
    """A keypoint network (ours or the teacher) through :class:`KeypointExtractor`. The
    network runs once per image: the ``n`` strongest keypoints are a prefix of all of them,
    so the last image's keypoints are kept and sliced."""
    from aeroinspect.features.learned import ExtractConfig, KeypointExtractor

    extractor = KeypointExtractor(model, ExtractConfig(threshold, nms_radius, 4, None))
    last: dict[str, object] = {}

    def run(image: np.ndarray, n: int):
        key = hash(image.tobytes())
        if last.get("key") != key:
            last["key"], last["kp"] = key, extractor(image)
        kp = last["kp"]
        desc = kp.descriptors[:n] if kp.descriptors.shape[1] else None
        return kp.xy[:n].astype(np.float64), desc

    return run
