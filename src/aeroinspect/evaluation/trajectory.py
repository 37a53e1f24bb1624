"""Absolute and relative pose errors, computed by evo.

Association by timestamp (``max_diff`` 0.01 s as evo), alignment SE(3) (``-a``), Sim(3)
(``-as``), scale only (``-s``) or none, and the usual statistics. The numbers are evo's
own: this module only adapts our :class:`~aeroinspect.trajectory.Trajectory` and checks
the inputs.
"""

from dataclasses import asdict, dataclass
from enum import Enum

import numpy as np
from evo.core import metrics, sync
from evo.core.trajectory import PoseTrajectory3D

from aeroinspect.errors import InputError
from aeroinspect.trajectory import Trajectory


class Alignment(Enum):
    NONE = "none"
    SE3 = "se3"
    SIM3 = "sim3"
    SCALE = "scale"

    @classmethod
    def from_flags(cls, align: bool, correct_scale: bool) -> "Alignment":
        """evo's flags: ``-a`` → SE3, ``-s`` → scale, ``-as`` → Sim3."""
        if align and correct_scale:
            return cls.SIM3
        if align:
            return cls.SE3
        return cls.SCALE if correct_scale else cls.NONE


RELATIONS = {
    "trans": metrics.PoseRelation.translation_part,
    "full": metrics.PoseRelation.full_transformation,
    "rot": metrics.PoseRelation.rotation_angle_deg,
}


@dataclass(frozen=True)
class ErrorStats:
    """Statistics of a per-pose error (metres, or degrees for ``rot``)."""

    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    matched: int
    estimated: int
    scale: float
    alignment: str

    def as_dict(self) -> dict[str, float | int | str]:
        return asdict(self)


def to_evo(trajectory: Trajectory) -> PoseTrajectory3D:
    wxyz = trajectory.quaternions[:, [3, 0, 1, 2]]
    return PoseTrajectory3D(trajectory.positions.copy(), wxyz, trajectory.timestamps.copy())


def associate(
    reference: Trajectory, estimate: Trajectory, max_diff: float = 0.01, offset: float = 0.0
) -> tuple[PoseTrajectory3D, PoseTrajectory3D]:
    """The matched (reference, estimate) pairs; :class:`InputError` if none match."""
    ref, est = to_evo(reference), to_evo(estimate)
    try:
        return sync.associate_trajectories(ref, est, max_diff=max_diff, offset_2=offset)
    except sync.SyncException as exc:
        raise InputError(f"no matching timestamps within {max_diff} s: {exc}") from None


def _align(ref: PoseTrajectory3D, est: PoseTrajectory3D, alignment: Alignment) -> float:
    if alignment is Alignment.NONE:
        return 1.0
    if len(est.positions_xyz) < 3:
        raise InputError(f"alignment needs at least 3 matched poses, got {len(est.positions_xyz)}")
    _, _, scale = est.align(
        ref,
        correct_scale=alignment in (Alignment.SIM3, Alignment.SCALE),
        correct_only_scale=alignment is Alignment.SCALE,
    )
    return float(scale)


def _stats(
    metric: metrics.PE, matched: int, estimated: int, scale: float, alignment: Alignment
) -> ErrorStats:
    s = metric.get_all_statistics()
    return ErrorStats(
        rmse=float(s["rmse"]),
        mean=float(s["mean"]),
        median=float(s["median"]),
        std=float(s["std"]),
        min=float(s["min"]),
        max=float(s["max"]),
        matched=matched,
        estimated=estimated,
        scale=scale,
        alignment=alignment.value,
    )


def ape(
    reference: Trajectory,
    estimate: Trajectory,
    alignment: Alignment = Alignment.NONE,
    relation: str = "trans",
    max_diff: float = 0.01,
) -> tuple[ErrorStats, np.ndarray, PoseTrajectory3D, PoseTrajectory3D]:
    """Absolute pose error: statistics, the per-pose error ``(M,)`` and the matched
    (reference, aligned estimate) for plotting."""
    ref, est = associate(reference, estimate, max_diff)
    scale = _align(ref, est, alignment)
    metric = metrics.APE(RELATIONS[relation])
    metric.process_data((ref, est))
    return (
        _stats(metric, len(est.timestamps), len(estimate), scale, alignment),
        metric.error,
        ref,
        est,
    )


def rpe(
    reference: Trajectory,
    estimate: Trajectory,
    delta: float = 1.0,
    unit: str = "frames",
    alignment: Alignment = Alignment.NONE,
    relation: str = "trans",
    max_diff: float = 0.01,
) -> tuple[ErrorStats, np.ndarray]:
    """Relative pose error over steps of ``delta`` frames or metres (``unit`` ``m``)."""
    units = {"frames": metrics.Unit.frames, "m": metrics.Unit.meters}
    if unit not in units:
        raise InputError(f"unknown delta unit {unit!r}; use frames or m")
    ref, est = associate(reference, estimate, max_diff)
    scale = _align(ref, est, alignment)
    metric = metrics.RPE(RELATIONS[relation], delta=delta, delta_unit=units[unit], all_pairs=False)
    try:
        metric.process_data((ref, est))
    except metrics.MetricsException as exc:
        raise InputError(f"RPE: {exc}") from None
    return _stats(metric, len(est.timestamps), len(estimate), scale, alignment), metric.error
