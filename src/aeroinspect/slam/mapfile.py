"""Maps on disk: a stereo map's points and keyframes, saved to be localised in (and
extended) by a later flight of the same camera.

The file is a zip archive (``MAP`` is any name; ``.aimap`` by convention) of

- ``manifest.json``: ``format`` ("aeroinspect-map"), ``version`` (:data:`VERSION`), the
  ``camera`` the keypoints live in (the rectified left camera: ``fx fy cx cy`` in px,
  ``width height``, ``baseline`` in m), ``mode`` ("stereo"), the ``frontend`` and the
  ``descriptor`` kind (dtype and length), ``counts``, the map's counters (``state``),
  and for every array its ``dtype`` and ``shape``;
- one ``.npy`` file per array (NumPy's format, read with ``allow_pickle=False``: nothing
  in a map file is ever unpickled). Points: ``positions`` (N, 3) in the world frame,
  ``descriptors`` (N, D), ``origin``, ``visible``, ``found`` and ``bad`` (N,).
  Keyframes: ``kf_id``, ``kf_frame``, ``kf_timestamp``, ``kf_T_wc`` (K, 4, 4, camera to
  world) and ``kf_offsets`` (K + 1,) into their keypoints' ``kp_point_ids`` (−1: none),
  ``kp_xy``, ``kp_scale``, ``kp_u_right`` and ``kp_descriptors``. Retired keyframes
  (a bounded map's): ``rt_id``, ``rt_frame``, ``rt_timestamp``, ``rt_T_wc``.

A reader refuses a newer version, a truncated or foreign file, and a map of another
camera (:func:`check_camera`), each with one line naming the file.
"""

import io
import json
import math
import os
import zipfile
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from aeroinspect.errors import InputError
from aeroinspect.slam.frame import StereoCamera
from aeroinspect.slam.map import KeyFrame, Map, RetiredKeyFrame

FORMAT = "aeroinspect-map"
VERSION = 1
POINT_ARRAYS = ("positions", "descriptors", "origin", "visible", "found", "bad")
KEYPOINT_ARRAYS = ("point_ids", "xy", "scale", "u_right", "descriptors")
COUNTERS = ("next_keyframe_id", "culled_points", "culled_keyframes", "compactions")


def camera_dict(camera: StereoCamera) -> dict:
    return {"fx": float(camera.fx), "fy": float(camera.fy), "cx": float(camera.cx),
            "cy": float(camera.cy), "baseline": float(camera.baseline),
            "width": int(camera.width), "height": int(camera.height)}  # fmt: skip


def _arrays(m: Map) -> dict[str, np.ndarray]:
    out = {name: np.ascontiguousarray(getattr(m, name)) for name in POINT_ARRAYS}
    kfs = m.keyframes
    out["kf_id"] = np.array([k.id for k in kfs], np.int64)
    out["kf_frame"] = np.array([k.frame for k in kfs], np.int64)
    out["kf_timestamp"] = np.array([k.timestamp for k in kfs], np.float64)
    out["kf_T_wc"] = np.array([k.T_wc for k in kfs], np.float64).reshape(-1, 4, 4)
    out["kf_offsets"] = np.cumsum([0] + [len(k.point_ids) for k in kfs]).astype(np.int64)
    for name in KEYPOINT_ARRAYS:
        parts = [np.asarray(getattr(k, name)) for k in kfs]
        if parts:
            out[f"kp_{name}"] = np.ascontiguousarray(np.concatenate(parts))
        else:  # no keyframe: an empty array of the points' kind
            like = out["descriptors"] if name == "descriptors" else np.zeros(0)
            out[f"kp_{name}"] = np.zeros((0, *like.shape[1:]), like.dtype)
    out["rt_id"] = np.array([r.id for r in m.retired], np.int64)
    out["rt_frame"] = np.array([r.frame for r in m.retired], np.int64)
    out["rt_timestamp"] = np.array([r.timestamp for r in m.retired], np.float64)
    out["rt_T_wc"] = np.array([r.T_wc for r in m.retired], np.float64).reshape(-1, 4, 4)
    return out


def save_map(
    path: Path,
    m: Map,
    camera: StereoCamera,
    frontend: str,
    source: str = "",
    up: tuple[float, float, float] | None = None,
) -> dict:
    """Write ``m`` (a stereo map in its world frame) to ``path``, atomically (a reader never
    sees half a file); returns the manifest. ``up``: the world frame's up direction where it
    is known (a map of a flight whose attitude was known: gravity then checks a
    relocalisation's roll and pitch)."""
    arrays = _arrays(m)
    descriptors = arrays["descriptors"]
    size = int(np.prod(descriptors.shape[1:]))
    manifest = {
        "format": FORMAT,
        "version": VERSION,
        "mode": "stereo",
        "camera": camera_dict(camera),
        "frontend": frontend,
        "descriptor": {"dtype": str(descriptors.dtype), "size": size},
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "source": source,
        "up": None if up is None else [float(v) for v in up],
        "counts": {"points": len(arrays["positions"]), "keyframes": len(arrays["kf_id"]),
                   "keypoints": len(arrays["kp_point_ids"]), "retired": len(arrays["rt_id"])},
        "state": {name: int(getattr(m, name)) for name in COUNTERS},
        "arrays": {k: {"dtype": str(v.dtype), "shape": list(v.shape)} for k, v in arrays.items()},
    }  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    staging = path.with_name(f".{path.name}.partial")
    try:
        with zipfile.ZipFile(staging, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
            archive.writestr("manifest.json", json.dumps(manifest, indent=1))
            for name, array in arrays.items():
                buffer = io.BytesIO()
                np.lib.format.write_array(buffer, array, allow_pickle=False)
                archive.writestr(f"{name}.npy", buffer.getvalue())
        os.replace(staging, path)
    finally:
        staging.unlink(missing_ok=True)
    return manifest


def read_manifest(path: Path) -> dict:
    """A map file's manifest, checked for format and version."""
    if not path.is_file():
        raise InputError(f"{path}: no such map file")
    try:
        with zipfile.ZipFile(path) as archive:
            manifest = json.loads(archive.read("manifest.json"))
    except (zipfile.BadZipFile, EOFError, OSError) as exc:
        raise InputError(f"{path}: not a map file, or a truncated one ({exc})") from None
    except KeyError:
        raise InputError(f"{path}: not a map file (no manifest.json)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: the map's manifest is not JSON ({exc})") from None
    if not isinstance(manifest, dict):
        raise InputError(f"{path}: not an aeroinspect map (its manifest is not an object)")
    if manifest.get("format") != FORMAT:
        raise InputError(f"{path}: not an aeroinspect map (format {manifest.get('format')!r})")
    version = manifest.get("version")
    if not isinstance(version, int) or version < 1:
        raise InputError(f"{path}: the map's version {version!r} is not a version")
    if version > VERSION:
        raise InputError(
            f"{path}: map format version {version} is newer than this aeroinspect reads "
            f"({VERSION}); upgrade aeroinspect"
        )
    return manifest


def load_map(path: Path) -> tuple[Map, dict]:
    """The map and the manifest of a file :func:`save_map` wrote; a damaged or foreign
    file is an :class:`InputError` naming it."""
    manifest = read_manifest(path)
    try:
        declared = manifest["arrays"]
        arrays = {}
        with zipfile.ZipFile(path) as archive:
            for name, spec in declared.items():
                with archive.open(f"{name}.npy") as handle:
                    array = np.lib.format.read_array(io.BytesIO(handle.read()), allow_pickle=False)
                if str(array.dtype) != spec["dtype"] or list(array.shape) != spec["shape"]:
                    raise ValueError(f"{name} is {array.dtype} {array.shape}, the manifest says "
                                     f"{spec['dtype']} {tuple(spec['shape'])}")  # fmt: skip
                arrays[name] = array
        m = _rebuild(arrays, manifest)
    except (KeyError, TypeError, ValueError, zipfile.BadZipFile, EOFError, OSError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"{path}: a damaged map file ({reason})") from None
    return m, manifest


def _rebuild(a: dict[str, np.ndarray], manifest: dict) -> Map:
    n = len(a["positions"])
    if a["positions"].shape != (n, 3) or any(len(a[k]) != n for k in POINT_ARRAYS):
        raise ValueError("the point arrays differ in length")
    offsets = a["kf_offsets"]
    k = len(a["kf_id"])
    if len(offsets) != k + 1 or offsets[0] != 0 or np.any(np.diff(offsets) < 0):
        raise ValueError("keyframe offsets out of order")
    m_kp = int(offsets[-1])
    if any(len(a[f"kp_{name}"]) != m_kp for name in KEYPOINT_ARRAYS):
        raise ValueError("the keypoint arrays differ in length")
    ids = a["kp_point_ids"]
    if len(ids) and (ids.min() < -1 or ids.max() >= n):
        raise ValueError("a keypoint observes a point that is not in the map")
    m = Map(**{name: a[name] for name in POINT_ARRAYS})
    for i in range(k):
        lo, hi = int(offsets[i]), int(offsets[i + 1])
        m.keyframes.append(KeyFrame(
            int(a["kf_id"][i]), int(a["kf_frame"][i]), float(a["kf_timestamp"][i]),
            a["kf_T_wc"][i].copy(), *(a[f"kp_{name}"][lo:hi].copy() for name in KEYPOINT_ARRAYS),
        ))  # fmt: skip
    m.retired = [
        RetiredKeyFrame(int(i), int(f), float(t), T.copy())
        for i, f, t, T in zip(a["rt_id"], a["rt_frame"], a["rt_timestamp"], a["rt_T_wc"],
                              strict=True)
    ]  # fmt: skip
    for name in COUNTERS:
        setattr(m, name, int(manifest["state"][name]))
    return m


def check_camera(manifest: dict, camera: StereoCamera, where: Path, binary: bool) -> None:
    """Refuse a map made with another camera (intrinsics, resolution or baseline) or
    with descriptors of another kind than the front end's (``binary``: ORB's bytes)."""
    if manifest.get("mode") != "stereo":
        raise InputError(f"{where}: a {manifest.get('mode')} map; only stereo maps are read")
    theirs, ours = manifest["camera"], camera_dict(camera)
    if (theirs["width"], theirs["height"]) != (ours["width"], ours["height"]):
        raise InputError(
            f"{where}: the map is of a {theirs['width']}×{theirs['height']} camera, this one "
            f"is {ours['width']}×{ours['height']}"
        )
    for key, unit in (("fx", "px"), ("fy", "px"), ("cx", "px"), ("cy", "px"), ("baseline", "m")):
        if not math.isclose(theirs[key], ours[key], rel_tol=1e-4, abs_tol=1e-6):
            raise InputError(
                f"{where}: the map is of another camera ({key} {theirs[key]:.6g} {unit}, this "
                f"camera's {ours[key]:.6g} {unit})"
            )
    kind = manifest["descriptor"]
    if (kind["dtype"] == "uint8") != binary:
        mine = "binary ORB descriptors" if binary else "float descriptors (learned)"
        raise InputError(
            f"{where}: the map holds {kind['size']}-long {kind['dtype']} descriptors (front end "
            f"{manifest.get('frontend')}); this front end makes {mine}"
        )
