"""``aeroinspect onboard``: the live runtime on the drone's computer (camera or replay in,
pose to the autopilot, detections and a recording out)."""

import logging
import signal
import sys
import tempfile
import threading
from contextlib import ExitStack, contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer
from rich.live import Live
from rich.table import Table
from rich.text import Text

from aeroinspect.cli._common import console, err_console, write_json
from aeroinspect.errors import ConfigError, InputError
from aeroinspect.features import FRONTENDS

log = logging.getLogger("aeroinspect.onboard")


class _Stderr(logging.Handler):
    """Log lines to whatever ``sys.stderr`` is when they are emitted."""

    def emit(self, record: logging.LogRecord) -> None:
        print(f"{record.levelname.lower()}: {record.getMessage()}", file=sys.stderr)


@contextmanager
def _logging():
    root = logging.getLogger("aeroinspect")
    handler, level = _Stderr(logging.INFO), root.level
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    try:
        yield
    finally:
        root.removeHandler(handler)
        root.setLevel(level)


@contextmanager
def _stop_on_signals(stop: threading.Event):
    """SIGINT and SIGTERM set ``stop`` (the run then flushes and exits) while inside."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def handler(signum, _frame) -> None:
        log.warning("%s: stopping, flushing the recording", signal.Signals(signum).name)
        stop.set()

    for s in previous:
        signal.signal(s, handler)
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _status_text(s: dict) -> str:
    e2e = "–" if s["e2e_ms"] is None else f"{s['e2e_ms']:.0f} ms (p95 {s['e2e_p95_ms']:.0f})"
    text = (
        f"frames {s['frames_in']} in, {s['processed']} done, {s['dropped']} dropped | "
        f"{s['state']}, resets {s['resets']} | e2e {e2e} | sent {s['sent']} | "
        f"detections {s['detections']}"
    )
    if "autopilot" in s:
        text += f" | autopilot {s['autopilot']}"
    return text


def _detector(model: Path, threads: int, classifier: Path | None, stack: ExitStack):
    """The detector in ONNX Runtime, with ``classifier`` as its second stage (None:
    none); checkpoints are exported first."""
    from aeroinspect.detect.deploy import OnnxDetector, export_onnx

    if classifier is not None and classifier.suffix != ".onnx":
        from aeroinspect.detect.classify import export_classifier_onnx, load_classifier

        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory()))
        export_classifier_onnx(load_classifier(classifier), tmp / "classifier.onnx")
        classifier = tmp / "classifier.onnx"
    if model.suffix == ".onnx":
        return OnnxDetector(model, threads, classifier=classifier)
    from aeroinspect.detect.train import load_model

    tmp = Path(stack.enter_context(tempfile.TemporaryDirectory()))
    export_onnx(load_model(model), tmp / "amcd.onnx")
    return OnnxDetector(tmp / "amcd.onnx", threads, classifier=classifier)


def _second_stage(classifier: Path | None, no_classifier: bool, detect: Path | None):
    """The classifier the detector runs with: ``--classifier``, or the built-in one
    unless ``--no-classifier``."""
    from aeroinspect.detect import BUILTIN_CLASSIFIER_ONNX

    if classifier is not None and (no_classifier or detect is None):
        raise InputError("--classifier needs --detect and no --no-classifier")
    if no_classifier or detect is None:
        return None
    if classifier is None and not BUILTIN_CLASSIFIER_ONNX.is_file():
        raise InputError(f"{BUILTIN_CLASSIFIER_ONNX}: the built-in classifier is missing; pass "
                         "--classifier or --no-classifier")  # fmt: skip
    return BUILTIN_CLASSIFIER_ONNX if classifier is None else classifier


def with_map_keyframes(config, map_keyframes: int | None):
    """``config`` with its map bounded to ``--map-keyframes`` (None: the default bound)."""
    from aeroinspect.slam.tracking import TrackerConfig

    if map_keyframes is None:
        return config
    try:
        return replace(config, tracker=TrackerConfig(max_keyframes=map_keyframes))
    except ConfigError as exc:
        raise InputError(f"--map-keyframes: {exc}") from None


def _source(camera, calib, replay, mono, speed, camera_timeout):
    from aeroinspect.datasets.detect import load_rig, open_dataset
    from aeroinspect.onboard.sources import CameraSource, ReplaySource

    if (camera is None) == (replay is None):
        raise InputError("give either --camera SRC --calib CAM.yaml or --replay DATASET")
    if replay is not None:
        sequence = open_dataset(replay, mono=bool(mono), camera=calib)
        stereo = sequence.rig.stereo if mono is None else not mono
        if stereo and not sequence.rig.stereo:
            raise InputError(f"{replay}: no right camera; use --mono")
        return ReplaySource(sequence, speed, mono=not stereo), not stereo
    if calib is None:
        raise InputError("--camera needs --calib CAM.yaml (the camera's calibration)")
    rig = load_rig(calib)
    stereo = rig.stereo if mono is None else not mono
    if stereo and not rig.stereo:
        raise InputError(f"{calib}: a single camera; use --mono or a stereo calibration")
    return CameraSource(camera, rig, camera_timeout), not stereo


def _table(summary: dict) -> Table:
    from aeroinspect.onboard.recorder import event_counts

    table = Table(title="onboard run")
    table.add_column("what")
    table.add_column("value", justify="right")
    lat = summary["latency_ms"]

    def ms(d: dict) -> str:
        return "–" if d["median"] is None else f"{d['median']:.1f} / {d['p95']:.1f}"

    bound = summary["latency_bound_ms"]
    rows = [
        ("frames in / processed / dropped",
         f"{summary['frames_in']} / {summary['processed']} / {summary['dropped']}"),
        ("tracked / losses / resets",
         f"{summary['tracked']} / {len(summary['losses'])} / {summary['resets']}"),
        ("poses sent (stale, not sent)", f"{summary['poses_sent']} ({summary['stale_not_sent']})"),
        ("end-to-end ms median / p95", ms(lat["end_to_end"])),
        ("queue wait ms median / p95", ms(lat["queue_wait"])),
        ("odometry ms median / p95", ms(lat["odometry"])),
        ("p95 bound: 2 × odometry + period (ms)", "–" if bound is None else f"{bound:.1f}"),
        ("detector runs / dropped / detections",
         f"{summary['detector_runs']} / {summary['detector_dropped']} / {summary['detections']}"),
        ("detector ms median / p95", ms(lat["detector"])),
        ("corrupt frames skipped", str(len(summary["corrupt_frames"]))),
        ("events", event_counts(summary["events"])),
    ]  # fmt: skip
    if "mavlink" in summary:
        m = summary["mavlink"]
        rows.append(("MAVLink sent / failed / reconnects / garbage in",
                     f"{m['sent']} / {m['failed_sends']} / {m['reconnects']} / "
                     f"{m['garbage_received']}"))  # fmt: skip
    if summary.get("map_loaded"):
        rows.append(
            (
                "map loaded / localised in it",
                f"{summary['map_loaded']} / {'yes' if summary['localised'] else 'no'}",
            )
        )
    if summary.get("map_saved"):
        rows.append(("map saved", summary["map_saved"]))
    if summary.get("loops_closed"):
        rows.append(("loops closed", str(summary["loops_closed"])))
    for k, v in rows:
        table.add_row(k, v)
    return table


def onboard_command(
    camera: Annotated[
        str | None,
        typer.Option(help="Camera: V4L2 index or /dev/videoN, a video file, an RTSP/HTTP URL."),
    ] = None,
    calib: Annotated[
        Path | None, typer.Option(help="CAM.yaml of the camera (stereo: side-by-side frames).")
    ] = None,
    replay: Annotated[
        Path | None, typer.Option(help="Play a dataset at its own rate instead of a camera.")
    ] = None,
    mono: Annotated[
        bool | None,
        typer.Option("--mono/--stereo", help="Default: stereo when the camera is a pair."),
    ] = None,
    frontend: Annotated[str, typer.Option(help=f"One of {', '.join(FRONTENDS)}.")] = "afe",
    keypoint_model: Annotated[
        Path | None,
        typer.Option(help="Network of the learned front end (default: the shipped one)."),
    ] = None,
    mavlink: Annotated[
        str | None, typer.Option(help="Autopilot link, e.g. udpout:127.0.0.1:14540.")
    ] = None,
    mavlink_message: Annotated[
        str,
        typer.Option(
            help="odometry (ODOMETRY: pose, velocity, quality) or vision "
            "(VISION_POSITION_ESTIMATE)."
        ),
    ] = "odometry",
    udp: Annotated[
        str | None, typer.Option(help="Plain 'x z -y' datagrams to HOST:PORT (MAVROS bridge).")
    ] = None,
    detect: Annotated[
        Path | None, typer.Option(help="AMCD model: ONNX (detect export) or a checkpoint.")
    ] = None,
    classifier: Annotated[
        Path | None,
        typer.Option(
            help="Crop classifier naming the boxes' classes, ONNX or a checkpoint "
            "(default: the built-in)."
        ),
    ] = None,
    no_classifier: Annotated[
        bool, typer.Option("--no-classifier", help="Keep the detector's own classes.")
    ] = False,
    detect_rate: Annotated[float, typer.Option(help="Detector runs per second.")] = 5.0,
    detect_threads: Annotated[int, typer.Option(help="ONNX Runtime threads.")] = 1,
    record: Annotated[
        Path | None, typer.Option(help="Record an EuRoC dataset + poses + detections here.")
    ] = None,
    bag: Annotated[bool, typer.Option(help="Also record a ROS 2 bag (with --record).")] = False,
    reinit: Annotated[
        bool, typer.Option(help="After a loss start a new map (MAVLink reset counter + 1).")
    ] = True,
    scale: Annotated[
        float | None, typer.Option(help="Monocular: metres per map unit (needed to send).")
    ] = None,
    camera_to_body: Annotated[
        str, typer.Option(help="Mounting: forward, down, or 9 numbers (row-major R_bc).")
    ] = "forward",
    speed: Annotated[float, typer.Option(help="Replay speed (× real time).")] = 1.0,
    duration: Annotated[float | None, typer.Option(help="Stop after this many seconds.")] = None,
    camera_timeout: Annotated[
        float, typer.Option(help="Seconds without a frame before giving up on the camera.")
    ] = 5.0,
    max_age: Annotated[float, typer.Option(help="Never send a pose older than this (s).")] = 0.5,
    allow_lost: Annotated[bool, typer.Option(help="Exit 0 even when tracking is lost.")] = False,
    map_keyframes: Annotated[
        int | None,
        typer.Option(help="Keyframes the map keeps, older ones retired (0: all; default 200)."),
    ] = None,
    load_map: Annotated[
        Path | None,
        typer.Option(help="Localise in this saved map (its world frame) instead of a new one."),
    ] = None,
    save_map: Annotated[
        Path | None, typer.Option(help="Write the map here when the run ends (stereo).")
    ] = None,
    loop_closure: Annotated[
        bool, typer.Option(help="Place recognition and loop correction (stereo).")
    ] = False,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the summary.")] = None,
) -> None:
    """Run the onboard pipeline until the source ends, the camera is gone for longer than
    --camera-timeout, --duration passes, or SIGINT/SIGTERM (the recording is flushed).

    Example: aeroinspect onboard --replay ../shared/data/euroc_v101_micro
    --mavlink udpout:127.0.0.1:14540 --detect amcd.onnx --record out/flight1
    """
    from aeroinspect.link import MavlinkLink, UdpTextLink
    from aeroinspect.link.frames import parse_rotation
    from aeroinspect.onboard.pipeline import Onboard, OnboardConfig
    from aeroinspect.onboard.recorder import Recorder

    if bag and record is None:
        raise InputError("--bag needs --record DIR")
    if detect_rate <= 0:
        raise InputError(f"--detect-rate must be > 0 (got {detect_rate:g})")
    second = _second_stage(classifier, no_classifier, detect)
    R_bc = parse_rotation(camera_to_body)
    source, monocular = _source(camera, calib, replay, mono, speed, camera_timeout)
    if monocular and (save_map or load_map or loop_closure):
        raise InputError(
            "--save-map, --load-map and --loop-closure need stereo (a monocular map has no scale)"
        )
    if load_map is not None:
        from aeroinspect.slam.mapfile import read_manifest

        read_manifest(load_map)  # a bad file fails before the camera opens
    config = OnboardConfig(frontend, monocular, reinit, scale, detect_rate, duration=duration,
                           max_age=max_age, keypoint_model=keypoint_model, load_map=load_map,
                           save_map=save_map)  # fmt: skip
    config = with_map_keyframes(config, map_keyframes)
    if loop_closure:
        config = replace(config, tracker=replace(config.tracker, loop_closure=True))
    stop = threading.Event()
    with ExitStack() as stack:
        detector = _detector(detect, detect_threads, second, stack) if detect else None
        recorder = Recorder(record, source.rig, bag) if record else None
        try:
            link = MavlinkLink(mavlink, R_bc, message=mavlink_message) if mavlink else None
            if link is not None:
                stack.callback(link.close)
            text = UdpTextLink(udp, scale or 1.0) if udp else None
            if text is not None:
                stack.callback(text.close)
            pipeline = Onboard(source, config, link, text, detector, recorder)
        except BaseException:
            if recorder is not None:
                recorder.abort()
            raise
        live = Live(Text(""), console=err_console, transient=True, refresh_per_second=4)
        shown = err_console.is_terminal
        every = 1.0 if shown else 5.0

        def show(status: dict) -> None:
            if shown:
                live.update(Text(_status_text(status)))
            else:
                print(_status_text(status), file=sys.stderr)

        with _stop_on_signals(stop), _logging(), live if shown else ExitStack():
            summary = pipeline.run(stop, show, every)
        recording_error = None
        if recorder is not None:
            try:
                recorder.close(pipeline.trajectory(), pipeline.stats, summary)
            except InputError as exc:  # incomplete or not written: said after the summary
                recording_error = str(exc)
            summary["recorded_to"] = str(record)
            summary["recording_error"] = recording_error
    console.print(_table(summary))
    if json_path is not None:
        write_json(json_path, summary)
    if pipeline.error is not None:
        kept = recording_error or f"recording in {record} is complete"
        raise InputError(pipeline.error + (f" ({kept})" if record else ""))
    if recording_error is not None:
        raise InputError(recording_error)
    if summary["losses"] and not allow_lost:
        where = ", ".join(str(f) for f in summary["losses"])
        raise InputError(f"tracking lost {len(summary['losses'])} time(s) (frames {where})")


def report_command(
    recording: Annotated[Path, typer.Argument(help="A folder written by onboard --record.")],
    output: Annotated[
        Path | None,
        typer.Option("--output", "-o", help="HTML file (default RECORDING/report.html)."),
    ] = None,
    json_path: Annotated[
        Path | None, typer.Option("--json", help="JSON file (default RECORDING/report.json).")
    ] = None,
) -> None:
    """The post-flight inspection report: trajectory, de-duplicated defects (class, 3-D
    position, best view) and flight statistics, as one self-contained HTML file plus JSON.
    Two inspections of one asset: aeroinspect report compare BEFORE AFTER.

    Example: aeroinspect report out/flight1
    """
    from aeroinspect.cli._common import staged_output
    from aeroinspect.report.recording import build_report

    html_path = output or recording / "report.html"
    json_file = json_path or recording / "report.json"
    with staged_output(html_path) as staging:
        payload = build_report(recording, staging.path_for(html_path), staging.path_for(json_file))
    n = len(payload["defects"])
    console.print(f"{n} defect(s); wrote {html_path} and {json_file}")


def compare_command(
    before: Annotated[Path, typer.Argument(help="The earlier inspection (a folder).")],
    after: Annotated[Path, typer.Argument(help="The later inspection of the same asset.")],
    output: Annotated[
        Path | None,
        typer.Option("--output", "-o", help="HTML file (default AFTER/compare.html)."),
    ] = None,
    json_path: Annotated[
        Path | None, typer.Option("--json", help="JSON file (default AFTER/compare.json).")
    ] = None,
    radius: Annotated[
        float, typer.Option(help="Pairing radius (m): farther apart, two defects differ.")
    ] = 0.15,
    grow_ratio: Annotated[
        float, typer.Option(help="Grown: size up by at least this share …")
    ] = 0.2,
    grow_min: Annotated[float, typer.Option(help="… and at least this much (m).")] = 0.01,
) -> None:
    """Compare two inspections of one asset: each defect new, grown, unchanged or gone,
    with its views before and after; where a folder has its coverage (coverage.npz, from
    `sim run`), a defect in a place the other flight did not inspect is 'not seen before'
    or 'not seen again' instead. Each folder is a `sim run` output or an onboard
    recording after `aeroinspect report`; both in the asset's frame.

    Example: aeroinspect report compare out/first out/second
    """
    import json

    from aeroinspect.cli._common import staged_output
    from aeroinspect.report.compare import compare, html_page, load_inspection, payload

    if radius <= 0 or grow_ratio < 0 or grow_min < 0:
        raise InputError("--radius must be > 0, --grow-ratio and --grow-min ≥ 0")
    a, b = load_inspection(before), load_inspection(after)
    changes = compare(a.defects, b.defects, radius, grow_ratio, grow_min, a.inspected,
                      b.inspected)  # fmt: skip
    html_path = output or after / "compare.html"
    json_file = json_path or after / "compare.json"
    data = payload(a, b, changes, radius)
    with staged_output(html_path) as staging:
        staging.path_for(html_path).write_text(html_page(a, b, changes, radius))
        staging.path_for(json_file).write_text(json.dumps(data, indent=2) + "\n")
    counts = ", ".join(f"{n} {s}" for s, n in data["counts"].items())
    console.print(f"{counts}; wrote {html_path} and {json_file}")
