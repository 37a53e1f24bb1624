"""Cameras: pinhole intrinsics with radial-tangential distortion, and stereo rectification."""

from dataclasses import dataclass

import cv2
import numpy as np

from aeroinspect.errors import ConfigError


@dataclass(frozen=True)
class PinholeCamera:
    """fx, fy, cx, cy in pixels; ``distortion`` = (k1, k2, p1, p2[, k3]); ``size`` = (W, H)."""

    fx: float
    fy: float
    cx: float
    cy: float
    size: tuple[int, int]
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> np.ndarray:
        return np.asarray(self.distortion, dtype=np.float64)


@dataclass(frozen=True)
class StereoRectifier:
    """Row-aligned rectification of a stereo pair (``cv2.stereoRectify``, zero disparity at
    infinity). ``T_right_left`` maps points from the left camera frame to the right one."""

    left: PinholeCamera
    right: PinholeCamera
    T_right_left: np.ndarray

    def __post_init__(self) -> None:
        if self.left.size != self.right.size:
            raise ConfigError(
                f"stereo cameras differ in size: {self.left.size} vs {self.right.size}"
            )
        R, t = self.T_right_left[:3, :3], self.T_right_left[:3, 3:4].astype(np.float64).copy()
        R1, R2, P1, P2, _, _, _ = cv2.stereoRectify(
            self.left.K,
            self.left.D,
            self.right.K,
            self.right.D,
            self.left.size,
            R,
            t,
            flags=cv2.CALIB_ZERO_DISPARITY,
            alpha=0,
        )
        maps = [
            cv2.initUndistortRectifyMap(cam.K, cam.D, Rr, P, cam.size, cv2.CV_16SC2)
            for cam, Rr, P in ((self.left, R1, P1), (self.right, R2, P2))
        ]
        object.__setattr__(self, "_maps", maps)
        object.__setattr__(self, "_inverse_maps", {})  # per side, made on first use
        # an already rectified pair (no distortion, rectification the identity, the
        # rectified intrinsics the cameras' own) maps every pixel onto itself
        # (to 1e-9: far below the 1/32 px of the fixed-point maps)
        same = all(
            not cam.D.any()
            and np.allclose(Rr, np.eye(3), rtol=0, atol=1e-9)
            and np.allclose(P[:, :3], cam.K, rtol=0, atol=1e-9)
            for cam, Rr, P in ((self.left, R1, P1), (self.right, R2, P2))
        )
        object.__setattr__(self, "identity", bool(same))
        object.__setattr__(self, "R_left", R1)
        object.__setattr__(self, "R_right", R2)
        object.__setattr__(self, "P_left", P1)
        object.__setattr__(self, "P_right", P2)

    @property
    def fx(self) -> float:
        """Focal length of the rectified pair (pixels)."""
        return float(self.P_left[0, 0])

    @property
    def baseline(self) -> float:
        """Distance between the rectified optical centres (units of the extrinsics)."""
        return float(-self.P_right[0, 3] / self.P_right[0, 0])

    def __getstate__(self) -> dict:
        """Pickled without the inverse maps (a warm-up's cache; sent to a worker, 4 MB)."""
        return {**self.__dict__, "_inverse_maps": {}}

    def rectify_points(self, xy: np.ndarray) -> np.ndarray:
        """Left-image pixels ``(N, 2)`` → their pixels in the rectified left image."""
        pts = np.asarray(xy, np.float64).reshape(-1, 1, 2)
        out = cv2.undistortPoints(pts, self.left.K, self.left.D, R=self.R_left, P=self.P_left)
        return out.reshape(-1, 2)

    def rectify_one(self, image: np.ndarray, side: int) -> np.ndarray:
        """One image rectified: ``side`` 0 the left, 1 the right."""
        if self.identity:
            return image
        m1, m2 = self._maps[side]
        return cv2.remap(image, m1, m2, cv2.INTER_LINEAR)

    def unrectify_one(self, image: np.ndarray, side: int) -> np.ndarray:
        """The image one camera would take of a view whose rectification is ``image`` (to
        the interpolation of two remaps): a rectified synthetic pair made into raw images
        of this rig, for a warm-up (``cv2.initInverseRectificationMap``)."""
        if self.identity:
            return image
        if side not in self._inverse_maps:  # ~70 ms a side: once
            cam, R, P = (self.left, self.R_left, self.P_left) if side == 0 else (
                self.right, self.R_right, self.P_right
            )  # fmt: skip
            self._inverse_maps[side] = cv2.initInverseRectificationMap(
                cam.K, cam.D, R, P[:, :3], cam.size, cv2.CV_16SC2
            )
        m1, m2 = self._inverse_maps[side]
        return cv2.remap(image, m1, m2, cv2.INTER_LINEAR)

    def rectify(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rectified (left, right) images, same size and dtype as the inputs (the inputs
        themselves when the rectification is the identity)."""
        return self.rectify_one(left, 0), self.rectify_one(right, 1)


@dataclass(frozen=True)
class CameraRig:
    """A mono camera, or a stereo pair (``right`` and ``T_right_left`` set). ``rate`` in Hz."""

    left: PinholeCamera
    rate: float | None = None
    right: PinholeCamera | None = None
    T_right_left: np.ndarray | None = None

    @property
    def stereo(self) -> bool:
        return self.right is not None

    def rectifier(self) -> StereoRectifier:
        if self.right is None or self.T_right_left is None:
            raise ConfigError("this camera is monocular: no stereo rectification")
        return StereoRectifier(self.left, self.right, self.T_right_left)


CAM_YAML_SCHEMA = """\
# CAM.yaml: one camera or a stereo pair (pinhole, radial-tangential distortion).
model: pinhole
width: 752            # pixels
height: 480
fx: 458.654
fy: 457.296
cx: 367.215
cy: 248.375
distortion: [-0.283, 0.074, 0.0002, 0.00002]   # k1 k2 p1 p2 [k3]
rate: 20              # Hz (optional)
right:                # optional: the second camera of a stereo pair
  fx: 457.587
  fy: 456.134
  cx: 379.999
  cy: 255.238
  distortion: [-0.284, 0.075, -0.0001, -0.00004]
  T_right_left: [1, 0, 0, -0.11, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]   # row-major 4x4
"""


def _pinhole(d: dict, size: tuple[int, int], where: str) -> PinholeCamera:
    try:
        dist = tuple(float(v) for v in d.get("distortion", (0.0, 0.0, 0.0, 0.0)))
        if len(dist) not in (4, 5):
            raise ValueError(f"distortion has {len(dist)} values, expected 4 or 5")
        return PinholeCamera(
            float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]), size, dist
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: bad camera entry ({exc})") from None


def rig_from_mapping(data: dict, where: str, size: tuple[int, int] | None = None) -> CameraRig:
    """A :class:`CameraRig` from a CAM.yaml mapping, an ORB-SLAM settings mapping
    (``Camera.fx`` / ``Camera1.fx`` keys) or an EuRoC ``sensor.yaml`` mapping; a missing
    or ill-typed entry is a :class:`ConfigError` naming ``where``."""
    try:
        return _rig(data, where, size)
    except ConfigError:
        raise
    except (AttributeError, KeyError, TypeError, ValueError, OverflowError) as exc:
        what = f"no {exc}" if isinstance(exc, KeyError) else str(exc)
        raise ConfigError(f"{where}: not a camera file this reads ({what})") from None


def _rig(data: dict, where: str, size: tuple[int, int] | None) -> CameraRig:
    if "intrinsics" in data:  # EuRoC sensor.yaml
        fx, fy, cx, cy = (float(v) for v in data["intrinsics"])
        width, height = (int(v) for v in data["resolution"])
        mapping = {
            "fx": fx,
            "fy": fy,
            "cx": cx,
            "cy": cy,
            "distortion": data.get("distortion_coefficients", [0, 0, 0, 0]),
        }
        return CameraRig(_pinhole(mapping, (width, height), where), data.get("rate_hz"))
    for prefix in ("Camera.", "Camera1."):
        if f"{prefix}fx" in data:  # ORB-SLAM settings
            g = {k[len(prefix) :]: v for k, v in data.items() if k.startswith(prefix)}
            dist = [g.get(k, 0.0) for k in ("k1", "k2", "p1", "p2")]
            if "k3" in g:
                dist.append(g["k3"])
            w = data.get("Camera.width", g.get("width"))
            h = data.get("Camera.height", g.get("height"))
            dims = (int(w), int(h)) if w and h else size
            if dims is None:
                raise ConfigError(f"{where}: no Camera.width/height; give the image size")
            rate = data.get("Camera.fps", g.get("fps"))
            return CameraRig(
                _pinhole({**g, "distortion": dist}, dims, where), float(rate) if rate else None
            )
    if data.get("model", "pinhole") != "pinhole":
        raise ConfigError(f"{where}: camera model {data.get('model')!r} is not supported")
    if "width" in data and "height" in data:
        dims = (int(data["width"]), int(data["height"]))
    elif size is not None:
        dims = size
    else:
        raise ConfigError(f"{where}: no width/height; give the image size")
    left = _pinhole(data, dims, where)
    rate = float(data["rate"]) if data.get("rate") else None
    if "right" not in data:
        return CameraRig(left, rate)
    right_d = data["right"]
    try:
        T = np.asarray(right_d["T_right_left"], dtype=np.float64).reshape(4, 4)
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: right.T_right_left must be 16 numbers ({exc})") from None
    return CameraRig(left, rate, _pinhole(right_d, dims, where + " (right)"), T)


def rig_to_mapping(rig: CameraRig) -> dict:
    """The CAM.yaml mapping of a rig (see :data:`CAM_YAML_SCHEMA`)."""

    def cam(c: PinholeCamera) -> dict:
        return {
            "fx": float(c.fx),
            "fy": float(c.fy),
            "cx": float(c.cx),
            "cy": float(c.cy),
            "distortion": [float(v) for v in c.distortion],
        }

    out = {  # plain floats and ints: a KITTI or EuRoC rig parses to NumPy scalars
        "model": "pinhole",
        "width": int(rig.left.size[0]),
        "height": int(rig.left.size[1]),
        **cam(rig.left),
    }
    if rig.rate is not None:
        out["rate"] = float(rig.rate)
    if rig.right is not None and rig.T_right_left is not None:
        out["right"] = {
            **cam(rig.right),
            "T_right_left": [float(v) for v in rig.T_right_left.ravel()],
        }
    return out
