"""``aeroinspect slam``: visual odometry over a dataset."""

import csv
import itertools
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.progress import Progress

from aeroinspect.cli._common import console, progress_bar, staged_output, write_json
from aeroinspect.cli.eval import CpusPerTask, Ray, Threads, run_batch
from aeroinspect.datasets.detect import open_dataset
from aeroinspect.errors import InputError
from aeroinspect.evaluation.table import markdown
from aeroinspect.evaluation.trajectory import Alignment, ape
from aeroinspect.features import FRONTENDS
from aeroinspect.slam.loop import LoopConfig
from aeroinspect.slam.system import RunResult, run_mono, run_stereo
from aeroinspect.slam.tracking import TrackerConfig
from aeroinspect.trajectory import write_tum

app = typer.Typer(help="Visual odometry: monocular and stereo.", no_args_is_help=True)


def _numbered(path: Path, run: int, runs: int) -> Path:
    """``path`` itself for a single run, ``stem_<run>.suffix`` for each of several."""
    return path if runs == 1 else path.with_name(f"{path.stem}_{run}{path.suffix}")


def _live(bar: Progress, label: str, total: int) -> Callable[[dict], None]:
    """A progress callback showing state, map, inliers and frame rate."""
    task = bar.add_task(label, total=total)
    start = time.perf_counter()
    done = itertools.count(1)

    def show(row: dict) -> None:
        fps = next(done) / max(time.perf_counter() - start, 1e-9)
        text = f"{label}: {row['state']}, map {row['map']}, {row['inliers']} inliers, {fps:.1f} fps"
        bar.update(task, advance=1, description=text)

    return show


def _summary(
    result: RunResult, sequence, monocular: bool, seed: int, corrected: bool = False
) -> dict[str, object]:
    """The run's record; with ``corrected`` its ATE is the final map's trajectory's."""
    traj = result.corrected if corrected else result.trajectory
    summary: dict[str, object] = {
        "seed": seed,
        "processed": result.frames,
        "tracked": len(result.trajectory),
        "lost_at": result.lost_at,
        "losses": result.losses,
        "resets": result.resets,
        "keyframes": sum(r["keyframe"] for r in result.stats),
        "fps": len(result.stats) / max(result.seconds, 1e-9),
        "loops": [asdict(c) for c in result.closures],
    }
    if result.asset is not None:
        summary["asset"] = result.asset
    if sequence.groundtruth is not None and len(traj) >= 3:
        alignment = Alignment.SIM3 if monocular else Alignment.SE3
        err, *_ = ape(sequence.groundtruth, traj, alignment, max_diff=0.02)
        summary["ate_rmse"] = err.rmse
        summary["ate_alignment"] = alignment.value
        summary["ate_matched"] = err.matched
    return summary


def _failure(result: RunResult, reinit: bool) -> str | None:
    """What went wrong in a run, in one phrase (None: nothing)."""
    if len(result.trajectory) == 0:
        return f"tracking never initialised in {result.frames} frames"
    if result.lost_at is None:
        return None
    if reinit:
        where = ", ".join(str(f) for f in result.losses)
        return f"tracking lost {len(result.losses)} time(s) (frames {where}); a new map each time"
    return f"tracking lost at frame {result.lost_at}; the trajectory ends there"


@app.command("run")
def run_command(
    dataset: Annotated[Path, typer.Argument(help="Dataset folder (EuRoC, KITTI stereo, …).")],
    output: Annotated[Path, typer.Option("--output", "-o", help="TUM trajectory to write.")],
    frontend: Annotated[str, typer.Option(help=f"One of {', '.join(FRONTENDS)}.")] = "afe",
    stats: Annotated[Path | None, typer.Option(help="Per-frame statistics (CSV).")] = None,
    gt: Annotated[Path | None, typer.Option("--gt", help="Ground truth elsewhere.")] = None,
    camera: Annotated[Path | None, typer.Option(help="Camera file, where needed.")] = None,
    allow_lost: Annotated[bool, typer.Option(help="Exit 0 even when tracking is lost.")] = False,
    reinit: Annotated[
        bool, typer.Option(help="After a loss start a new map and go on (resets are counted).")
    ] = False,
    runs: Annotated[int, typer.Option(help="Runs; run i uses seed + i, files get _i.")] = 1,
    culling: Annotated[
        bool, typer.Option(help="ORB-SLAM's map-point and keyframe culling.")
    ] = False,
    seed: Annotated[int, typer.Option(help="Seed of run 0 (OpenCV's RANSAC).")] = 0,
    mapping: Annotated[
        str,
        typer.Option(
            help="Local BA on its own thread, applied when ready ('thread'), or at each "
            "keyframe before the next frame ('inline': reproducible to the bit)."
        ),
    ] = "thread",
    keypoint_model: Annotated[
        Path | None,
        typer.Option(help="Network of the learned front end (default: the shipped one)."),
    ] = None,
    mono: Annotated[
        bool | None,
        typer.Option(
            "--mono/--stereo", help="Monocular or stereo (default: stereo when the data has it)."
        ),
    ] = None,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the summary.")] = None,
    save_map: Annotated[
        Path | None, typer.Option(help="Save the map at the end (stereo; a versioned zip).")
    ] = None,
    load_map: Annotated[
        Path | None,
        typer.Option(help="Localise in a saved map, in its world frame (it adds no keyframe)."),
    ] = None,
    loop_closure: Annotated[
        bool,
        typer.Option(
            help="Place recognition and loop closure (stereo: SE(3), monocular: Sim(3)); the "
            "trajectory written is then the one the final map gives (every frame on its "
            "keyframe)."
        ),
    ] = False,
    vocabulary: Annotated[
        Path | None,
        typer.Option(help="Vocabulary of --loop-closure (default: the shipped one)."),
    ] = None,
    fiducial: Annotated[
        str | None,
        typer.Option(
            help="ID:SIDE[:DICTIONARY]: an ArUco marker (side in m) that fixes the asset frame; "
            "the trajectory and a saved map are given in the marker's frame (stereo)."
        ),
    ] = None,
) -> None:
    """Track a dataset (stereo, or monocular up to scale); write the trajectory up to where
    tracking stopped (with --reinit: every tracked frame, each new map placed at the last
    tracked pose).

    Example: aeroinspect slam run ../shared/data/euroc_v101_micro -o traj.txt --frontend afe
    """
    if runs < 1:
        raise InputError("--runs must be at least 1")
    sequence = open_dataset(dataset, camera=camera, gt=gt)
    monocular = (not sequence.rig.stereo) if mono is None else mono
    if not monocular and not sequence.rig.stereo:
        raise InputError(f"{dataset}: no right camera; use --mono")
    if monocular and (save_map or load_map):
        raise InputError("--save-map and --load-map need stereo (a monocular map has no scale)")
    marker = None
    if fiducial is not None:
        from aeroinspect.slam.fiducial import parse_marker

        if monocular or load_map is not None:
            raise InputError("--fiducial needs stereo and no --load-map (the map fixes its frame)")
        marker = parse_marker(fiducial)
    loop = LoopConfig(vocabulary=vocabulary)
    if loop_closure and vocabulary is not None:
        from aeroinspect.slam.places import Vocabulary

        Vocabulary.load(vocabulary)  # a bad file fails before any frame is tracked
    if load_map is not None:
        from aeroinspect.slam.mapfile import read_manifest

        read_manifest(load_map)  # a bad file fails before any frame is tracked
    track = run_mono if monocular else run_stereo
    maps = {} if save_map is None and load_map is None else {"load_map": load_map}
    if marker is not None:
        maps["fiducial"] = marker
    results: list[RunResult] = []
    with staged_output(output) as staging:
        with progress_bar() as bar:
            for i in range(runs):
                show = _live(bar, f"slam ({frontend}) run {i}", len(sequence))
                config = TrackerConfig(culling=culling, mapping=mapping,
                                       loop_closure=loop_closure, loop=loop)  # fmt: skip
                if save_map is not None:
                    maps["save_map"] = staging.path_for(_numbered(save_map, i, runs))
                result = track(sequence, frontend, config, progress=show, seed=seed + i,
                               reinit=reinit, keypoint_model=keypoint_model, **maps)  # fmt: skip
                results.append(result)
        summaries = [
            _summary(r, sequence, monocular, seed + i, loop_closure) for i, r in enumerate(results)
        ]
        for i, result in enumerate(results):
            traj = result.corrected if loop_closure else result.trajectory
            write_tum(staging.path_for(_numbered(output, i, runs)), traj)
            if stats is not None:
                path = staging.path_for(_numbered(stats, i, runs))
                with path.open("w", newline="") as handle:
                    writer = csv.DictWriter(handle, fieldnames=list(result.stats[0]))
                    writer.writeheader()
                    writer.writerows(result.stats)
    if save_map is not None:
        console.print(f"wrote the map {save_map}" + (" (one a run)" if runs > 1 else ""))
    failures = [_failure(r, reinit) for r in results]
    for i, (summary, failure) in enumerate(zip(summaries, failures, strict=True)):
        line = f"run {i}: " if runs > 1 else ""
        line += f"tracked {summary['tracked']}/{len(sequence)} frames, "
        line += f"{summary['keyframes']} keyframes, {summary['fps']:.1f} fps"
        if reinit:
            line += f", {summary['resets']} reset(s)"
        if loop_closure:
            line += f", {len(summary['loops'])} loop(s) closed"
        if "asset" in summary:
            a = summary["asset"]
            spread = f"{100 * a['position_spread_m']:.1f} cm, {a['rotation_spread_deg']:.1f}°"
            line += f", marker seen in {a['sightings']} frames (spread {spread})"
        if "ate_rmse" in summary:
            line += f", ATE ({summary['ate_alignment']}) {summary['ate_rmse']:.4f} m"
        console.print(line + (f" [yellow]({failure})" if failure else ""))
    ates = [
        s["ate_rmse"]
        for s, f in zip(summaries, failures, strict=True)
        if "ate_rmse" in s and f is None
    ]
    report: dict[str, object] = {
        "dataset": str(dataset),
        "frontend": frontend,
        "frames": len(sequence),
        "mode": "mono" if monocular else "stereo",
        "reinit": reinit,
        "runs": summaries,
        "median_ate_rmse": float(np.median(ates)) if ates else None,
    }
    if runs > 1 and ates:
        console.print(
            f"median ATE over {len(ates)} tracked run(s): {report['median_ate_rmse']:.4f} m"
        )
    console.print(
        f"wrote {output}" + (f" (runs as {_numbered(output, 0, runs).name} …)" if runs > 1 else "")
    )
    if json_path is not None:
        write_json(json_path, report | (summaries[0] if runs == 1 else {}))
    failed = [f"run {i}: {f}" if runs > 1 else f for i, f in enumerate(failures) if f]
    if failed:
        message = "; ".join(failed)
        if not allow_lost:
            raise InputError(message + " (pass --allow-lost to exit 0)")
        console.print(f"[yellow]{message}")


@app.command("ablation")
def ablation_command(
    datasets: Annotated[list[Path], typer.Argument(metavar="DATASET...", help="Datasets to run.")],
    frontends: Annotated[
        str, typer.Option(help="Comma-separated front ends (add 'learned' for the network).")
    ] = ",".join(n for n in FRONTENDS if FRONTENDS[n].detector == "orb"),
    keypoint_model: Annotated[
        Path | None,
        typer.Option(help="Network of the learned front end (default: the shipped one)."),
    ] = None,
    runs: Annotated[int, typer.Option(help="Runs per dataset and front end (seed + i).")] = 3,
    seed: Annotated[int, typer.Option(help="Seed of run 0.")] = 0,
    mono: Annotated[
        bool | None,
        typer.Option(
            "--mono/--stereo", help="Force a mode (default: stereo when the data has it)."
        ),
    ] = None,
    json_path: Annotated[
        Path | None, typer.Option("--json", help="Write every run's record.")
    ] = None,
    ray: Ray = None,
    cpus_per_task: CpusPerTask = 1.0,
    threads: Threads = None,
) -> None:
    """The thesis-style table: median RMS ATE per dataset and front end over N runs,
    '-' where most runs lost track (SE3 alignment for stereo, Sim3 for monocular); each
    run a Ray task with --ray."""
    from aeroinspect.evaluation.batch import Job

    names = [f.strip() for f in frontends.split(",") if f.strip()]
    unknown = [n for n in names if n not in FRONTENDS]
    if unknown:
        raise InputError(
            f"unknown front end(s) {', '.join(unknown)}; choose from {', '.join(FRONTENDS)}"
        )
    if runs < 1:
        raise InputError("--runs must be at least 1")
    for path in datasets:  # check every dataset before running any
        sequence = open_dataset(path)
        if sequence.groundtruth is None:
            raise InputError(f"{path}: no ground truth; the table needs it")
        if mono is False and not sequence.rig.stereo:
            raise InputError(f"{path}: no right camera; use --mono")
    mode = "auto" if mono is None else "mono" if mono else "stereo"
    jobs = [
        Job(str(path.resolve()), name, seed + i, mode, path.name,
            None if keypoint_model is None or FRONTENDS[name].detector != "learned"
            else str(keypoint_model.resolve()), i)
        for path in datasets
        for name in names
        for i in range(runs)
    ]  # fmt: skip
    records = run_batch(jobs, ray, cpus_per_task, threads)
    typer.echo(markdown(records))
    if json_path is not None:
        write_json(json_path, {"runs": records})
    failed = [r for r in records if r["error"] is not None]
    for r in failed:
        console.print(f"[red]{r['sequence']} {r['method']} run {r['run']}: {r['error']}")
    if failed:
        raise typer.Exit(1)


@app.command("vocabulary")
def vocabulary_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="Vocabulary file (.npz).")],
    images: Annotated[
        list[Path] | None, typer.Argument(metavar="[IMAGES]...", help="Image files or folders.")
    ] = None,
    vessel_views: Annotated[
        int, typer.Option(help="Also render this many random views of simulated vessels.")
    ] = 0,
    frontend: Annotated[
        str, typer.Option(help="Front end whose descriptors the words are for.")
    ] = "afe",
    words: Annotated[int, typer.Option(help="Words in the vocabulary.")] = 1000,
    iterations: Annotated[int, typer.Option(help="Clustering iterations.")] = 15,
    seed: Annotated[int, typer.Option(help="Seed of the views and of the clustering.")] = 0,
    width: Annotated[
        int, typer.Option(help="Width of the rendered views (4:3 … the rig's).")
    ] = 752,
) -> None:
    """Train the bag-of-words vocabulary of place recognition (loop closure) on the
    descriptors of the front end: k-majority for ORB's binary descriptors, spherical
    k-means for the learned ones.

    Example: aeroinspect slam vocabulary -o vocab.npz --vessel-views 400 leaves/
    """
    from aeroinspect.datasets.media import read_image, resolve_inputs
    from aeroinspect.features import make_runner
    from aeroinspect.slam.places import train_vocabulary

    if frontend not in FRONTENDS:
        raise InputError(f"unknown front end {frontend!r}; choose one of {', '.join(FRONTENDS)}")
    files: list[Path] = []
    for source in resolve_inputs(images) if images else []:
        if source.kind == "video":
            raise InputError(f"{source.path}: a video; pass its frames as images")
        files.extend(source.images or (source.path,))
    if not files and vessel_views <= 0:
        raise InputError("no images: pass image files or folders, or --vessel-views N")
    runner = make_runner(FRONTENDS[frontend])
    descriptors: list[np.ndarray] = []
    with progress_bar() as bar:
        task = bar.add_task("descriptors", total=len(files) + max(vessel_views, 0))
        for path in files:
            descriptors.append(runner(read_image(path))[1].descriptors)
            bar.advance(task)
        if vessel_views > 0:
            from aeroinspect.sim.views import vessel_views as views

            for grey in views(vessel_views, seed, (width, width * 480 // 752)):
                descriptors.append(runner(grey)[1].descriptors)
                bar.advance(task)
    total = sum(len(d) for d in descriptors)
    console.print(f"{len(descriptors)} images, {total} descriptors; clustering {words} words")
    vocab = train_vocabulary(descriptors, words, iterations, seed)
    with staged_output(output) as staging, staging.path_for(output).open("wb") as handle:
        vocab.save(handle)
    used = int((vocab.idf < np.log(len(descriptors))).sum())
    console.print(f"wrote {output}: {len(vocab)} {vocab.kind} words ({used} seen in the images)")
