"""VO accuracy over every visible sequence, and the baseline the code is held to.

A *case* is (sequence, mode, front end). :func:`run_case` tracks it once per seed and
gives a row: frames, how many were tracked, where tracking was lost, the frame it first
had a pose (monocular initialisation), the RMS ATE (SE(3) for stereo, Sim(3) for
monocular) in metres and as a share of the path, and the median over the seeds.

:func:`compare` holds a fresh table to a baseline: a row is *lost* when it tracks fewer
frames than the baseline did, and *worse* when its ATE grows by more than
``tolerance`` (25 %) over the baseline's, with an absolute floor of ``floor_m`` (0.5 mm:
the still EuRoC drone's ATE is a few tenths of a millimetre, where 25 % is noise).
"""

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aeroinspect.datasets.base import Sequence
from aeroinspect.datasets.detect import open_dataset
from aeroinspect.datasets.room import photo_room
from aeroinspect.errors import InputError
from aeroinspect.evaluation.trajectory import Alignment, ape
from aeroinspect.slam.system import run_mono, run_stereo

SEEDS = (0, 1, 2)


@dataclass(frozen=True)
class Case:
    """One row of the table: ``sequence`` is a key of :data:`SEQUENCES`."""

    sequence: str
    mode: str  # "stereo" or "mono"
    frontend: str

    @property
    def key(self) -> str:
        return f"{self.sequence}/{self.mode}/{self.frontend}"


# sequence name → (opener, ATE association tolerance in seconds)
SEQUENCES: dict[str, tuple[Callable[[Path], Sequence], float]] = {
    "euroc_v101_still": (
        lambda d: open_dataset(
            d / "euroc_v101_micro",
            gt=d / "euroc_v101_micro/groundtruth/V1_01_easy_vicon2gt_asl.csv",
        ),
        0.01,
    ),
    "kitti_seq1": (lambda d: open_dataset(d / "kitti_odom_snippets/KITTI_sequence_1"), 0.01),
    "tum_fr2_desk": (lambda d: open_dataset(d / "tum_rgbd_snippets/fr2_desk_10hz_20f"), 0.02),
    "room": (lambda d: photo_room(d), 0.01),
    "dark_room": (lambda d: photo_room(d, gain=0.05, noise=2.0), 0.01),
}

CASES: tuple[Case, ...] = tuple(
    Case(s, m, f)
    for s, modes in (
        ("euroc_v101_still", ("stereo",)),
        ("kitti_seq1", ("stereo", "mono")),
        ("tum_fr2_desk", ("mono",)),
        ("room", ("stereo", "mono")),
        ("dark_room", ("stereo",)),
    )
    for m in modes
    # the learned front end is stereo only (SPEC §4), with the shipped network
    for f in (("orb", "afe", "learned") if m == "stereo" else ("orb", "afe"))
)

# the subset that `make test` reruns (a couple of minutes on 2 cores)
QUICK: tuple[str, ...] = (
    "kitti_seq1/stereo/orb",
    "kitti_seq1/stereo/afe",
    "kitti_seq1/mono/orb",
    "kitti_seq1/mono/afe",
    "tum_fr2_desk/mono/orb",
    "tum_fr2_desk/mono/afe",
    "euroc_v101_still/stereo/afe",
    "euroc_v101_still/stereo/learned",
)


@dataclass
class Row:
    """A case's result over its seeds (``runs``: one dict per seed) and their medians."""

    key: str
    frames: int
    runs: list[dict] = field(default_factory=list)

    def _median(self, key: str) -> float | None:
        values = [r[key] for r in self.runs]
        return None if None in values else float(np.median(values))

    @property
    def tracked(self) -> int:
        return int(self._median("tracked"))

    @property
    def ate(self) -> float | None:
        return self._median("ate")

    @property
    def ate_pct(self) -> float | None:
        return self._median("ate_pct")

    def as_dict(self) -> dict:
        return {
            "key": self.key,
            "frames": self.frames,
            "tracked": self.tracked,
            "ate": self.ate,
            "ate_pct": self.ate_pct,
            "runs": self.runs,
        }


def run_seed(task: tuple[Case, Path, int]) -> dict:
    """One seed of a case (``task``: case, data folder, seed): its record, with the
    sequence's ``frames`` (the batch engine's unit of work)."""
    case, data, seed = task
    opener, max_diff = SEQUENCES[case.sequence]
    sequence = opener(data)
    if sequence.groundtruth is None:
        raise InputError(f"{sequence.path}: no ground truth to score the VO against")
    run = run_stereo if case.mode == "stereo" else run_mono
    alignment = Alignment.SE3 if case.mode == "stereo" else Alignment.SIM3
    result = run(sequence, case.frontend, seed=seed)
    traj = result.trajectory
    first = next((r["frame"] for r in result.stats if r["state"] == "tracking"), None)
    record: dict = {
        "seed": seed,
        "tracked": len(traj),
        "lost_at": result.lost_at,
        "first": None if first is None else int(first),
        "ate": None,
        "ate_pct": None,
        "seconds": round(result.seconds, 2),
        "frames": len(sequence),
    }
    if len(traj) >= 3:
        stats, *_ = ape(sequence.groundtruth, traj, alignment, max_diff=max_diff)
        path = sequence.groundtruth.between(traj.timestamps[0], traj.timestamps[-1])
        length = path.path_length()
        record["ate"] = float(stats.rmse)
        record["ate_pct"] = float(100 * stats.rmse / length) if length > 0.5 else None
    return record


def assemble(case: Case, records: list[dict]) -> Row:
    """A case's row from its seeds' records (a failed seed, ``{"seed", "error"}``, counts
    as tracking nothing)."""
    frames = next((r["frames"] for r in records if r.get("frames") is not None), 0)
    row = Row(case.key, frames)
    for r in records:
        if r.get("error") is not None:
            r = {"seed": r["seed"], "tracked": 0, "lost_at": None, "first": None, "ate": None,
                 "ate_pct": None, "seconds": None, "error": r["error"]}  # fmt: skip
        row.runs.append({k: v for k, v in r.items() if k != "frames"})
    return row


def run_case(case: Case, data: Path, seeds: tuple[int, ...] = SEEDS) -> Row:
    return assemble(case, [run_seed((case, data, seed)) for seed in seeds])


def write_table(path: Path, rows: list[Row], seeds: tuple[int, ...]) -> None:
    payload = {"seeds": list(seeds), "rows": [r.as_dict() for r in rows]}
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(payload, indent=1) + "\n")
    tmp.replace(path)


def read_table(path: Path) -> dict[str, dict]:
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        rows = json.loads(path.read_text())["rows"]
        return {r["key"]: r for r in rows}
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{path}: not an accuracy table ({exc})") from None


@dataclass(frozen=True)
class Verdict:
    key: str
    status: str  # "ok", "better", "worse", "lost", "new"
    reason: str


def judge(row: dict, base: dict | None, tolerance: float = 0.25, floor_m: float = 5e-4) -> Verdict:
    """``row`` and ``base`` as in :meth:`Row.as_dict` (``runs`` may be a subset of seeds:
    then each seed is held to the baseline's run with the same seed)."""
    key = row["key"]
    if base is None:
        return Verdict(key, "new", "not in the baseline")
    by_seed = {r["seed"]: r for r in base["runs"]}
    pairs = [(r, by_seed[r["seed"]]) for r in row["runs"] if r["seed"] in by_seed]
    if len(pairs) == len(base["runs"]):  # all seeds: compare the medians
        pairs = [(row, base)]
    for new, old in pairs:
        if new["tracked"] < old["tracked"]:
            return Verdict(
                key, "lost", f"tracked {new['tracked']} frames, baseline {old['tracked']}"
            )
        if old["ate"] is not None and (
            new["ate"] is None
            or new["ate"] > max((1 + tolerance) * old["ate"], old["ate"] + floor_m)
        ):
            return Verdict(
                key,
                "worse",
                f"ATE {metres(new['ate'])}, baseline {metres(old['ate'])}"
                f" (+{100 * tolerance:.0f} % allowed)",
            )
    better = all(
        n["tracked"] > o["tracked"]
        or (o["ate"] is not None and n["ate"] is not None and n["ate"] < 0.9 * o["ate"])
        for n, o in pairs
    )
    return Verdict(key, "better" if better else "ok", "")


def metres(value: float | None) -> str:
    """An ATE for a table: millimetres under 0.1 m, metres above, ``—`` for none."""
    if value is None:
        return "—"
    return f"{1e3 * value:.1f} mm" if value < 0.1 else f"{value:.3f} m"
