"""A whole simulated inspection: fly the mission in the closed loop and write everything a
reviewer wants — trajectories, plan, video, per-frame statistics, summary, HTML report.

Files written into ``out`` (a folder the caller stages):
``groundtruth.txt`` / ``estimate_vo.txt`` (left-camera poses, TUM), ``groundtruth_body.txt``
/ ``estimate_body.txt`` (the estimator's body poses, TUM), ``plan.csv``, ``left.mp4``
(raw | enhanced), ``stats.csv``, ``summary.json``, ``report.html``.
"""

import csv
import json
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from aeroinspect.coverage import CoverageMap
from aeroinspect.datasets.media import VideoSink
from aeroinspect.enhance import enhance
from aeroinspect.evaluation.trajectory import Alignment, ape
from aeroinspect.features import FRONTENDS, ORBConfig, ORBExtractor
from aeroinspect.report.flight import (
    defect_figure,
    html_report,
    image_strip,
    sample_strip,
    series_figure,
    trajectory_figures,
)
from aeroinspect.sim.defects import Defect, DefectSurvey
from aeroinspect.sim.loop import CameraImages, FlightConfig, FlightResult, FrameRecord, fly
from aeroinspect.sim.mission import Mission, distance_to_plan
from aeroinspect.sim.world import VesselWorld, build_world, wall_surface
from aeroinspect.trajectory import Trajectory, write_tum

RAW_EVERY = 5  # frames between ORB counts on the raw frame (the "without enhancement" curve)
SAMPLE_EVERY = 40  # frames between kept sample images
COVERAGE_EVERY = 5  # frames between coverage updates (the detector's rate)


def _trajectory(t: np.ndarray, poses: list[np.ndarray]) -> Trajectory:
    if not poses:
        return Trajectory(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 4)))
    return Trajectory.from_matrices(t, np.array(poses))


def run_inspection(
    mission: Mission,
    config: FlightConfig,
    out: Path,
    video: bool = True,
    detector=None,
    classifier=None,
) -> dict[str, object]:
    """Fly and write the outputs into ``out``; returns the summary (also in summary.json).
    ``detector``: an AMCD model run on every fifth frame (detections, defect map);
    ``classifier``: the crop classifier that names its boxes' classes."""
    out.mkdir(parents=True, exist_ok=True)
    world = build_world(replace(config.vessel, light=config.light))
    survey = None
    if detector is not None:
        rig = world.rig
        enhancer_name = FRONTENDS[config.frontend].enhancer
        survey = DefectSurvey(
            detector, world.patches, rig.K, (rig.width, rig.height), enhancer_name,
            baseline=rig.baseline, classifier=classifier,
        )  # fmt: skip
    raw_orb = ORBExtractor(ORBConfig())
    coverage = CoverageMap(wall_surface(world.config))
    enhancer = FRONTENDS[config.frontend].enhancer
    raw_counts: dict[int, int] = {}
    samples: list[tuple[float, np.ndarray, np.ndarray]] = []
    sink = VideoSink(out / "left.mp4", 20.0, 752, 240) if video else None

    def on_frame(record: FrameRecord, images: CameraImages) -> None:
        left = images.left
        keep_sample = record.index % SAMPLE_EVERY == 0
        if sink is not None or keep_sample:
            enhanced = enhance(left, enhancer)
            if sink is not None:
                sink.write(np.hstack([left, enhanced])[::2, ::2])
            if keep_sample:
                samples.append((record.time, left.copy(), enhanced))
        if record.index % RAW_EVERY == 0:
            raw_counts[record.index] = len(raw_orb.extract(left))
        if survey is not None:
            survey(record, images)
        if record.index % COVERAGE_EVERY == 0 and record.vo_cam is not None:
            stereo = images.stereo  # the VO's pose and stereo points: what the drone knows
            pixels = depths = None
            if stereo is not None:
                pixels = stereo.features.xy[stereo.has_depth]
                depths = stereo.points_c[stereo.has_depth, 2]
            coverage.add(record.vo_cam, world.rig.K, (world.rig.width, world.rig.height),
                         pixels, depths)  # fmt: skip

    try:
        result = fly(mission, config, on_frame)
    finally:
        if sink is not None:
            sink.close()
    summary = _write(result, config, out, raw_counts, samples, survey, world, coverage)
    return summary


def _write(
    result: FlightResult,
    config: FlightConfig,
    out: Path,
    raw_counts: dict[int, int],
    samples: list[tuple[float, np.ndarray, np.ndarray]],
    survey: DefectSurvey | None,
    world: VesselWorld,
    coverage: CoverageMap,
) -> dict[str, object]:
    frames = result.frames
    t = np.array([f.time for f in frames])
    truth_cam = _trajectory(t, [f.true_cam for f in frames])
    truth_body = _trajectory(t, [f.true_body for f in frames])
    est_body = _trajectory(t, [f.est_body for f in frames])
    tracked = [f for f in frames if f.vo_cam is not None]
    vo = _trajectory(np.array([f.time for f in tracked]), [f.vo_cam for f in tracked])
    write_tum(out / "groundtruth.txt", truth_cam)
    write_tum(out / "groundtruth_body.txt", truth_body)
    write_tum(out / "estimate_body.txt", est_body)
    write_tum(out / "estimate_vo.txt", vo)
    plan = result.mission.plan()
    np.savetxt(out / "plan.csv", plan, delimiter=",", header="x,y,z", comments="", fmt="%.4f")
    to_plan = distance_to_plan(truth_body.positions, plan)
    est_err = np.linalg.norm(truth_body.positions - est_body.positions, axis=1)
    with (out / "stats.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            ["frame", "time", "state", "features", "raw_orb_features", "stereo", "inliers",
             "waypoint", "mean_grey", "ms_render", "ms_vo", "ms_vo_cpu", "ms_latency", "ms_age",
             "true_x", "true_y", "true_z", "est_x", "est_y", "est_z", "est_error",
             "distance_to_plan"]
        )  # fmt: skip
        for i, f in enumerate(frames):
            p, e = f.true_body[:3, 3], f.est_body[:3, 3]
            writer.writerow(
                [f.index, f"{f.time:.3f}", f.state, f.features, raw_counts.get(f.index, ""),
                 f.stereo, f.inliers, f.waypoint, f"{f.mean_grey:.2f}", f"{f.ms_render:.1f}",
                 f"{f.ms_vo:.1f}", f"{f.ms_vo_cpu:.1f}",
                 *("" if np.isnan(v) else f"{v:.1f}" for v in (f.ms_latency, f.ms_age)),
                 *(f"{v:.4f}" for v in (*p, *e)), f"{est_err[i]:.4f}",
                 f"{to_plan[i]:.4f}"]
            )  # fmt: skip
    summary: dict[str, object] = {
        "mission": result.mission.name,
        "frontend": result.frontend,
        "light": config.light,
        "outcome": result.outcome,
        "reason": result.reason,
        "waypoints": len(result.mission.waypoints),
        "waypoints_reached": len(result.reached),
        "frames": len(frames),
        "frames_tracked": len(tracked),
        **_latency_summary(result),
        "first_frame_mean_grey": frames[0].mean_grey if frames else None,
        "sim_time_s": result.sim_time,
        "wall_time_s": result.wall_time,
        "real_time_factor": result.sim_time / result.wall_time if result.wall_time else None,
        "plan_length_m": result.mission.length(),
        "tracking_error_rms_m": float(np.sqrt(np.mean(to_plan**2))) if len(frames) else None,
        "tracking_error_max_m": float(to_plan.max()) if len(frames) else None,
        "estimator_error_rms_m": float(np.sqrt(np.mean(est_err**2))) if len(frames) else None,
        "map_loaded": None if config.load_map is None else str(config.load_map),
        "localised_at_s": result.localised_at,
        "map_saved": None if result.map_saved is None else str(result.map_saved),
        "loops_closed": result.loops_closed,
    }
    summary |= _waypoint_check(result, truth_body)
    if len(tracked) >= 3:
        raw, *_ = ape(truth_cam, vo, Alignment.NONE, max_diff=1e-3)
        aligned, *_ = ape(truth_cam, vo, Alignment.SE3, max_diff=1e-3)
        summary["vo_ate_rmse_m"] = raw.rmse
        summary["vo_ate_rmse_se3_m"] = aligned.rmse
    summary |= coverage.summary()
    coverage.save(out / "coverage.npz")
    defects: list[Defect] = []
    if survey is not None:
        found, defects = survey.summary()
        summary |= {k: v for k, v in found.items() if k != "defects_per_patch"}
        _write_detections(out, survey, defects, found["defects_per_patch"])
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "latency.json").write_text(json.dumps(result.latency_trace(), indent=1) + "\n")
    images = {"coverage_map": coverage.figure()}
    _report(result, out, summary, raw_counts, samples, t, to_plan, est_err, survey, defects, world,
            images)  # fmt: skip
    return summary


def _processed(frames: list[FrameRecord], name: str) -> np.ndarray:
    """A per-frame count, NaN on the frames the VO dropped."""
    return np.array([np.nan if f.dropped else getattr(f, name) for f in frames], float)


def _latency_summary(result: FlightResult) -> dict[str, object]:
    """The VO's rate and the age of the poses the estimator (and so the controller) got."""
    if result.lockstep:
        model = "lockstep (VO instantaneous in simulated time)"
    elif result.replayed or result.replay_missing:
        model = f"replayed trace ({result.replay_missing} frames not in it: measured)"
    else:
        model = f"latency-faithful, CPU time × {result.cpu_factor:g}"
    ages = np.array([f.ms_age for f in result.processed if np.isfinite(f.ms_age)])
    cpu = np.array([f.ms_vo_cpu for f in result.processed])
    summary: dict[str, object] = {
        "latency_model": model,
        "cpu_factor": result.cpu_factor,
        "vo_frames_processed": len(result.processed),
        "vo_frames_dropped": result.dropped,
        "vo_rate_hz": len(result.processed) / result.sim_time if result.sim_time else None,
        "vo_cpu_ms_median": float(np.median(cpu)) if len(cpu) else None,
    }
    if len(ages):
        summary |= {
            "latency_ms_median": float(np.median(ages)),
            "latency_ms_p95": float(np.percentile(ages, 95)),
            "latency_ms_max": float(ages.max()),
        }
    return summary


def _write_detections(out: Path, survey: DefectSurvey, defects: list[Defect], per_patch) -> None:
    with (out / "detections.jsonl").open("w") as handle:
        for d in survey.detections:
            pos = None if d.position is None else [round(float(v), 4) for v in d.position]
            box = [round(v, 1) for v in d.box]
            row = {"frame": d.frame, "time": round(d.time, 3), "class": d.kind,
                   "score": round(d.score, 4), "box": box, "position": pos,
                   "width_m": None if d.width_m is None else round(d.width_m, 4),
                   "height_m": None if d.height_m is None else round(d.height_m, 4),
                   "covariance": None if d.covariance is None
                   else d.covariance.round(8).tolist()}  # fmt: skip
            handle.write(json.dumps(row) + "\n")
    listed = [
        {"class": f.kind, "position": [round(float(v), 4) for v in f.position],
         "position_sigma_m": [round(float(v), 4) for v in np.sqrt(np.diag(f.covariance))],
         "width_m": round(f.width_m, 3), "height_m": round(f.height_m, 3),
         "score": round(f.score, 4), "confidence": round(f.confidence, 4),
         "detections": f.detections, "frames": f.frames, "confirmed": f.confirmed,
         "best_frame": f.best_frame,
         "votes": {k: round(v, 4) for k, v in f.votes.items()}}
        for f in defects
    ]  # fmt: skip
    (out / "defects.json").write_text(
        json.dumps({"defects": listed, "patches": per_patch}, indent=2) + "\n"
    )
    for k, f in enumerate(defects, 1):  # each defect's best view, for `report compare`
        crop = survey.crops.get((f.best_frame, tuple(f.best_box)))
        if crop is not None:
            (out / "crops").mkdir(exist_ok=True)
            cv2.imwrite(str(out / "crops" / f"defect_{k}.png"), crop)


def _waypoint_check(result: FlightResult, truth_body: Trajectory) -> dict[str, object]:
    """Every waypoint judged on the ground truth: the closest the UAV came to it."""
    if len(truth_body) == 0:
        return {}
    closest = [
        float(np.linalg.norm(truth_body.positions - w.position, axis=1).min())
        for w in result.mission.waypoints
    ]
    return {
        "waypoint_closest_m": [round(c, 3) for c in closest],
        "waypoints_within_0.25m_truth": int(sum(c <= 0.25 for c in closest)),
    }


def _report(
    result: FlightResult,
    out: Path,
    summary: dict[str, object],
    raw_counts: dict[int, int],
    samples: list[tuple[float, np.ndarray, np.ndarray]],
    t: np.ndarray,
    to_plan: np.ndarray,
    est_err: np.ndarray,
    survey: DefectSurvey | None,
    defects: list[Defect],
    world: VesselWorld,
    extra: dict[str, bytes],
) -> None:
    frames = result.frames
    T_cb = np.linalg.inv(world.rig.T_body_cam())
    vo_xyz = np.array(  # the body position the VO implies (the truth is a body position)
        [(f.vo_cam @ T_cb)[:3, 3] if f.vo_cam is not None else [np.nan] * 3 for f in frames]
    ).reshape(-1, 3)
    truth = np.array([f.true_body[:3, 3] for f in frames]).reshape(-1, 3)
    lost = truth[-1] if result.outcome == "lost" and len(truth) else None
    images = trajectory_figures(
        result.mission.plan(),
        truth,
        vo_xyz,
        (world.config.length, world.config.radius),
        world.config.pipes,
        np.array([p.centre for p in world.patches]).reshape(-1, 3),
        lost,
    )
    if len(frames):
        raw = np.array([raw_counts.get(f.index, np.nan) for f in frames], float)
        images["tracking"] = series_figure(
            t,
            {
                "error [m]": {"true path to plan": to_plan, "estimate to truth": est_err},
                "features (left image)": {
                    f"{result.frontend} front end": _processed(frames, "features"),
                    "plain ORB on the raw frame": raw,
                    "VO inliers": _processed(frames, "inliers"),
                },
                "mean grey level": {"raw left frame": np.array([f.mean_grey for f in frames])},
            },
        )
    if samples:
        picks = (
            samples
            if len(samples) <= 4
            else [samples[i] for i in np.linspace(0, len(samples) - 1, 4).astype(int)]
        )
        images["frames_before_and_after_enhancement"] = sample_strip(picks)
    if survey is not None:
        images["defect_map"] = defect_figure(
            world.patches, survey.seen, defects, (world.config.length, world.config.radius)
        )
        if survey.best:
            images["strongest_detections"] = image_strip([b[2] for b in survey.best])
    images |= extra
    title = f"aeroinspect: simulated vessel inspection ({result.frontend}) — {result.outcome}"
    hidden = ("waypoint_closest_m", "defects_per_patch")
    shown = {k: v for k, v in summary.items() if k not in hidden}
    table = None if survey is None else defect_rows(defects, survey)
    (out / "report.html").write_text(html_report(title, shown, images, table))


def defect_rows(defects: list[Defect], survey: DefectSurvey) -> list[dict[str, object]]:
    """The report's defect table: where each defect is on the vessel, its size, class,
    confidence, the frames it was seen in, whether that confirms it (else a candidate to
    look at again), and its best view; confirmed defects first."""
    rows = []
    ordered = sorted(range(len(defects)), key=lambda k: not defects[k].confirmed)
    for k in ordered:
        d = defects[k]
        x, y, z = (float(v) for v in d.position)
        sigma = float(np.sqrt(np.trace(d.covariance) / 3))
        crop = survey.crops.get((d.best_frame, tuple(d.best_box)))
        ok, png = cv2.imencode(".png", crop) if crop is not None else (False, None)
        rows.append({
            "id": k + 1, "class": d.kind, "confidence": round(d.confidence, 2),
            "along the vessel_m": round(x, 2),
            "round the axis_deg": round(float(np.degrees(np.arctan2(z, y))), 0),
            "position sigma_cm": round(100 * sigma, 1),
            "size_cm": f"{100 * d.width_m:.0f} × {100 * d.height_m:.0f}",
            "frames": len(d.frames),
            "seen": f"{d.frames[0]}–{d.frames[-1]}" if d.frames else "–",
            "status": "confirmed" if d.confirmed else "candidate: look again",
            "thumbnail": png.tobytes() if ok else None,
        })  # fmt: skip
    return rows
