"""The map points and defects as RViz markers, through a real roscore: a node's outputs
with two fused defects publish a cube and a label for each, in the ENU map frame."""

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow

SCRIPT = """
import json, threading, time
import numpy as np, rospy
from visualization_msgs.msg import Marker, MarkerArray
from aeroinspect.detect.localise import Detection
from aeroinspect.link.frames import CAMERA_TO_BODY
from aeroinspect.ros.node import NodeConfig, RosOutputs
rospy.init_node("aeroinspect", disable_signals=True)
out = RosOutputs(rospy, NodeConfig(), CAMERA_TO_BODY["forward"], 1.0)
heard, got = {}, threading.Event()
def keep(name):
    def cb(msg):
        heard[name] = msg
        if len(heard) == 2:
            got.set()
    return cb
rospy.Subscriber("/aeroinspect/defects", MarkerArray, keep("defects"))
rospy.Subscriber("/aeroinspect/map_points", MarkerArray, keep("points"))
# two patches 0.5 m apart, each seen in three frames (camera frame: z forward, x right)
for frame in range(3):
    for k, x in enumerate((0.0, 0.5)):
        out.detections(None, None, [{
            "frame": frame, "timestamp": 0.1 * frame, "class": ("nubby", "bar")[k],
            "score": 0.8, "box": [0, 0, 10, 10], "position": [x, 0.0, 2.0], "width_m": 0.1,
            "height_m": 0.1, "covariance": (np.eye(3) * 1e-4).tolist()}])
time.sleep(1.0)  # the subscriptions connect (latched topics would do too)
out.markers(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 2.0]]))
got.wait(20)
d, p = heard["defects"].markers, heard["points"].markers[0]
print(json.dumps({
    "actions": [m.action for m in d], "types": [m.type for m in d],
    "texts": [m.text for m in d if m.type == Marker.TEXT_VIEW_FACING],
    "cubes": [[m.pose.position.x, m.pose.position.y, m.pose.position.z]
              for m in d if m.type == Marker.CUBE],
    "frame": d[-1].header.frame_id,
    "points": [[q.x, q.y, q.z] for q in p.points]}))
rospy.signal_shutdown("done")
"""


def test_defects_and_map_points_become_markers_in_the_enu_map(ros_env) -> None:
    done = subprocess.run([sys.executable, "-c", SCRIPT], env=ros_env, capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    DELETEALL, ADD, CUBE, TEXT = 3, 0, 1, 9  # visualization_msgs/Marker's constants
    assert out["actions"] == [DELETEALL] + [ADD] * 4
    assert out["types"][1:] == [CUBE, TEXT, CUBE, TEXT]
    # id, class by vote, confidence: the noisy-OR of three frames at 0.8, 1 − 0.2³
    assert out["texts"] == ["1 nubby 0.99", "2 bar 0.99"]
    assert out["frame"] == "map"
    # camera (x right, z forward) → ENU of the first pose: forward is ENU y, right is ENU x
    assert out["cubes"] == [pytest.approx([0.0, 2.0, 0.0]), pytest.approx([0.5, 2.0, 0.0])]
    assert out["points"] == [pytest.approx([0.0, 1.0, 0.0]), pytest.approx([1.0, 2.0, 0.0])]


def test_the_map_points_are_the_odometrys_points_in_use(kitti) -> None:
    from aeroinspect.datasets.detect import open_dataset
    from aeroinspect.ros.node import map_points
    from aeroinspect.slam.system import VisualOdometry

    seq = open_dataset(kitti)
    with VisualOdometry(seq.rig, "afe") as vo:
        for i in range(5):
            vo.process(seq.frame(i))
        points = map_points(vo)
        m = vo.tracker.map
        assert points.shape == (len(m), 3) and len(m) > 100
        assert (points == m.positions[~m.bad]).all()
