"""ROS 1 fixtures: Debian's rospy (skipped where absent, a failure under CI) and a real
``roscore`` of the test's own on a free loopback port, stopped after the module."""

import importlib.util
import os
import signal
import socket
import subprocess
import time
import xmlrpc.client
from pathlib import Path

import pytest


def require_ros() -> None:
    if importlib.util.find_spec("rospy") is None:
        message = "Debian's ROS 1 (python3-rospy) is not importable (make installs it)"
        if os.environ.get("CI"):
            pytest.fail(message + "; CI always has it")
        pytest.skip(message)


@pytest.fixture(scope="module")
def ros_env(tmp_path_factory) -> dict[str, str]:
    """The environment of processes that talk to this module's roscore."""
    require_ros()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    home = tmp_path_factory.mktemp("ros_home")
    uri = f"http://127.0.0.1:{port}"
    env = {**os.environ, "ROS_MASTER_URI": uri, "ROS_HOSTNAME": "127.0.0.1",
           "ROS_HOME": str(home), "ROS_LOG_DIR": str(home / "log"),
           "PYTHONUNBUFFERED": "1"}  # fmt: skip
    log = (home / "roscore.log").open("w")
    core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 60
    while True:
        try:
            code, _, _ = xmlrpc.client.ServerProxy(uri).getSystemState("/pytest")
            if code == 1:
                break
        except OSError:
            pass
        if core.poll() is not None or time.monotonic() > deadline:
            core.kill()
            pytest.fail(f"roscore did not start: {(home / 'roscore.log').read_text()[-500:]}")
        time.sleep(0.2)
    yield env
    os.killpg(core.pid, signal.SIGINT)
    try:
        core.wait(20)
    except subprocess.TimeoutExpired:
        os.killpg(core.pid, signal.SIGKILL)
    log.close()


@pytest.fixture
def kitti(shared_data: Path) -> Path:
    return shared_data / "kitti_odom_snippets" / "KITTI_sequence_1"
