"""The node on a real roscore: a recorded stereo sequence published in lockstep gives the
poses of ``slam run`` on the same frames, on the MAVROS topic, in Odometry and in tf; a
silent topic, a contradicting camera_info and an unreadable encoding are clear messages."""

import json
import signal
import subprocess
import sys
import time
import xmlrpc.client
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from aeroinspect.camera import rig_to_mapping
from aeroinspect.datasets.detect import open_dataset
from aeroinspect.ros.convert import body_pose_enu
from aeroinspect.trajectory import read_tum

pytestmark = pytest.mark.slow

NODE = [sys.executable, "-m", "aeroinspect", "ros"]


def start(env: dict, *args: object, log: Path) -> subprocess.Popen:
    return subprocess.Popen([*NODE, *map(str, args)], env=env, stdout=log.open("w"),
                            stderr=subprocess.STDOUT)  # fmt: skip


def stop(node: subprocess.Popen, timeout: float = 60) -> int:
    node.send_signal(signal.SIGINT)
    try:
        return node.wait(timeout)
    except subprocess.TimeoutExpired:
        node.kill()
        raise


def wait_for(path: Path, text: str, node: subprocess.Popen, timeout: float = 120) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        out = path.read_text() if path.exists() else ""
        if text in out or node.poll() is not None:
            return out
        time.sleep(0.2)
    return path.read_text()


def player(env: dict, dataset: Path, out: Path, *args: object) -> subprocess.CompletedProcess:
    """``python -m aeroinspect.ros.play`` in lockstep, its JSON written to ``out``."""
    return subprocess.run(
        [sys.executable, "-m", "aeroinspect.ros.play", dataset, "--lockstep", *map(str, args),
         "--json", out],
        env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip


@pytest.fixture
def kitti_cam(kitti: Path, tmp_path: Path) -> Path:
    """The KITTI snippet's calibration as a CAM.yaml."""
    cam = tmp_path / "cam.yaml"
    cam.write_text(yaml.safe_dump(rig_to_mapping(open_dataset(kitti).rig)))
    return cam


def as_matrix(row: list[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(row[3:]).as_matrix()
    T[:3, 3] = row[:3]
    return T


def test_lockstep_poses_equal_slam_run_on_the_mavros_topic_odometry_and_tf(
    ros_env, kitti: Path, kitti_cam: Path, tmp_path: Path
) -> None:
    # --max-age: a loaded machine must not turn a slow frame's pose stale (not under test)
    node = start(ros_env, "--calib", kitti_cam, "--map-keyframes", 0, "--topic-timeout", 60,
                 "--max-age", 30,
                 "--json", tmp_path / "node.json", log=tmp_path / "node.log")  # fmt: skip
    try:
        played = player(ros_env, kitti, tmp_path / "play.json", "--wait", 180, "--odometry",
                        "/aeroinspect/odom")  # fmt: skip
        assert played.returncode == 0, played.stderr[-2000:]
    finally:
        code = stop(node)
    log = (tmp_path / "node.log").read_text()
    assert code == 0, log[-2000:]
    play = json.loads((tmp_path / "play.json").read_text())
    assert play["frames"] == 51 and play["missing"] == []
    summary = json.loads((tmp_path / "node.json").read_text())
    assert summary["processed"] == 51 and summary["dropped"] == 0
    assert summary["ros"]["poses_published"] == 51
    # the same frames through slam run (its own process)
    subprocess.run([sys.executable, "-m", "aeroinspect", "slam", "run", kitti, "-o",
                    tmp_path / "slam.txt", "--frontend", "afe"],
                   env=ros_env, check=True, capture_output=True, timeout=600)  # fmt: skip
    truth = read_tum(tmp_path / "slam.txt")
    assert len(truth.timestamps) == 51
    for t, T in zip(truth.timestamps, truth.matrices(), strict=True):
        expected = body_pose_enu(T)
        key = str(round(float(t), 6))
        for source in ("poses", "odometry", "tf"):
            got = as_matrix(play[source][key])
            assert np.abs(got[:3, 3] - expected[:3, 3]).max() <= 1e-6, (source, key)
            assert np.abs(got[:3, :3] - expected[:3, :3]).max() <= 1e-6, (source, key)


def test_a_silent_topic_is_a_warning_not_a_crash_and_a_parameter_wins(
    ros_env, tmp_path: Path, kitti_cam: Path
) -> None:
    cam = kitti_cam
    log = tmp_path / "node.log"
    # the parameter server's ~topic_timeout wins over the flag's
    master = xmlrpc.client.ServerProxy(ros_env["ROS_MASTER_URI"])
    master.setParam("/pytest", "/aeroinspect/topic_timeout", 1.0)
    node = start(ros_env, "--calib", cam, "--left", "/silent/left", "--right", "/silent/right",
                 "--topic-timeout", 30, log=log)  # fmt: skip
    try:
        out = wait_for(log, "no Image on", node)
    finally:
        code = stop(node)
        master.deleteParam("/pytest", "/aeroinspect/topic_timeout")
    out = log.read_text()
    assert code == 0, out[-2000:]
    assert "no Image on /silent/left and /silent/right after 1 s" in out
    assert "Traceback" not in out


BAD = """
import sys, time, numpy as np, rospy
from sensor_msgs.msg import CameraInfo, Image
mode = sys.argv[1]
rospy.init_node("bad_camera", disable_signals=True)
info = rospy.Publisher("/cam0/camera_info", CameraInfo, queue_size=1, latch=True)
image = rospy.Publisher("/cam0/image_raw", Image, queue_size=1)
msg = CameraInfo(width=320, height=240, distortion_model="plumb_bob", D=[0.0] * 5,
                 K=[300, 0, 160, 0, 300, 120, 0, 0, 1], R=[1, 0, 0, 0, 1, 0, 0, 0, 1],
                 P=[300, 0, 160, 0, 0, 300, 120, 0, 0, 0, 1, 0])
info.publish(msg)
w, h = (640, 480) if mode == "size" else (320, 240)
enc, item = ("mono8", 1) if mode == "size" else ("32FC1", 4)
for k in range(600):
    img = Image(height=h, width=w, encoding=enc, step=w * item, data=bytes(w * h * item))
    img.header.stamp = rospy.Time.from_sec(k * 0.05)
    image.publish(img)
    time.sleep(0.05)
"""


@pytest.mark.parametrize(
    ("mode", "message"),
    [("size", "/cam0/image_raw: a 640×480 image, but the calibration is for 320×240"),
     ("encoding", "/cam0/image_raw: image encoding '32FC1' is not supported")],
)  # fmt: skip
def test_a_contradicting_camera_info_or_an_unreadable_encoding_is_one_clear_error(
    ros_env, tmp_path: Path, mode: str, message: str
) -> None:
    camera = subprocess.Popen([sys.executable, "-c", BAD, mode], env=ros_env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        log = tmp_path / "node.log"
        node = start(ros_env, "--right", "", "--scale", 1, "--topic-timeout", 30, log=log)
        try:
            code = node.wait(180)
        except subprocess.TimeoutExpired:
            stop(node)
            raise
    finally:
        camera.kill()
    out = log.read_text()
    assert code == 2, out[-2000:]
    assert f"aeroinspect: error: {message}" in out
    assert "Traceback" not in out


def test_the_launch_file_starts_a_node_that_tracks(
    ros_env, kitti: Path, kitti_cam: Path, tmp_path: Path
) -> None:
    """roslaunch finds the package (ROS_PACKAGE_PATH), runs the node with the launch file's
    arguments under the venv's Python, and the node answers in lockstep."""
    import os

    import aeroinspect.ros

    env = {**ros_env, "ROS_PACKAGE_PATH": str(Path(aeroinspect.ros.__file__).parent)}
    log = tmp_path / "launch.log"
    launch = subprocess.Popen(
        ["roslaunch", "aeroinspect", "aeroinspect.launch", "rviz:=false", f"calib:={kitti_cam}",
         f"python:={sys.executable}", "max_age:=30"],
        env=env, stdout=log.open("w"), stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip
    try:
        played = player(env, kitti, tmp_path / "play.json", "--wait", 180, "--frames", 10)
    finally:
        os.killpg(launch.pid, signal.SIGINT)
        launch.wait(60)
    assert played.returncode == 0, played.stderr[-2000:] + log.read_text()[-2000:]
    play = json.loads((tmp_path / "play.json").read_text())
    assert play["missing"] == [] and len(play["poses"]) == 10, log.read_text()[-2000:]


CLOCK = """
import sys, time, rospy
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
rospy.init_node("bag_clock", disable_signals=True)
clock = rospy.Publisher("/clock", Clock, queue_size=1)
stamps = []
rospy.Subscriber("/diagnostics", DiagnosticArray, lambda m: stamps.append(m.header.stamp.to_sec()))
deadline = time.monotonic() + 120
while stamps.count(1000.0) < 3 and time.monotonic() < deadline:
    clock.publish(Clock(clock=rospy.Time.from_sec(1000.0)))
    time.sleep(0.1)
print(" ".join(f"{s:.3f}" for s in stamps))
"""


def test_use_sim_time_stamps_the_outputs_in_the_bags_clock(
    ros_env, tmp_path: Path, kitti_cam: Path
) -> None:
    """With /use_sim_time (``rosbag play --clock``) the node's own stamps follow /clock."""
    cam = kitti_cam
    master = xmlrpc.client.ServerProxy(ros_env["ROS_MASTER_URI"])
    master.setParam("/pytest", "/use_sim_time", True)
    try:
        node = start(ros_env, "--calib", cam, log=tmp_path / "node.log")
        try:
            heard = subprocess.run([sys.executable, "-c", CLOCK], env=ros_env,
                                   capture_output=True, text=True, timeout=180)  # fmt: skip
        finally:
            code = stop(node)
    finally:
        master.deleteParam("/pytest", "/use_sim_time")
    assert code == 0, (tmp_path / "node.log").read_text()[-2000:]
    stamps = [float(v) for v in heard.stdout.split()]
    # the bag's time, never the wall's (0 only before the node heard the first /clock)
    assert stamps.count(1000.0) >= 3 and set(stamps) <= {0.0, 1000.0}, heard.stderr
