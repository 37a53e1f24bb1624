"""The ROS node at the sequence's own rate, against its anchor: the onboard runtime replaying
the same frames in this process (the same odometry, AMCD at 5 Hz; what the node adds is
the middleware: serialising the images, TCPROS, the callbacks, the publishers).

For each sequence (written to disk as EuRoC so that the player can read it): the onboard
replay at 1× (frames dropped, end-to-end latency capture → pose handed to the links); then
a roscore of its own on a free loopback port, ``aeroinspect ros`` on it and
``python -m aeroinspect.ros.play`` publishing the images at the sequence's rate: frames
dropped (published, no pose heard) and the latency from an image pair's publication to its
pose's arrival at the player (one machine, one monotonic clock). The ratio is the node's
p95 to the onboard replay's.

``python benchmarks/ros_node.py [--json out/ros_node.json]``
"""

import argparse
import importlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import xmlrpc.client
from pathlib import Path

import numpy as np
import yaml
from rich.console import Console
from rich.table import Table

from aeroinspect.camera import rig_to_mapping
from aeroinspect.datasets.euroc import write_euroc
from aeroinspect.detect.deploy import OnnxDetector, export_onnx
from aeroinspect.detect.train import load_model
from aeroinspect.onboard.pipeline import Onboard, OnboardConfig
from aeroinspect.onboard.sources import ReplaySource

sys.path.insert(0, str(Path(__file__).resolve().parent))
_onboard = importlib.import_module("onboard")  # the onboard benchmark's frames and weights
DATA, WEIGHTS, sequences = _onboard.DATA, _onboard.WEIGHTS, _onboard.sequences


def roscore(home: Path) -> tuple[subprocess.Popen, dict[str, str]]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    uri = f"http://127.0.0.1:{port}"
    env = {**os.environ, "ROS_MASTER_URI": uri, "ROS_HOSTNAME": "127.0.0.1",
           "ROS_HOME": str(home), "ROS_LOG_DIR": str(home / "log")}  # fmt: skip
    core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if xmlrpc.client.ServerProxy(uri).getSystemState("/bench")[0] == 1:
                return core, env
        except OSError:
            time.sleep(0.2)
    os.killpg(core.pid, signal.SIGKILL)
    raise SystemExit("roscore did not start")


def percentiles(values) -> tuple[float, float]:
    a = np.asarray(list(values), float)
    return (float(np.median(a)), float(np.percentile(a, 95))) if len(a) else (np.nan, np.nan)


def node_run(env: dict, seq_dir: Path, cam: Path, tmp: Path, frontend: str) -> dict:
    node = subprocess.Popen(
        [sys.executable, "-m", "aeroinspect", "ros", "--calib", cam, "--frontend", frontend,
         "--detect", WEIGHTS, "--json", tmp / "node.json", "--topic-timeout", "60"],
        env=env, stdout=(tmp / "node.log").open("w"), stderr=subprocess.STDOUT,
    )  # fmt: skip
    try:
        played = subprocess.run(
            [sys.executable, "-m", "aeroinspect.ros.play", seq_dir, "--wait", "120",
             "--json", tmp / "play.json"],
            env=env, capture_output=True, text=True, timeout=900,
        )  # fmt: skip
    finally:
        node.send_signal(signal.SIGINT)
        node.wait(120)
    if played.returncode != 0:
        raise SystemExit(f"the player failed: {played.stderr[-1500:]}")
    play = json.loads((tmp / "play.json").read_text())
    summary = json.loads((tmp / "node.json").read_text())
    return {"play": play, "node": summary}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frontend", default="afe")
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--json", type=Path, help="write the results here")
    args = parser.parse_args()
    console = Console(width=160)
    table = Table(title=f"ROS node vs onboard replay ({args.frontend}, AMCD at 5 Hz), 2 cores")
    for col in ("sequence", "frames", "onboard: dropped", "e2e median / p95 ms",
                "ROS: dropped", "image → pose median / p95 ms", "node's own e2e p95 ms",
                "p95 ratio"):  # fmt: skip
        table.add_column(col, justify="left" if col == "sequence" else "right")
    results = {}
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        onnx = tmp / "amcd.onnx"
        export_onnx(load_model(WEIGHTS), onnx)
        detector = OnnxDetector(onnx, threads=1)
        core, env = roscore(tmp / "ros")
        try:
            for k, (name, seq) in enumerate(sequences(args.data).items()):
                seq_dir = tmp / f"seq{k}"
                write_euroc(seq_dir, (seq.frame(i) for i in range(len(seq))), seq.rig)
                cam = tmp / f"cam{k}.yaml"
                cam.write_text(yaml.safe_dump(rig_to_mapping(seq.rig)))
                config = OnboardConfig(frontend=args.frontend, detect_rate=5.0)
                local = Onboard(ReplaySource(seq, 1.0), config, detector=detector)
                anchor = local.run(threading.Event())
                a50, a95 = (anchor["latency_ms"]["end_to_end"][q] for q in ("median", "p95"))
                run = node_run(env, seq_dir, cam, tmp, args.frontend)
                play, node = run["play"], run["node"]
                r50, r95 = percentiles(play["latency_ms"].values())
                dropped = play["frames"] - len(play["poses"])
                row = {"frames": play["frames"], "onboard_dropped": anchor["dropped"],
                       "onboard_e2e_ms": [a50, a95], "ros_dropped": dropped,
                       "ros_image_to_pose_ms": [r50, r95],
                       "node_e2e_p95_ms": node["latency_ms"]["end_to_end"]["p95"],
                       "node_dropped": node["dropped"], "p95_ratio": r95 / a95}  # fmt: skip
                results[name] = row
                cells = [name, str(row["frames"]), str(anchor["dropped"]), f"{a50:.1f} / {a95:.1f}",
                         str(dropped), f"{r50:.1f} / {r95:.1f}",
                         f"{row['node_e2e_p95_ms']:.1f}", f"{row['p95_ratio']:.2f}×"]  # fmt: skip
                table.add_row(*cells)
        finally:
            os.killpg(core.pid, signal.SIGINT)
            core.wait(30)
    console.print(table)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
