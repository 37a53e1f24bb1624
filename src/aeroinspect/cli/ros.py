"""``aeroinspect ros``: the onboard pipeline as a ROS 1 node (:mod:`aeroinspect.ros.node`)."""

import sys
import threading
from contextlib import ExitStack
from pathlib import Path
from typing import Annotated

import typer

from aeroinspect.cli._common import console, write_json
from aeroinspect.cli.onboard import (
    _detector,
    _logging,
    _stop_on_signals,
    _table,
    with_map_keyframes,
)
from aeroinspect.errors import InputError
from aeroinspect.features import FRONTENDS

DIST_PACKAGES = "/usr/lib/python3/dist-packages"


def _rospy() -> None:
    """rospy importable, or a clear error saying how."""
    try:
        import rospy  # noqa: F401
    except ImportError:
        raise InputError(
            "ROS 1 is not importable: install Debian's ros-core and python3-rospy (the "
            "Makefile's apt step does) and let the venv see them (make install writes "
            f"aeroinspect-ros.pth with {DIST_PACKAGES} into the venv)"
        ) from None


def ros_command(
    left: Annotated[str, typer.Option(help="Left (or only) image topic.")] = "/cam0/image_raw",
    right: Annotated[str, typer.Option(help="Right image topic; '' for one camera.")] = (
        "/cam1/image_raw"
    ),
    compressed: Annotated[
        bool, typer.Option(help="The topics carry sensor_msgs/CompressedImage.")
    ] = False,
    calib: Annotated[str, typer.Option(help="CAM.yaml; default: the topics' camera_info.")] = "",
    slop: Annotated[
        float, typer.Option(help="Stereo: the most two stamps may differ (s).")
    ] = 0.005,
    frontend: Annotated[str, typer.Option(help=f"One of {', '.join(FRONTENDS)}.")] = "afe",
    detect: Annotated[
        str, typer.Option(help="AMCD model: ONNX (detect export) or a checkpoint; '': none.")
    ] = "",
    detect_rate: Annotated[float, typer.Option(help="Detector runs per second.")] = 5.0,
    detect_threads: Annotated[int, typer.Option(help="ONNX Runtime threads.")] = 1,
    camera_to_body: Annotated[
        str, typer.Option(help="Mounting: forward, down, or 9 numbers (row-major R_bc).")
    ] = "forward",
    pose_topic: Annotated[str, typer.Option(help="Where MAVROS reads vision poses.")] = (
        "/mavros/vision_pose/pose"
    ),
    topic_timeout: Annotated[
        float, typer.Option(help="Seconds without images before a warning.")
    ] = 5.0,
    max_age: Annotated[float, typer.Option(help="Never publish a pose older than this (s).")] = 0.5,
    map_keyframes: Annotated[
        int | None,
        typer.Option(help="Keyframes the map keeps, older ones retired (0: all; default 200)."),
    ] = None,
    reinit: Annotated[
        bool, typer.Option(help="After a loss start a new map (the reset counter + 1).")
    ] = True,
    scale: Annotated[
        float | None, typer.Option(help="One camera: metres per map unit (needed to publish).")
    ] = None,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the summary.")] = None,
) -> None:
    """Run the onboard pipeline as a ROS 1 node until ROS shuts down or SIGINT/SIGTERM:
    stereo (or one camera) image topics in; the pose on /mavros/vision_pose/pose,
    odometry, path, tf, map points, defects and diagnostics out. Each option is also a
    private parameter (~left, ~slop, ~map_keyframes, …), which wins when set.

    Example: roslaunch aeroinspect aeroinspect.launch, or
    aeroinspect ros --left /cam0/image_raw --right /cam1/image_raw --calib cam.yaml
    """
    from aeroinspect.onboard.pipeline import OnboardConfig
    from aeroinspect.ros.node import NodeConfig, run_node

    _rospy()
    if detect_rate <= 0:
        raise InputError(f"--detect-rate must be > 0 (got {detect_rate:g})")
    node = NodeConfig(left, right, compressed, calib, slop, camera_to_body, pose_topic,
                      topic_timeout=topic_timeout)  # fmt: skip
    config = OnboardConfig(frontend, not right, reinit, scale, detect_rate, max_age=max_age)
    config = with_map_keyframes(config, map_keyframes)
    stop = threading.Event()
    with ExitStack() as stack:
        detector = _detector(Path(detect), detect_threads, stack) if detect else None
        with _stop_on_signals(stop), _logging():
            summary = run_node(node, config, detector, stop)
    console.print(_table(summary))
    if json_path is not None:
        write_json(json_path, summary)
    if summary["error"] is not None:
        raise InputError(summary["error"])
    print(f"{summary['ros']['poses_published']} poses published", file=sys.stderr)
