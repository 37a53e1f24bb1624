"""aeroinspect as a ROS 1 node (rospy): camera topics in, the onboard pipeline (enhancement,
VO, AMCD) in the middle, and out:

- ``geometry_msgs/PoseStamped`` on ``/mavros/vision_pose/pose`` (ENU map, FLU body: what
  MAVROS forwards to the autopilot as ``VISION_POSITION_ESTIMATE``; :mod:`.convert`);
- ``nav_msgs/Odometry`` on ``~odom`` (``odom`` → ``base_link``, the VO's covariance, the
  body's twist) and ``nav_msgs/Path`` on ``~path``;
- tf after REP-105: ``map → odom`` (the correction: identity, the odometry has no loop
  closure yet), ``odom → base_link`` from the VO, and a static ``base_link → camera``;
- ``visualization_msgs/MarkerArray``: the map points on ``~map_points`` and the defects
  (detections fused across frames, :class:`~aeroinspect.detect.localise.DefectMap`; grey
  while a candidate, seen in too few frames to be confirmed) on ``~defects``, once a second;
- ``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics``: tracking state, rate, latency,
  drops, once a second.

Every message carries its image's stamp, so ``rosbag play --clock`` with ``/use_sim_time``
stamps the outputs in the bag's time. The stereo pair is paired by
``message_filters.ApproximateTimeSynchronizer`` within ``slop`` seconds. The calibration
comes from a CAM.yaml or from the pair's ``camera_info``. All of rospy is here; the message
conversions (:mod:`.convert`) and the pipeline know nothing of ROS, so a ROS 2 node is this
file again over rclpy.
"""

import queue
import socket
import threading
import time
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from aeroinspect.camera import CameraRig
from aeroinspect.datasets.base import Frame
from aeroinspect.detect.localise import DefectMap, Detection
from aeroinspect.errors import InputError
from aeroinspect.link.frames import parse_rotation
from aeroinspect.onboard.sources import Captured
from aeroinspect.ros import convert

IMAGE_BUFFER = 2**24  # bytes: a subscriber's receive buffer, larger than an image


@dataclass(frozen=True)
class NodeConfig:
    """The node's own settings (each also a private parameter, ``~name``)."""

    left: str = "/cam0/image_raw"
    right: str = "/cam1/image_raw"  # "" for one camera
    compressed: bool = False  # sensor_msgs/CompressedImage on the topics (else Image)
    calib: str = ""  # CAM.yaml; "" reads the topics' camera_info
    slop: float = 0.005  # s: the most a stereo pair's stamps may differ
    camera_to_body: str = "forward"
    pose_topic: str = "/mavros/vision_pose/pose"
    map_frame: str = "map"
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    camera_frame: str = "camera"
    topic_timeout: float = 5.0  # s without an image before a warning; camera_info's wait
    path_length: int = 10000  # poses the Path keeps


def info_topic(image_topic: str) -> str:
    """The ``camera_info`` beside an image topic (``/cam0/image_raw`` → ``/cam0/camera_info``)."""
    head, _, _ = image_topic.rstrip("/").rpartition("/")
    return f"{head}/camera_info"


class RosCamera:
    """The onboard pipeline's source: the frames the subscription callbacks push, in order,
    until the node shuts down. A frame the pipeline has not taken when the next arrives
    waits in a short queue; beyond it the oldest is dropped (counted)."""

    def __init__(self, rig: CameraRig, name: str, period: float, depth: int = 4) -> None:
        self.rig, self.name, self.period = rig, name, period
        self._queue: queue.Queue[Captured] = queue.Queue(maxsize=depth)
        self.received = 0
        self.dropped = 0
        self._lock = threading.Lock()

    def push(self, stamp: float, left: np.ndarray, right: np.ndarray | None) -> None:
        arrived = time.monotonic()  # the capture time: latency counts from the callback
        with self._lock:
            cap = Captured(Frame(self.received, stamp, left, right), arrived)
            self.received += 1
            while True:
                try:
                    self._queue.put_nowait(cap)
                    return
                except queue.Full:
                    try:
                        self._queue.get_nowait()
                        self.dropped += 1
                    except queue.Empty:
                        pass

    def frames(self, stop: threading.Event):
        while not stop.is_set():
            try:
                yield self._queue.get(timeout=0.05)
            except queue.Empty:
                continue


def _params(cfg, rospy):
    """``cfg`` with each field the parameter server holds as ``~name`` replaced by it."""
    changes = {}
    for f in fields(cfg):
        if rospy.has_param(f"~{f.name}"):
            value = rospy.get_param(f"~{f.name}")
            default = getattr(cfg, f.name)
            try:
                changes[f.name] = type(default)(value) if default is not None else value
            except (TypeError, ValueError):
                raise InputError(f"parameter ~{f.name}: {value!r} is not a {type(default).__name__}"
                                 ) from None  # fmt: skip
    return replace(cfg, **changes)


class RosOutputs:
    """The publishers, fed by the pipeline (a sink of :class:`~aeroinspect.onboard.pipeline.
    Onboard`) and its status loop."""

    def __init__(self, rospy, cfg: NodeConfig, R_bc: np.ndarray, scale: float) -> None:
        import tf2_ros
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped, TransformStamped
        from nav_msgs.msg import Odometry, Path
        from visualization_msgs.msg import MarkerArray

        self.rospy, self.cfg, self.R_bc, self.scale = rospy, cfg, R_bc, scale
        self.pose = rospy.Publisher(cfg.pose_topic, PoseStamped, queue_size=10)
        self.odom = rospy.Publisher("~odom", Odometry, queue_size=10)
        self.path_pub = rospy.Publisher("~path", Path, queue_size=1, latch=True)
        self.points = rospy.Publisher("~map_points", MarkerArray, queue_size=1, latch=True)
        self.defects_pub = rospy.Publisher("~defects", MarkerArray, queue_size=1, latch=True)
        self.diagnostics = rospy.Publisher("/diagnostics", DiagnosticArray, queue_size=5)
        self.tf = tf2_ros.TransformBroadcaster()
        self.static_tf = tf2_ros.StaticTransformBroadcaster()
        self._TransformStamped = TransformStamped
        self._path = Path()
        self._path.header.frame_id = cfg.map_frame
        self.defect_map = DefectMap()
        self._lock = threading.Lock()
        self.published = 0
        camera = TransformStamped()
        camera.header.stamp = rospy.Time.now()
        camera.header.frame_id, camera.child_frame_id = cfg.base_frame, cfg.camera_frame
        self._fill_transform(camera.transform, convert.camera_in_body(R_bc))
        self.static_tf.sendTransform(camera)

    @staticmethod
    def _fill_pose(pose, T: np.ndarray) -> None:
        pose.position.x, pose.position.y, pose.position.z = (float(v) for v in T[:3, 3])
        q = convert.quaternion_xyzw(T[:3, :3])
        pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (
            float(v) for v in q
        )

    @staticmethod
    def _fill_transform(transform, T: np.ndarray) -> None:
        t, q = transform.translation, transform.rotation
        t.x, t.y, t.z = (float(v) for v in T[:3, 3])
        q.x, q.y, q.z, q.w = (float(v) for v in convert.quaternion_xyzw(T[:3, :3]))

    def send_pose(self, stamp_s: float, T: np.ndarray, step, resets: int, scale: float) -> None:
        """One tracked frame's pose (metric camera-to-world ``T``), on every output."""
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry

        rospy, cfg = self.rospy, self.cfg
        stamp = rospy.Time.from_sec(stamp_s)
        body = convert.body_pose_enu(T, self.R_bc)
        msg = PoseStamped()
        msg.header.stamp, msg.header.frame_id = stamp, cfg.map_frame
        self._fill_pose(msg.pose, body)
        odom = Odometry()
        odom.header.stamp, odom.header.frame_id = stamp, cfg.odom_frame
        odom.child_frame_id = cfg.base_frame
        self._fill_pose(odom.pose.pose, body)
        odom.pose.covariance = convert.pose_covariance_enu(step.covariance, self.R_bc, scale)
        twist = convert.body_twist(T, step.velocity, self.R_bc, scale)
        if twist is None:
            odom.twist.covariance = [-1.0] + [0.0] * 35
        else:
            lin, ang = twist
            odom.twist.twist.linear.x, odom.twist.twist.linear.y, odom.twist.twist.linear.z = lin
            odom.twist.twist.angular.x, odom.twist.twist.angular.y, odom.twist.twist.angular.z = ang
        transforms = []
        for parent, child, pose in ((cfg.map_frame, cfg.odom_frame, np.eye(4)),
                                    (cfg.odom_frame, cfg.base_frame, body)):  # fmt: skip
            ts = self._TransformStamped()
            ts.header.stamp, ts.header.frame_id, ts.child_frame_id = stamp, parent, child
            self._fill_transform(ts.transform, pose)
            transforms.append(ts)
        self.odom.publish(odom)
        self.tf.sendTransform(transforms)
        with self._lock:
            self._path.poses.append(msg)
            del self._path.poses[: -cfg.path_length]
            self._path.header.stamp = stamp
        self.pose.publish(msg)  # last: a lockstep publisher waits for this one
        self.published += 1

    def detections(self, cap, step, records: list[dict]) -> None:
        """A detector run's localised detections, fused into the defects."""
        for r in records:
            if r["position"] is None:
                continue
            cov = None if r["covariance"] is None else np.asarray(r["covariance"])
            with self._lock:
                self.defect_map.add(Detection(
                    r["frame"], r["timestamp"], r["class"], r["score"], tuple(r["box"]),
                    np.asarray(r["position"]), r["width_m"], cov, r["height_m"],
                ))  # fmt: skip

    def to_enu(self, points: np.ndarray) -> np.ndarray:
        """Map-frame points (the odometry's world, map units) in the ENU map frame (m)."""
        return (self.scale * np.asarray(points, float)) @ (convert.NED_TO_ENU @ self.R_bc).T

    def markers(self, points: np.ndarray) -> None:
        """The map points and the defects as marker arrays."""
        from geometry_msgs.msg import Point
        from std_msgs.msg import ColorRGBA
        from visualization_msgs.msg import Marker, MarkerArray

        now = self.rospy.Time.now()
        cloud = Marker()
        cloud.header.stamp, cloud.header.frame_id = now, self.cfg.map_frame
        cloud.ns, cloud.id, cloud.type, cloud.action = "map_points", 0, Marker.POINTS, Marker.ADD
        cloud.scale.x = cloud.scale.y = 0.02
        cloud.color = ColorRGBA(0.2, 0.6, 1.0, 0.8)
        cloud.pose.orientation.w = 1.0
        cloud.points = [Point(*map(float, p)) for p in self.to_enu(points)]
        self.points.publish(MarkerArray(markers=[cloud]))
        out = [Marker(action=Marker.DELETEALL)]
        with self._lock:
            defects = list(self.defect_map.defects)
        for k, d in enumerate(defects):
            (x, y, z), = self.to_enu(d.position[None])  # fmt: skip
            for kind, mid in ((Marker.CUBE, 2 * k + 1), (Marker.TEXT_VIEW_FACING, 2 * k + 2)):
                m = Marker()
                m.header.stamp, m.header.frame_id = now, self.cfg.map_frame
                m.ns, m.id, m.type, m.action = "defects", mid, kind, Marker.ADD
                m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
                m.pose.orientation.w = 1.0
                side = max(float(d.width_m or 0.05), 0.02)
                if kind == Marker.CUBE:
                    m.scale.x = m.scale.y = m.scale.z = side
                    m.color = (ColorRGBA(0.9, 0.3, 0.1, 0.8) if d.confirmed
                               else ColorRGBA(0.6, 0.6, 0.6, 0.4))  # a candidate: grey  # fmt: skip
                else:
                    m.pose.position.z = z + side
                    m.scale.z = 0.08
                    m.color = ColorRGBA(1.0, 1.0, 1.0, 1.0)
                    m.text = f"{k + 1} {d.kind} {d.confidence:.2f}" + (
                        "" if d.confirmed else " (candidate)"
                    )
                out.append(m)
        self.defects_pub.publish(MarkerArray(markers=out))
        with self._lock:
            path = self._path
            self.path_pub.publish(path)

    def status(self, status: dict, camera: RosCamera) -> None:
        """The pipeline's status as diagnostics."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        state = str(status.get("state"))
        ok = camera.received and state == "tracking"
        level = DiagnosticStatus.OK if ok else DiagnosticStatus.WARN
        message = state if camera.received else "no images yet"
        values = {**status, "images_received": camera.received,
                  "images_dropped_before_the_pipeline": camera.dropped}  # fmt: skip
        pairs = [KeyValue(str(k), str(v)) for k, v in values.items()]
        st = DiagnosticStatus(level=level, name="aeroinspect: odometry", message=message,
                              hardware_id="aeroinspect", values=pairs)  # fmt: skip
        arr = DiagnosticArray()
        arr.header.stamp = self.rospy.Time.now()
        arr.status = [st]
        self.diagnostics.publish(arr)


def map_points(vo) -> np.ndarray:
    """``(n, 3)`` the odometry's map points in use, copied (the tracking thread may compact
    the arrays meanwhile: each is read once, and an old array stays whole)."""
    m = vo.tracker.map
    positions, bad = m.positions, m.bad
    n = min(len(positions), len(bad))
    return np.array(positions[:n][~bad[:n]], dtype=float).reshape(-1, 3)


def _rig(cfg: NodeConfig, rospy, stereo: bool) -> CameraRig:
    """The calibration: the CAM.yaml given, or the topics' camera_info (waited for)."""
    if cfg.calib:
        from aeroinspect.datasets.detect import load_rig

        rig = load_rig(Path(cfg.calib))
        if stereo and not rig.stereo:
            raise InputError(f"{cfg.calib}: a one-camera calibration for a stereo pair")
        return rig
    from sensor_msgs.msg import CameraInfo

    infos = []
    for topic in (cfg.left, cfg.right) if stereo else (cfg.left,):
        where = info_topic(topic)
        try:
            infos.append(rospy.wait_for_message(where, CameraInfo, timeout=cfg.topic_timeout))
        except rospy.ROSException:
            raise InputError(
                f"{where}: no camera_info within {cfg.topic_timeout:g} s; give the calibration "
                "as a CAM.yaml (--calib)"
            ) from None
    return convert.rig_from_camera_info(*infos)


def run_node(cfg: NodeConfig, onboard_cfg, detector=None, stop: threading.Event | None = None):
    """Start the node (roscore must be up), run until ROS shuts down or ``stop`` is set;
    the onboard pipeline's summary. Bad input found on the way (an encoding it cannot
    read, an image whose size contradicts the calibration) ends the run with that error."""
    import message_filters
    import rospy
    from sensor_msgs.msg import CompressedImage, Image

    from aeroinspect.onboard.pipeline import Onboard

    rospy.init_node("aeroinspect", disable_signals=True)
    cfg = _params(cfg, rospy)
    onboard_cfg = _params(onboard_cfg, rospy)
    if rospy.has_param("~map_keyframes"):
        from aeroinspect.slam.tracking import TrackerConfig

        keep = int(rospy.get_param("~map_keyframes"))
        onboard_cfg = replace(onboard_cfg, tracker=TrackerConfig(max_keyframes=keep))
    stereo = bool(cfg.right) and not onboard_cfg.mono
    rig = _rig(cfg, rospy, stereo)
    R_bc = parse_rotation(cfg.camera_to_body)
    period = 1.0 / rig.rate if rig.rate else 0.05
    camera = RosCamera(rig, cfg.left, period)
    outputs = RosOutputs(rospy, cfg, R_bc, onboard_cfg.scale or 1.0)
    onboard = Onboard(camera, onboard_cfg, detector=detector, sinks=(outputs,))
    # the worker processes and their pipes first: rospy sets a global socket timeout when a
    # subscription connects (camera_info's did), which would make every socket pair made
    # after it non-blocking: clear it, then start them (rospy's own sockets set theirs)
    socket.setdefaulttimeout(None)
    onboard.warm_up()
    stop = stop or threading.Event()
    failure: list[InputError] = []
    kind = CompressedImage if cfg.compressed else Image
    to_array = convert.compressed_array if cfg.compressed else convert.image_array

    def frame(*msgs) -> None:
        if failure:
            return
        try:
            images = []
            for topic, msg in zip((cfg.left, cfg.right), msgs, strict=False):
                image = to_array(msg, topic)
                convert.check_size(rig, image, topic)
                images.append(image)
        except InputError as exc:
            failure.append(exc)
            rospy.logerr(str(exc))
            stop.set()
            return
        camera.push(msgs[0].header.stamp.to_sec(), images[0], images[1] if stereo else None)

    if stereo:
        # a receive buffer that holds a whole image (rospy's 64 KB default reads a 752×480
        # frame in pieces, late) and no Nagle delay on the images' connections
        subs = [message_filters.Subscriber(t, kind, buff_size=IMAGE_BUFFER, tcp_nodelay=True)
                for t in (cfg.left, cfg.right)]  # fmt: skip
        sync = message_filters.ApproximateTimeSynchronizer(subs, queue_size=10, slop=cfg.slop)
        sync.registerCallback(frame)
    else:
        rospy.Subscriber(cfg.left, kind, frame, queue_size=4, buff_size=IMAGE_BUFFER,
                         tcp_nodelay=True)  # fmt: skip
    rospy.on_shutdown(stop.set)
    began, warned = time.monotonic(), False
    last_markers = 0.0

    def status(s: dict) -> None:
        nonlocal warned, last_markers
        outputs.status(s, camera)
        if not camera.received and not warned and time.monotonic() - began > cfg.topic_timeout:
            warned = True
            topics = " and ".join(t for t in (cfg.left, cfg.right if stereo else "") if t)
            rospy.logwarn(
                f"no {kind.__name__} on {topics} after {cfg.topic_timeout:g} s: is the camera "
                f"publishing (rostopic hz {cfg.left})?"
                + (f" A stereo pair must be stamped within {cfg.slop:g} s." if stereo else "")
            )
        if time.monotonic() - last_markers >= 1.0:
            last_markers = time.monotonic()
            outputs.markers(map_points(onboard.vo))

    try:
        summary = onboard.run(stop, on_status=status, warm=False)
    finally:
        rospy.signal_shutdown("aeroinspect stopped")
    if failure:
        raise failure[0]
    summary["ros"] = {"images_received": camera.received, "images_dropped": camera.dropped,
                      "poses_published": outputs.published,
                      "defects": len(outputs.defect_map.defects)}  # fmt: skip
    return summary
