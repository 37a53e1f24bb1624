"""``aeroinspect sim``: the simulated dark pressure vessel (MuJoCo)."""

import sys
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import cv2
import numpy as np
import typer
from rich.table import Table

from aeroinspect.cli._common import console, err_console, progress_bar, staged_output, write_json
from aeroinspect.datasets.base import Frame
from aeroinspect.datasets.euroc import EurocWriter
from aeroinspect.errors import ConfigError, InputError
from aeroinspect.features import FRONTENDS
from aeroinspect.sim.glide import Glide, loop_route, render_glide, render_route, stereo_rig
from aeroinspect.sim.loop import CameraImages, FlightConfig, FrameRecord, fly
from aeroinspect.sim.mission import load_mission
from aeroinspect.sim.render import ImageEffects, flicker
from aeroinspect.sim.scene import Simulation, stereo_features
from aeroinspect.sim.vehicle import StereoRig
from aeroinspect.sim.world import PLATES, VesselConfig
from aeroinspect.slam.tracking import TrackerConfig
from aeroinspect.trajectory import Trajectory

app = typer.Typer(
    help="Closed-loop inspection of a simulated dark pressure vessel.", no_args_is_help=True
)

LIGHT_HELP = "Spotlight level (1.0: the default dark vessel, first frame mean grey < 30)."
PLATES_HELP = (
    "The steel's texture: 'unique' (no two places alike) or 'tiled' (one 3.3 m tile over every "
    "plate: the vessel repeats itself, a worst case for place recognition)."
)
PlatesOption = Annotated[str, typer.Option(help=PLATES_HELP)]
_CHOICES = ", ".join(repr(p) for p in PLATES)


def _plates(plates: str) -> str:
    if plates not in PLATES:
        raise ConfigError(f"unknown --plates {plates!r}; choose one of {', '.join(PLATES)}")
    return plates


def _effects(noise: float, blur: float, flicker_depth: float, seed: int) -> ImageEffects:
    if noise < 0 or blur < 0 or not 0 <= flicker_depth < 1:
        raise ConfigError("--noise and --blur must be ≥ 0 and --flicker in [0, 1)")
    schedule = flicker(flicker_depth) if flicker_depth > 0 else None
    return ImageEffects(noise=noise, blur=blur, light=schedule, seed=seed)


def _config(
    frontend: str,
    light: float,
    effects: ImageEffects,
    seed: int,
    lockstep: bool = False,
    cpu_factor: float = 1.0,
    trace: Path | None = None,
    mapping: str = "thread",
    plates: str = PLATES[0],
) -> FlightConfig:
    if frontend not in FRONTENDS:
        raise ConfigError(f"unknown front end {frontend!r}; choose one of {', '.join(FRONTENDS)}")
    if light <= 0:
        raise ConfigError(f"--light must be positive, got {light}")
    if not cpu_factor > 0:
        raise ConfigError(f"--cpu-factor must be positive, got {cpu_factor}")
    if lockstep and trace is not None:
        raise ConfigError("--lockstep and --latency-trace exclude each other")
    latencies = None if trace is None else read_latency_trace(trace)
    return FlightConfig(
        frontend=frontend, light=light, effects=effects, seed=seed, lockstep=lockstep,
        cpu_factor=cpu_factor, latency_trace=latencies, tracker=TrackerConfig(mapping=mapping),
        vessel=VesselConfig(plates=_plates(plates)),
    )  # fmt: skip


def _changed_vessel(vessel: VesselConfig, grow: list[str], add: list[str]) -> VesselConfig:
    """The vessel with ``--grow I:F`` and ``--add CLASS:X:ANGLE:HALF`` applied."""
    from aeroinspect.sim.world import PatchSpec, patch_layout
    from aeroinspect.textures import CORROSION_CLASSES

    grown = []
    for text in grow:
        try:
            i, f = text.split(":")
            grown.append((int(i), float(f)))
        except ValueError:
            raise ConfigError(f"--grow {text!r}: expected I:F (patch index, factor)") from None
        if grown[-1][1] <= 0:
            raise ConfigError(f"--grow {text!r}: the factor must be > 0")
    added = []
    for text in add:
        try:
            kind, x, angle, half = text.split(":")
            spec = PatchSpec(kind, float(x), float(np.radians(float(angle))),
                             (float(half) / 100, float(half) / 100))  # fmt: skip
        except ValueError:
            raise ConfigError(f"--add {text!r}: expected CLASS:X:ANGLE:HALF") from None
        if kind not in CORROSION_CLASSES:
            raise ConfigError(f"--add {text!r}: class one of {', '.join(CORROSION_CLASSES)}")
        added.append(spec)
    changed = replace(vessel, grow=tuple(grown), add=tuple(added))
    try:
        patch_layout(changed)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    return changed


def read_latency_trace(path: Path) -> dict[int, float]:
    """The per-frame latencies (ms) of a flight's ``latency.json``."""
    import json

    try:
        data = json.loads(path.read_text())
        table = data["latency_ms"]
        latencies = {int(k): float(v) for k, v in table.items()}
    except FileNotFoundError:
        raise InputError(f"{path}: no such latency trace") from None
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise InputError(
            f"{path}: not a latency trace (a JSON object with 'latency_ms': {{frame: ms}}): {exc}"
        ) from None
    bad = [k for k, v in latencies.items() if not (v >= 0 and np.isfinite(v)) or k < 0]
    if bad:
        raise InputError(f"{path}: frame {bad[0]} has a latency that is not a finite ms ≥ 0")
    return latencies


@app.command("features")
def features_command(
    light: Annotated[float, typer.Option(help=LIGHT_HELP)] = 1.0,
    noise: Annotated[float, typer.Option(help="Gaussian sensor noise σ (grey levels).")] = 0.0,
    frontends: Annotated[str, typer.Option(help="Comma-separated front ends.")] = "orb,agcwd,afe",
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the table.")] = None,
    plates: PlatesOption = PLATES[0],
) -> None:
    """Table 3.1 of the thesis: ORB points (left/right) and good stereo matches on the first
    stereo frame in the dark vessel, per front end."""
    names = tuple(n.strip() for n in frontends.split(",") if n.strip())
    unknown = [n for n in names if n not in FRONTENDS]
    if unknown or not names:
        raise ConfigError(f"unknown front end(s) {unknown}; choose from {', '.join(FRONTENDS)}")
    if light <= 0:
        raise ConfigError(f"--light must be positive, got {light}")
    mission = load_mission("default")
    with Simulation(
        VesselConfig(light=light, plates=_plates(plates)),
        tuple(mission.start),
        _effects(noise, 0, 0, 0),
    ) as sim:
        left, right, _ = sim.camera.pair(sim.data)
    rows = stereo_features(left, right, names)
    base = next((r.good_matches for r in rows if r.frontend == "orb"), None)
    table = Table(
        title=f"first stereo frame, dark vessel (light {light}, mean grey {left.mean():.1f})"
    )
    for col in ("front end", "ORB points left", "ORB points right", "good matches", "× orb"):
        table.add_column(col, justify="left" if col == "front end" else "right")
    for r in rows:
        ratio = f"{r.good_matches / base:.2f}" if base else "-"
        table.add_row(
            r.frontend, str(r.left_points), str(r.right_points), str(r.good_matches), ratio
        )
    console.print(table)
    if json_path is not None:
        write_json(json_path, {"light": light, "noise": noise, "mean_grey": float(left.mean()),
                               "rows": [r.__dict__ for r in rows]})  # fmt: skip


@app.command("run")
def run_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="Output folder.")],
    mission: Annotated[str, typer.Option(help="'default' or a mission YAML file.")] = "default",
    frontend: Annotated[str, typer.Option(help=f"One of {', '.join(FRONTENDS)}.")] = "afe",
    light: Annotated[float, typer.Option(help=LIGHT_HELP)] = 1.0,
    noise: Annotated[float, typer.Option(help="Gaussian sensor noise σ (grey levels).")] = 0.0,
    blur: Annotated[float, typer.Option(help="Gaussian blur σ (px).")] = 0.0,
    flicker_depth: Annotated[
        float, typer.Option("--flicker", help="Light flicker depth (2 Hz).")
    ] = 0.0,
    seed: Annotated[int, typer.Option(help="Seed of the IMU and image noise.")] = 0,
    video: Annotated[bool, typer.Option(help="Write left.mp4 (raw | enhanced).")] = True,
    detector: Annotated[
        Path | None,
        typer.Option(
            "--detect", help="AMCD checkpoint (default: the built-in synthetic-data one)."
        ),
    ] = None,
    no_detect: Annotated[bool, typer.Option("--no-detect", help="Run no detector.")] = False,
    classifier: Annotated[
        Path | None,
        typer.Option(help="Crop classifier naming the boxes' classes (default: the built-in)."),
    ] = None,
    no_classifier: Annotated[
        bool, typer.Option("--no-classifier", help="Keep the detector's own classes.")
    ] = False,
    allow_fail: Annotated[bool, typer.Option(help="Exit 0 even when the mission fails.")] = False,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the summary.")] = None,
    lockstep: Annotated[
        bool,
        typer.Option(help="The VO instantaneous in simulated time (no latency, no drops)."),
    ] = False,
    cpu_factor: Annotated[
        float,
        typer.Option(
            help="A pose's latency = the VO thread's CPU time × this (3: a computer three "
            "times slower than this one)."
        ),
    ] = 1.0,
    latency_trace: Annotated[
        Path | None,
        typer.Option(help="Replay the latencies of an earlier run's latency.json."),
    ] = None,
    mapping: Annotated[
        str, typer.Option(help="The VO's local BA: 'thread' (off the tracking path) or 'inline'.")
    ] = "thread",
    grow: Annotated[
        list[str] | None,
        typer.Option(help="Re-inspection: patch I's sides × F (I:F; repeat for more)."),
    ] = None,
    add: Annotated[
        list[str] | None,
        typer.Option(
            help="Re-inspection: a new patch CLASS:X:ANGLE:HALF (x along the vessel in m, "
            "the angle round it in degrees, 0 = +y, 90 = the ceiling; half side in cm)."
        ),
    ] = None,
    save_map: Annotated[
        Path | None,
        typer.Option(
            help="Write the VO's map here, in the vessel's frame, if the mission completes."
        ),
    ] = None,
    load_map: Annotated[
        Path | None,
        typer.Option(help="Localise in a map an earlier flight saved (hover until localised)."),
    ] = None,
    loop_closure: Annotated[
        bool, typer.Option(help="The VO's place recognition and loop correction.")
    ] = False,
    plates: PlatesOption = PLATES[0],
) -> None:
    """Fly a mission in the dark vessel on the VO pose alone; write trajectories, plan,
    video, per-frame statistics, the VO's latencies (latency.json) and an HTML report into
    OUTPUT. Each pose reaches the estimator after the VO's compute time; a frame that comes
    while the VO is busy waits in a one-frame slot, and one replaced there is dropped
    (--lockstep: neither).

    Example: aeroinspect sim run -o out/sim --frontend afe
    """
    from aeroinspect.sim.inspection import run_inspection

    plan = load_mission(mission)
    effects = _effects(noise, blur, flicker_depth, seed)
    config = _config(frontend, light, effects, seed, lockstep, cpu_factor, latency_trace, mapping,
                     plates)  # fmt: skip
    config = replace(config, vessel=_changed_vessel(config.vessel, grow or [], add or []),
                     load_map=load_map, save_map=save_map,
                     tracker=replace(config.tracker, loop_closure=loop_closure))  # fmt: skip
    if load_map is not None:
        from aeroinspect.slam.mapfile import read_manifest

        read_manifest(load_map)  # a bad file fails before the flight
    model = None if no_detect else _detector(detector)
    second = None if no_detect or no_classifier else _classifier(classifier)
    with staged_output(output) as staging:
        folder = staging.path_for(output)
        what = f"{plan.length():.1f} m, {len(plan.waypoints)} waypoints"
        console.print(f"flying mission {plan.name!r} ({what}) with {frontend} …")
        summary = run_inspection(plan, config, folder, video, model, second)
    _print_summary(summary, output)
    if json_path is not None:
        write_json(json_path, summary)
    if summary["outcome"] != "completed":
        message = (
            f"mission {summary['outcome']}: {summary['reason']} (report: {output / 'report.html'})"
        )
        if not allow_fail:
            raise InputError(message + "; pass --allow-fail to exit 0")
        console.print(f"[yellow]{message}")


def _classifier(path: Path | None):
    from aeroinspect.detect import BUILTIN_CLASSIFIER
    from aeroinspect.detect.classify import load_classifier

    if path is None and not BUILTIN_CLASSIFIER.is_file():
        raise InputError(
            f"{BUILTIN_CLASSIFIER}: the built-in classifier is missing; pass --classifier or "
            "--no-classifier"
        )
    return load_classifier(BUILTIN_CLASSIFIER if path is None else path)


def _detector(path: Path | None):
    from aeroinspect.detect import BUILTIN_WEIGHTS
    from aeroinspect.detect.train import load_model

    if path is None and not BUILTIN_WEIGHTS.is_file():
        raise InputError(
            f"{BUILTIN_WEIGHTS}: the built-in detector is missing; pass --detect or --no-detect"
        )
    return load_model(BUILTIN_WEIGHTS if path is None else path)


def _print_summary(summary: dict, output: Path) -> None:
    table = Table(title=f"sim run: {summary['outcome']}")
    table.add_column("what")
    table.add_column("value", justify="right")
    keys = ("frontend", "latency_model", "waypoints_reached", "waypoints_within_0.25m_truth",
            "frames", "frames_tracked", "vo_frames_dropped", "vo_rate_hz", "latency_ms_median",
            "latency_ms_p95", "latency_ms_max", "tracking_error_rms_m", "estimator_error_rms_m",
            "vo_ate_rmse_m", "vo_ate_rmse_se3_m", "real_time_factor", "detection_map50", "defects",
            "defects_found_share", "defects_position_error_mean_m", "map_loaded",
            "localised_at_s", "map_saved", "loops_closed")  # fmt: skip
    for key in keys:
        value = summary.get(key)
        if value is None and key.startswith(("map_", "localised", "loops")):
            continue  # a flight without maps or loop closure
        table.add_row(key, f"{value:.4f}" if isinstance(value, float) else str(value))
    console.print(table)
    console.print(f"report: {output / 'report.html'}")


@app.command("glide")
def glide_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="Dataset folder (EuRoC).")],
    frames: Annotated[int, typer.Option(help="Frames at the camera's 20 Hz.")] = 60,
    light: Annotated[float, typer.Option(help="Spotlight level (1.0: the dark vessel).")] = 1.0,
    texture: Annotated[float, typer.Option(help="Plate contrast (below 1: low texture).")] = 1.0,
    noise: Annotated[float, typer.Option(help="Gaussian sensor noise σ (grey levels).")] = 0.0,
    start: Annotated[str, typer.Option(help="Start position x,y,z (m).")] = "1.0,0.0,0.0",
    heading: Annotated[float, typer.Option(help="Initial heading (deg; 0: down the vessel).")] = (
        0.0
    ),
    velocity: Annotated[str, typer.Option(help="Velocity vx,vy,vz (m/s).")] = "0.25,0.05,0.0",
    yaw_rate: Annotated[float, typer.Option(help="Yaw rate (deg/s).")] = 4.0,
    seed: Annotated[int, typer.Option(help="Seed of the noise and textures.")] = 0,
    marker: Annotated[
        str | None,
        typer.Option(
            help="ID:SIDE:Y:Z: an ArUco marker (DICT_4X4_50, side in m) on the far end cap at "
            "(y, z); its pose is written to marker.json."
        ),
    ] = None,
    plates: PlatesOption = PLATES[0],
) -> None:
    """Render a scripted glide through the vessel open loop (no controller, no odometry in
    the loop) as an EuRoC stereo dataset with true poses, so that every front end can be
    compared on the same frames.

    Example: aeroinspect sim glide -o out/glide --light 0.5 --noise 2
    """
    if frames < 2 or light <= 0 or noise < 0 or texture < 0:
        raise ConfigError("--frames must be ≥ 2, --light > 0, --texture and --noise ≥ 0")
    glide = Glide(_triple(start, "--start"), heading, _triple(velocity, "--velocity"), yaw_rate,
                  frames)  # fmt: skip
    vessel = VesselConfig(light=light, texture=texture, seed=seed, marker=_marker(marker),
                          plates=_plates(plates))  # fmt: skip
    with staged_output(output) as staging:
        folder = staging.path_for(output)
        count = render_glide(folder, glide, vessel, _effects(noise, 0, 0, seed))
        if vessel.marker is not None:
            _write_marker(folder / "marker.json", vessel)
    console.print(f"wrote {count} stereo frames to {output}")


def _marker(text: str | None) -> tuple[int, float, float, float] | None:
    """``--marker ID:SIDE:Y:Z``."""
    if text is None:
        return None
    try:
        marker_id, side, y, z = text.split(":")
        out = (int(marker_id), float(side), float(y), float(z))
    except ValueError:
        raise ConfigError(f"--marker {text!r}: expected ID:SIDE:Y:Z, e.g. 7:0.4:0.7:0.3") from None
    if out[0] < 0 or out[1] <= 0:
        raise ConfigError(f"--marker {text!r}: the id must be ≥ 0 and the side > 0")
    return out


def _write_marker(path: Path, vessel: VesselConfig) -> None:
    """The marker's id, side, dictionary and pose in the vessel (4×4), for the record."""
    import json

    from aeroinspect.sim.world import MARKER_DICTIONARY, marker_pose

    marker_id, side, *_ = vessel.marker
    record = {"id": marker_id, "side_m": side, "dictionary": MARKER_DICTIONARY,
              "T_world_marker": marker_pose(vessel).tolist()}  # fmt: skip
    path.write_text(json.dumps(record, indent=1) + "\n")


@app.command("loop")
def loop_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="Dataset folder (EuRoC).")],
    laps: Annotated[int, typer.Option(help="Rounds of the 4 m × 1 m rectangle (10 m each).")] = 4,
    speed: Annotated[float, typer.Option(help="Speed along the sides (m/s).")] = 0.35,
    light: Annotated[float, typer.Option(help="Spotlight level (1.0: the dark vessel).")] = 1.0,
    noise: Annotated[float, typer.Option(help="Gaussian sensor noise σ (grey levels).")] = 0.0,
    seed: Annotated[int, typer.Option(help="Seed of the noise and textures.")] = 0,
    plates: PlatesOption = PLATES[0],
) -> None:
    """Render the loop mission open loop: laps of a rectangle in the vessel, looking along
    each side, back to the start each lap (for loop closure: its true closures are at the
    start), as an EuRoC stereo dataset with true poses.

    Example: aeroinspect sim loop -o out/loop && aeroinspect slam run out/loop -o t --loop-closure
    """
    if laps < 1 or speed <= 0 or light <= 0 or noise < 0:
        raise ConfigError("--laps must be ≥ 1, --speed and --light > 0, --noise ≥ 0")
    route = loop_route(laps, speed=speed)
    vessel = VesselConfig(light=light, seed=seed, plates=_plates(plates))
    with staged_output(output) as staging, progress_bar() as bar:
        task = bar.add_task("rendering", total=route.frames(StereoRig().rate))
        count = render_route(staging.path_for(output), route, vessel, _effects(noise, 0, 0, seed),
                             lambda: bar.advance(task))  # fmt: skip
    console.print(f"wrote {count} stereo frames ({route.length():.1f} m) to {output}")


def _triple(text: str, option: str) -> tuple[float, float, float]:
    try:
        x, y, z = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"{option} {text!r}: expected three numbers x,y,z") from None
    return x, y, z


@app.command("record")
def record_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="Dataset folder (EuRoC).")],
    mission: Annotated[str, typer.Option(help="'default' or a mission YAML file.")] = "default",
    frontend: Annotated[str, typer.Option(help="Front end flying the mission.")] = "afe",
    light: Annotated[float, typer.Option(help=LIGHT_HELP)] = 1.0,
    noise: Annotated[float, typer.Option(help="Gaussian sensor noise σ (grey levels).")] = 0.0,
    seed: Annotated[int, typer.Option(help="Seed of the IMU and image noise.")] = 0,
    colour: Annotated[
        bool, typer.Option(help="Left camera in colour (BGR, without noise and blur).")
    ] = False,
    lockstep: Annotated[
        bool,
        typer.Option(help="The VO instantaneous in simulated time: the same flight every run."),
    ] = False,
    plates: PlatesOption = PLATES[0],
) -> None:
    """Fly a mission and write it as an EuRoC stereo dataset (raw frames, calibration,
    ground-truth left-camera poses) for `slam run`, `eval` and `onboard --replay`
    (with --colour, for the corrosion detector) offline."""
    plan = load_mission(mission)
    config = _config(frontend, light, _effects(noise, 0, 0, seed), seed, lockstep, plates=plates)
    camera_rig = stereo_rig()
    poses: list[tuple[float, np.ndarray]] = []
    with staged_output(output) as staging:
        root = staging.path_for(output)
        writer = EurocWriter(root, camera_rig)

        def keep(record: FrameRecord, images: CameraImages) -> None:
            left = cv2.cvtColor(images.rgb, cv2.COLOR_RGB2BGR) if colour else images.left
            writer.add(Frame(record.index, record.time, left, images.right))
            poses.append((record.time, record.true_cam))

        result = fly(plan, config, keep)
        gt = Trajectory.from_matrices(
            np.array([p[0] for p in poses]), np.array([p[1] for p in poses])
        )
        count = writer.finish(gt)
    outcome = result.outcome + (f": {result.reason}" if result.reason else "")
    console.print(f"wrote {count} stereo frames to {output} (mission {outcome})")


@app.command("dataset")
def dataset_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="Dataset folder.")],
    vessels: Annotated[int, typer.Option(help="Vessels (one seed each).")] = 40,
    views: Annotated[int, typer.Option(help="Views a vessel.")] = 50,
    first_seed: Annotated[int, typer.Option(help="The first vessel's seed.")] = 0,
    patches: Annotated[int, typer.Option(help="Corrosion patches a vessel.")] = 14,
    enhancer: Annotated[
        str, typer.Option(help="Enhancement of the images, as the detector gets them onboard.")
    ] = "afe",
    width: Annotated[int, typer.Option(help="Image width (the 752×480 camera scaled).")] = 376,
    held_out: Annotated[
        bool,
        typer.Option(help="A test split of the vessel seeds reserved for evaluation (1000–1099)."),
    ] = False,
    plates: Annotated[
        str,
        typer.Option(help=f"The vessels' plate texturing: 'mixed' (drawn per vessel), {_CHOICES}."),
    ] = "mixed",
    effects: Annotated[
        float,
        typer.Option(
            help="Probability that each sensor effect (motion blur, blur, noise) "
            "degrades a view; 1: every view, as before session 46."
        ),
    ] = 0.5,
    uniform_light: Annotated[
        bool,
        typer.Option(help="Draw the spotlight gain uniform (before session 46), not log-uniform."),
    ] = False,
) -> None:
    """Render a labelled detector dataset from randomised vessels (patch layout, class,
    size, rotation and colour; plate texturing; light, noise, blur and motion blur),
    labelled from the patches' visible pixels, in YOLO and VOC form with a dataset YAML for
    `detect train`.
    Vessel seeds 1000–1099 are kept for evaluation (--held-out) and never trained on."""
    from aeroinspect.enhance.registry import METHODS
    from aeroinspect.sim.dataset import DatasetConfig, write_dataset

    if enhancer not in METHODS:
        raise ConfigError(f"unknown enhancer {enhancer!r}; choose one of {', '.join(METHODS)}")
    if width < 32:
        raise ConfigError(f"--width must be at least 32 px, got {width}")
    drawn = PLATES if plates == "mixed" else (_plates(plates),)
    config = DatasetConfig(vessels, views, first_seed, patches, enhancer=enhancer, width=width,
                           held_out=held_out, plates=drawn, effects=effects,
                           light_log=not uniform_light)  # fmt: skip
    with staged_output(output) as staging, progress_bar() as bar:
        root = staging.path_for(output)
        task = bar.add_task("views", total=vessels * views)
        done = [0]

        def advance(n: int) -> None:
            bar.advance(task, n)
            done[0] += n
            if not err_console.is_terminal and done[0] % views == 0:
                print(f"{done[0]} / {vessels * views} views", file=sys.stderr)

        data = write_dataset(root, config, advance)
        summary = data.read_text().splitlines()[0].lstrip("# ")
    console.print(f"wrote {vessels * views} views to {output} ({summary}); train with:")
    console.print(f"  aeroinspect detect train {output / 'data.yaml'}")
