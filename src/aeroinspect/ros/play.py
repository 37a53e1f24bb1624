"""Publish a dataset (EuRoC, KITTI, TUM, a ROS bag: anything ``open_dataset`` reads) as ROS
image and ``camera_info`` topics, at its own rate or in lockstep: each frame waits for the
node's pose stamped with it (or ``wait`` seconds) before the next goes out, so that a slow
machine drops nothing and a test compares every pose.

``python -m aeroinspect.ros.play DATASET [--lockstep] [--speed 1] [--json OUT]``
"""

import argparse
import json
import sys
import threading
import time
from pathlib import Path

import numpy as np

from aeroinspect.camera import CameraRig
from aeroinspect.ros import convert
from aeroinspect.ros.node import info_topic


def camera_info_of(rig: CameraRig):
    """The ``CameraInfo`` pair of a rig as ROS's stereo calibration writes it (K, D of each
    raw camera; R, P of the rectification): ``rig_from_camera_info`` reads it back."""
    from sensor_msgs.msg import CameraInfo

    out = []
    cams = [rig.left] if not rig.stereo else [rig.left, rig.right]
    if rig.stereo:
        rect = rig.rectifier()
        RP = [(rect.R_left, rect.P_left), (rect.R_right, rect.P_right)]
    else:
        RP = [(np.eye(3), np.column_stack([rig.left.K, np.zeros(3)]))]
    for cam, (R, P) in zip(cams, RP, strict=True):
        info = CameraInfo()
        info.width, info.height = cam.size
        info.distortion_model = "plumb_bob"
        info.D = [float(v) for v in (*cam.distortion, 0.0)[:5]]
        info.K = [float(v) for v in cam.K.ravel()]
        info.R = [float(v) for v in np.asarray(R).ravel()]
        info.P = [float(v) for v in np.asarray(P).ravel()]
        out.append(info)
    return out


def play(
    sequence,
    left: str = "/cam0/image_raw",
    right: str = "/cam1/image_raw",
    poses: str | None = "/mavros/vision_pose/pose",
    lockstep: bool = False,
    wait: float = 10.0,
    speed: float = 1.0,
    frames: int | None = None,
    odometry: str | None = None,
    child_frame: str = "base_link",
) -> dict[str, object]:
    """Publish ``sequence`` (rospy's node must be initialised) at its rate × ``speed``, or
    with ``lockstep`` each frame after the pose of the one before (on ``poses``, a
    PoseStamped topic) or ``wait`` s. The poses heard, by stamp (position, quaternion x y z
    w), and each one's latency (ms from its images' publication to its arrival here); with
    ``odometry`` (a topic) also the Odometry poses and the tf transforms to
    ``child_frame``, by stamp."""
    import rospy
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import CameraInfo, Image
    from tf2_msgs.msg import TFMessage

    stereo = sequence.rig.stereo and bool(right)
    topics = [left, right] if stereo else [left]
    pubs = [rospy.Publisher(t, Image, queue_size=10) for t in topics]
    infos = [rospy.Publisher(info_topic(t), CameraInfo, queue_size=10, latch=True)
             for t in topics]  # fmt: skip
    for pub, info in zip(infos, camera_info_of(sequence.rig), strict=False):
        pub.publish(info)
    heard: dict[float, list[float]] = {}
    sent_at: dict[float, float] = {}
    latency: dict[float, float] = {}
    arrived = threading.Condition()

    def pose(msg) -> None:
        now = time.monotonic()
        p, q = msg.pose.position, msg.pose.orientation
        key = round(msg.header.stamp.to_sec(), 6)
        with arrived:
            heard[key] = [p.x, p.y, p.z, q.x, q.y, q.z, q.w]
            if key in sent_at:
                latency[key] = 1e3 * (now - sent_at[key])
            arrived.notify_all()

    odom: dict[float, list[float]] = {}
    tf: dict[float, list[float]] = {}

    def odometry_heard(msg) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        odom[round(msg.header.stamp.to_sec(), 6)] = [p.x, p.y, p.z, q.x, q.y, q.z, q.w]

    def tf_heard(msg) -> None:
        for t in msg.transforms:
            if t.child_frame_id == child_frame:
                p, q = t.transform.translation, t.transform.rotation
                tf[round(t.header.stamp.to_sec(), 6)] = [p.x, p.y, p.z, q.x, q.y, q.z, q.w]

    if poses:
        rospy.Subscriber(poses, PoseStamped, pose, queue_size=100)
    if odometry:
        rospy.Subscriber(odometry, Odometry, odometry_heard, queue_size=100)
        rospy.Subscriber("/tf", TFMessage, tf_heard, queue_size=100)
    deadline = time.monotonic() + wait
    while any(p.get_num_connections() == 0 for p in pubs) and time.monotonic() < deadline:
        time.sleep(0.05)
    stamps = sequence.timestamps
    n = len(sequence) if frames is None else min(frames, len(sequence))
    missing = []
    start = time.monotonic()
    for i in range(n):
        frame = sequence.frame(i)
        stamp = rospy.Time.from_sec(float(stamps[i]))
        images = [frame.image, frame.right] if stereo else [frame.image]
        if not lockstep:
            release = start + (stamps[i] - stamps[0]) / speed
            time.sleep(max(0.0, release - time.monotonic()))
        msgs = []
        for k, image in enumerate(images):
            msg = Image()
            convert.fill_image(msg, image)
            msg.header.stamp, msg.header.frame_id = stamp, f"camera{k}"
            msg.header.seq = i
            msgs.append(msg)
        with arrived:
            sent_at[round(stamp.to_sec(), 6)] = time.monotonic()
        for pub, msg in zip(pubs, msgs, strict=True):
            pub.publish(msg)
        if lockstep and poses:
            key = round(stamp.to_sec(), 6)
            with arrived:
                if not arrived.wait_for(lambda key=key: key in heard, timeout=wait):
                    missing.append(i)
    seconds = time.monotonic() - start
    time.sleep(0.5 if odometry or not lockstep else 0.0)  # the last frames' outputs
    return {"frames": n, "poses": heard, "missing": missing, "seconds": seconds,
            "latency_ms": latency, "odometry": odom, "tf": tf}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    from aeroinspect.datasets.detect import open_dataset

    ap = argparse.ArgumentParser(prog="python -m aeroinspect.ros.play", description=__doc__)
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--left", default="/cam0/image_raw")
    ap.add_argument("--right", default="/cam1/image_raw")
    ap.add_argument("--poses", default="/mavros/vision_pose/pose", help="the node's poses")
    ap.add_argument("--lockstep", action="store_true", help="wait for each frame's pose")
    ap.add_argument("--wait", type=float, default=10.0)
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--odometry", default=None, help="also record this Odometry topic and tf")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    import rospy

    from aeroinspect.errors import AeroinspectError

    try:
        sequence = open_dataset(args.dataset)
    except AeroinspectError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    rospy.init_node("aeroinspect_play", disable_signals=True)
    out = play(sequence, args.left, args.right, args.poses, args.lockstep, args.wait, args.speed,
               args.frames, args.odometry)  # fmt: skip
    by_stamp = ("poses", "latency_ms", "odometry", "tf")
    text = json.dumps({k: {str(t): p for t, p in v.items()} if k in by_stamp else v
                       for k, v in out.items()})  # fmt: skip
    if args.json:
        args.json.write_text(text + "\n")
    print(f"{out['frames']} frames, {len(out['poses'])} poses heard, {len(out['missing'])} "
          f"missing, {out['seconds']:.1f} s", file=sys.stderr)  # fmt: skip
    rospy.signal_shutdown("done")
    return 0


if __name__ == "__main__":
    sys.exit(main())
