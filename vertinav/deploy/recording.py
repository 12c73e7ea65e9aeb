"""Flight recordings, simulated or real: MCAP files of ROS 1 messages, written and read without ROS.

One format for every flight: what the ROS node records on the Bebop, what the
evaluation records of its trials and what :func:`record_sim_flight` records.
The files open in Foxglove (MCAP, ``ros1`` profile, ``ros1msg`` schemas: the
message definitions travel in the file) and convert to a ROS 1 bag with
:func:`write_bag` (``rosbag info`` / ``rosbag play`` read it).

=============================  ============================  ===========================================
topic                          type                          content
=============================  ============================  ===========================================
``/vertinav/depth``            ``sensor_msgs/Image``         the metric depth the policy flew on, ``32FC1``
``/vertinav/depth_rejected``   ``sensor_msgs/Image``         depth frames the runner refused (any shape)
``/bebop/image_raw``           ``sensor_msgs/Image``         the camera's RGB frames, ``rgb8`` (optional)
``/bebop/cmd_vel``             ``geometry_msgs/Twist``       the command sent (bebop_autonomy fractions)
``/vertinav/command``          ``geometry_msgs/Twist``       the same in m/s and rad/s (``linear.x`` = v_x,
                                                             ``linear.z`` = v_z, ``angular.z`` = omega)
``/vertinav/action``           ``std_msgs/Int32``            the action index (-1: hover or land)
``/vertinav/status``           ``std_msgs/String``           ``"<status>:<reason>"``, e.g. ``"hover:stale"``
``/vertinav/pose``             ``geometry_msgs/PoseStamped`` the pose (simulator truth or odometry)
``/vertinav/reward``           ``std_msgs/Float64``          simulator only: the step's reward
``/vertinav/reward/<term>``    ``std_msgs/Float64``          simulator only: each reward term
``/vertinav/lidar/<name>``     ``sensor_msgs/Range``         simulator only: the Lidar summaries d1, min_x2,
                                                             min_x3, up, down (``+inf``: nothing hit, REP 117)
``/vertinav/zone``             ``std_msgs/Int32``            simulator only: the reward zone id
=============================  ============================  ===========================================

Messages are serialised with genpy (ROS's own when it is installed, else the
copy vendored in ``mcap-ros1-support``); the classes are generated at run time
from the definitions below (the same text ROS ships, so the MD5 sums match
ROS's). A file-level metadata record ``vertinav`` keeps the settings of the
flight (checkpoint, envelope, Twist scale, action and zone names, map, trial)
as JSON strings.

:func:`read_flight` reads any of them back (CRC-checked), a torn file too with
``allow_truncated=True``. The settings of the ``vertinav`` record that a replay acts on are checked
as the file is read (:func:`check_metadata`): a bad one is a :class:`RecordingError` naming the
file and the key, never a value passed on.
"""

from __future__ import annotations

import json
import math
import threading
from collections import Counter
from pathlib import Path

import numpy as np

DEPTH_TOPIC = "/vertinav/depth"
REJECTED_TOPIC = "/vertinav/depth_rejected"
RGB_TOPIC = "/bebop/image_raw"
CMD_VEL_TOPIC = "/bebop/cmd_vel"
COMMAND_TOPIC = "/vertinav/command"
ACTION_TOPIC = "/vertinav/action"
STATUS_TOPIC = "/vertinav/status"
POSE_TOPIC = "/vertinav/pose"
REWARD_TOPIC = "/vertinav/reward"
LIDAR_PREFIX = "/vertinav/lidar/"
ZONE_TOPIC = "/vertinav/zone"
LIDAR_KEYS = ("d1", "min_x2", "min_x3", "up", "down")
METADATA_NAME = "vertinav"

_SEP = "\n" + "=" * 80 + "\n"
_HEADER = "MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n"
_VECTOR3 = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
_POINT = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
_QUAT = "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
_POSE = "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"

# Full message text in the "gendeps --cat" layout that ROS 1 bags and MCAP ros1msg schemas use.
MSG_DEFINITIONS = {
    "sensor_msgs/Image": ("std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
                          "uint8 is_bigendian\nuint32 step\nuint8[] data\n" + _SEP + _HEADER),
    "sensor_msgs/Range": ("std_msgs/Header header\nuint8 ULTRASOUND=0\nuint8 INFRARED=1\nuint8 radiation_type\n"
                          "float32 field_of_view\nfloat32 min_range\nfloat32 max_range\nfloat32 range\n"
                          + _SEP + _HEADER),
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n" + _SEP + _VECTOR3,
    "geometry_msgs/PoseStamped": ("std_msgs/Header header\ngeometry_msgs/Pose pose\n" + _SEP + _HEADER + _SEP
                                  + _POSE + _SEP + _POINT + _SEP + _QUAT),
    "std_msgs/Int32": "int32 data\n",
    "std_msgs/String": "string data\n",
    "std_msgs/Float64": "float64 data\n",
}

_classes: dict = {}
_classes_lock = threading.Lock()


class RecordingError(ValueError):
    """A recording is not a readable flight, or its metadata holds a bad setting; the message names the file."""


CAMERA_KEYS = ("height", "width", "hfov_deg", "vfov_deg", "max_range")  # the simulator's depth camera
TWIST_SCALE_KEYS = ("max_linear", "max_angular", "max_vertical")  # to_twist's normalisers
IMAGE_KEYS = ("mode", "min_depth", "max_depth", "size")  # DepthToImage settings


def _finite(value, low: float = 0.0, low_open: bool = True, high: float = math.inf) -> bool:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    v = float(value)
    return math.isfinite(v) and (v > low if low_open else v >= low) and v <= high


def _names(value) -> bool:
    return isinstance(value, list) and all(isinstance(n, str) for n in value)


def check_metadata(metadata: dict, path) -> dict:
    """Check the settings of a recording's ``vertinav`` record that replays act on; returns ``metadata``.

    ``frame_timeout`` (s) and ``control_hz`` (Hz): positive finite numbers; ``control_period`` (s): a
    finite number >= 0; ``twist_scale``: a mapping of :data:`TWIST_SCALE_KEYS` to positive finite numbers;
    ``envelope``: a mapping :meth:`SafetyEnvelope.from_dict <vertinav.deploy.envelope.SafetyEnvelope.from_dict>`
    accepts (known keys, values in range); ``action_names``, ``zone_names``: lists of strings; ``camera``:
    a mapping of :data:`CAMERA_KEYS` to positive finite numbers; ``frames``: an integer in [1, 64];
    ``image``: a mapping of :data:`IMAGE_KEYS`. Other keys (``source``, ``map``, ...) are free. A bad value
    raises :class:`RecordingError` naming the file and the key.
    """
    def bad(key, rule):
        value = repr(metadata[key])
        raise RecordingError(f"{path}: its metadata '{key}' must be {rule}, got "
                             f"{value if len(value) <= 80 else value[:77] + '...'}")

    for key in ("frame_timeout", "control_hz"):
        if key in metadata and not _finite(metadata[key], high=1e6):
            bad(key, "a positive finite number" + (" of seconds" if key == "frame_timeout" else " (Hz)"))
    if "control_period" in metadata and not _finite(metadata["control_period"], low_open=False, high=1e6):
        bad("control_period", "a finite number of seconds >= 0")
    if "twist_scale" in metadata and metadata["twist_scale"] is not None:
        scale = metadata["twist_scale"]
        if not isinstance(scale, dict) or set(scale) - set(TWIST_SCALE_KEYS) or \
                not all(_finite(v, high=1e6) for v in scale.values()):
            bad("twist_scale", f"a mapping of {list(TWIST_SCALE_KEYS)} to positive finite numbers")
    if "envelope" in metadata and metadata["envelope"] is not None:
        from vertinav.deploy.envelope import SafetyEnvelope

        if not isinstance(metadata["envelope"], dict):
            bad("envelope", "a mapping of SafetyEnvelope settings")
        try:
            SafetyEnvelope.from_dict(metadata["envelope"])
        except (KeyError, TypeError, ValueError) as err:
            msg = str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)
            raise RecordingError(f"{path}: its metadata 'envelope' is not a safety envelope: {msg}") from None
    for key in ("action_names", "zone_names"):
        if key in metadata and not _names(metadata[key]):
            bad(key, "a list of names (strings)")
    if "camera" in metadata:
        cam = metadata["camera"]
        if not isinstance(cam, dict) or set(cam) - set(CAMERA_KEYS) or not all(_finite(v, high=1e6)
                                                                              for v in cam.values()):
            bad("camera", f"a mapping of {list(CAMERA_KEYS)} to positive finite numbers")
    if "frames" in metadata and (isinstance(metadata["frames"], bool) or not isinstance(metadata["frames"], int)
                                 or not 1 <= metadata["frames"] <= 64):
        bad("frames", "an integer in [1, 64]")
    if "image" in metadata:
        image = metadata["image"]
        if not isinstance(image, dict) or set(image) - set(IMAGE_KEYS):
            bad("image", f"a mapping of {list(IMAGE_KEYS)} (depths finite, in metres)")
        from vertinav.envs.transforms import MAX_DEPTH, MIN_DEPTH, check_depth_range  # torch: only when needed

        try:  # the depth range's one rule, a missing end as DepthToImage's default
            check_depth_range("image", image.get("min_depth", MIN_DEPTH), image.get("max_depth", MAX_DEPTH))
        except ValueError as err:
            bad("image", f"a mapping of {list(IMAGE_KEYS)} with a depth range DepthToImage takes ({err})")
    return metadata


def _require_mcap_ros1():
    try:
        import mcap_ros1  # noqa: F401
    except ImportError as err:
        raise ImportError("flight recordings need mcap-ros1-support, a dependency of vertinav: "
                          "pip install mcap-ros1-support") from err


def _dynamic():
    try:
        from genpy import dynamic  # a ROS install's genpy, if there is one
    except ImportError:
        _require_mcap_ros1()
        from mcap_ros1._vendor.genpy import dynamic
    return dynamic


def message_class(msg_type: str, definition: str | None = None):
    """The genpy message class for ``msg_type`` (generated once per process).

    ``definition``: the full text (as in an MCAP schema); default :data:`MSG_DEFINITIONS`.
    """
    with _classes_lock:
        if msg_type not in _classes:
            text = definition if definition is not None else MSG_DEFINITIONS.get(msg_type)
            if text is None:
                raise KeyError(f"no message definition for {msg_type}; known: {sorted(MSG_DEFINITIONS)}")
            _classes[msg_type] = _dynamic().generate_dynamic(msg_type, text)[msg_type]
        return _classes[msg_type]


def _ns(stamp: float) -> int:
    ns = int(round(float(stamp) * 1e9))
    if ns < 0:
        raise ValueError(f"recording stamps must be >= 0 s, got {stamp}")
    return ns


def _set_header(msg, stamp_ns: int, frame_id: str, seq: int):
    msg.header.seq = seq
    msg.header.stamp.secs, msg.header.stamp.nsecs = divmod(stamp_ns, 1_000_000_000)
    msg.header.frame_id = frame_id


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(qx, qy, qz, qw) of a rotation by ``yaw`` about z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def quaternion_yaw(q: np.ndarray) -> np.ndarray:
    """Yaw of ``[..., (qx, qy, qz, qw)]`` quaternions."""
    q = np.asarray(q, dtype=np.float64)
    return np.arctan2(2 * (q[..., 3] * q[..., 2] + q[..., 0] * q[..., 1]), 1 - 2 * (q[..., 1] ** 2 + q[..., 2] ** 2))


def pose_to_array(pose) -> np.ndarray:
    """``[x, y, z, yaw]`` or ``[x, y, z, qx, qy, qz, qw]`` -> float64 ``[x, y, z, qx, qy, qz, qw]``."""
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.size == 4:
        return np.array([p[0], p[1], p[2], *yaw_to_quaternion(float(p[3]))], dtype=np.float64)
    if p.size == 7:
        return p.copy()
    raise ValueError(f"a pose is [x, y, z, yaw] or [x, y, z, qx, qy, qz, qw], got {p.size} values")


class FlightRecorder:
    """Writes a flight to an MCAP file (ROS 1 profile). Use as a context manager, or call :meth:`close`.

    The file is valid (has its summary and footer) only after :meth:`close`; a crash
    leaves a truncated file whose complete chunks :func:`read_flight` can still read
    with ``allow_truncated=True``. Every write is thread-safe.
    """

    def __init__(self, path, metadata: dict | None = None, chunk_size: int = 256 * 1024):
        _require_mcap_ros1()
        from mcap_ros1.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # noqa: SIM115 -- closed in close()
        self._writer = Writer(self._file, chunk_size=chunk_size)
        self._seq: dict[str, int] = {}
        self._lock = threading.Lock()
        self.closed = False
        if metadata:
            self._writer.add_metadata(METADATA_NAME, {str(k): v if isinstance(v, str) else json.dumps(v)
                                                      for k, v in metadata.items()})

    def _write(self, topic: str, msg, stamp_ns: int):
        with self._lock:
            if self.closed:
                raise ValueError(f"recording {self.path} is closed")
            seq = self._seq.get(topic, 0)
            self._seq[topic] = seq + 1
            if hasattr(msg, "header"):
                msg.header.seq = seq
            self._writer.write_message(topic, msg, log_time=stamp_ns, publish_time=stamp_ns, sequence=seq)

    def _image(self, stamp_ns, array: np.ndarray, encoding: str, frame_id: str):
        msg = message_class("sensor_msgs/Image")()
        _set_header(msg, stamp_ns, frame_id, 0)
        msg.height, msg.width = int(array.shape[0]), int(array.shape[1])
        msg.encoding = encoding
        msg.is_bigendian = 0
        msg.step = msg.width * array.dtype.itemsize * (array.shape[2] if array.ndim == 3 else 1)
        msg.data = np.ascontiguousarray(array).tobytes()
        return msg

    def write_depth(self, stamp: float, depth: np.ndarray, frame_id: str = "camera", topic: str = DEPTH_TOPIC):
        """Metric depth ``[H, W]`` (metres) as a ``32FC1`` little-endian image."""
        with np.errstate(over="ignore", invalid="ignore"):
            depth = np.asarray(depth).astype("<f4", copy=False)
        if depth.ndim != 2:
            raise ValueError(f"depth must be [H, W], got shape {depth.shape}")
        ns = _ns(stamp)
        self._write(topic, self._image(ns, depth, "32FC1", frame_id), ns)

    def write_rejected(self, stamp: float, depth: np.ndarray, frame_id: str = "camera"):
        """A depth frame the runner refused (wrong size, out of range, ...), kept apart from the flown ones."""
        self.write_depth(stamp, depth, frame_id, topic=REJECTED_TOPIC)

    def write_rgb(self, stamp: float, rgb: np.ndarray, frame_id: str = "camera", topic: str = RGB_TOPIC):
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be uint8 [H, W, 3], got {rgb.dtype} {rgb.shape}")
        ns = _ns(stamp)
        self._write(topic, self._image(ns, rgb, "rgb8", frame_id), ns)

    def _twist(self, stamp, lx, ly, lz, az, topic):
        msg = message_class("geometry_msgs/Twist")()
        msg.linear.x, msg.linear.y, msg.linear.z = float(lx), float(ly), float(lz)
        msg.angular.z = float(az)
        self._write(topic, msg, _ns(stamp))

    def write_twist(self, stamp: float, twist, topic: str = CMD_VEL_TOPIC):
        """A :class:`~vertinav.deploy.envelope.Twist` (or ``(linear_x, linear_y, linear_z, angular_z)``)."""
        lx, ly, lz, az = twist.as_tuple() if hasattr(twist, "as_tuple") else tuple(twist)
        self._twist(stamp, lx, ly, lz, az, topic)

    def write_velocity(self, stamp: float, vx: float, wz: float, vz: float):
        """A physical command (m/s, rad/s, m/s) on ``/vertinav/command``."""
        self._twist(stamp, vx, 0.0, vz, wz, COMMAND_TOPIC)

    def _scalar(self, msg_type: str, topic: str, stamp: float, value):
        msg = message_class(msg_type)()
        msg.data = value
        self._write(topic, msg, _ns(stamp))

    def write_action(self, stamp: float, action_index: int, status: str = "ok", reason: str = ""):
        self._scalar("std_msgs/Int32", ACTION_TOPIC, stamp, int(action_index))
        self._scalar("std_msgs/String", STATUS_TOPIC, stamp, f"{status}:{reason}")

    def write_command(self, cmd, stamp: float | None = None):
        """A runner :class:`~vertinav.deploy.runner.Command`: ``cmd_vel``, the physical command, action, status."""
        stamp = cmd.stamp if stamp is None else stamp
        self.write_twist(stamp, cmd.twist)
        self.write_velocity(stamp, cmd.vx, cmd.wz, cmd.vz)
        self.write_action(stamp, cmd.action_index, cmd.status, cmd.reason)

    def write_pose(self, stamp: float, pose, frame_id: str = "map"):
        p = pose_to_array(pose)
        ns = _ns(stamp)
        msg = message_class("geometry_msgs/PoseStamped")()
        _set_header(msg, ns, frame_id, 0)
        pos, q = msg.pose.position, msg.pose.orientation
        pos.x, pos.y, pos.z = (float(v) for v in p[:3])
        q.x, q.y, q.z, q.w = (float(v) for v in p[3:])
        self._write(POSE_TOPIC, msg, ns)

    def write_reward(self, stamp: float, reward: float, terms: dict | None = None):
        """Simulator: the step's reward on ``/vertinav/reward`` and each term on ``/vertinav/reward/<term>``."""
        self._scalar("std_msgs/Float64", REWARD_TOPIC, stamp, float(reward))
        for name, value in (terms or {}).items():
            self._scalar("std_msgs/Float64", f"{REWARD_TOPIC}/{name}", stamp, float(value))

    def write_lidar(self, stamp: float, lidar, max_range: float = 10.0):
        """Simulator: the five Lidar summaries (:data:`LIDAR_KEYS`, metres; inf = nothing hit) as ``Range``."""
        values = np.asarray(lidar, dtype=np.float64).reshape(-1)
        if values.size != len(LIDAR_KEYS):
            raise ValueError(f"lidar must hold {len(LIDAR_KEYS)} values {LIDAR_KEYS}, got {values.size}")
        ns = _ns(stamp)
        for name, value in zip(LIDAR_KEYS, values):
            msg = message_class("sensor_msgs/Range")()
            _set_header(msg, ns, f"lidar_{name}", 0)
            msg.radiation_type = 1  # INFRARED: a light ranger
            msg.field_of_view, msg.min_range, msg.max_range = 0.0, 0.0, float(max_range)
            msg.range = float(value) if not math.isnan(value) else math.inf
            self._write(LIDAR_PREFIX + name, msg, ns)

    def write_zone(self, stamp: float, zone: int):
        """Simulator: the reward zone id (names in the metadata's ``zone_names``)."""
        self._scalar("std_msgs/Int32", ZONE_TOPIC, stamp, int(zone))

    def close(self):
        with self._lock:
            if self.closed:
                return
            self.closed = True
            try:
                self._writer.finish()
            finally:
                self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ---------------------------------------------------------------------------- reading
_MAGIC = b"\x89MCAP0\r\n"


def _decode_image(msg, where: str) -> np.ndarray:
    h, w, step, enc = int(msg.height), int(msg.width), int(msg.step), msg.encoding
    data = bytes(msg.data) if not isinstance(msg.data, bytes) else msg.data
    big = bool(msg.is_bigendian)
    try:
        if enc == "32FC1":
            arr = np.frombuffer(data, dtype=">f4" if big else "<f4").reshape(h, step // 4)[:, :w]
            return arr.astype(np.float32)
        if enc == "16UC1":  # millimetres, the usual depth-camera encoding
            arr = np.frombuffer(data, dtype=">u2" if big else "<u2").reshape(h, step // 2)[:, :w]
            return arr.astype(np.float32) / 1000.0
        if enc in ("rgb8", "bgr8"):
            arr = np.frombuffer(data, dtype=np.uint8).reshape(h, step)[:, : w * 3].reshape(h, w, 3)
            return arr[..., ::-1].copy() if enc == "bgr8" else arr.copy()
    except ValueError as err:
        raise RecordingError(f"{where}: a {h} x {w} {enc} image with step {step} does not fit its "
                             f"{len(data)} bytes ({err})") from err
    raise RecordingError(f"{where}: unsupported image encoding {enc!r} (expected 32FC1, 16UC1, rgb8 or bgr8)")


def _stamp_ns(stamp) -> int:
    return int(stamp.secs) * 1_000_000_000 + int(stamp.nsecs)


def _arrays(values, stamps, dtype=None):
    ns = np.asarray(stamps, dtype=np.int64)
    return (np.asarray(values, dtype=dtype) if dtype is not None else values), ns


class _Collector:
    """Sorts decoded messages into the series :func:`read_flight` returns."""

    def __init__(self, path, depth_topic, rgb_topic, cmd_topic):
        self.path = path
        self.image_topics = {depth_topic: "depth", REJECTED_TOPIC: "rejected", rgb_topic: "rgb"}
        self.cmd_topic = cmd_topic
        from mcap_ros1.decoder import DecoderFactory

        self.factory, self.decoders = DecoderFactory(), {}
        self.series: dict[str, list] = {}
        self.stamps: dict[str, list] = {}
        self.topics: set[str] = set()

    def add(self, key, value, ns):
        self.series.setdefault(key, []).append(value)
        self.stamps.setdefault(key, []).append(int(ns))

    def wants(self, topic: str) -> bool:
        return (topic in self.image_topics or topic in (self.cmd_topic, COMMAND_TOPIC, ACTION_TOPIC, STATUS_TOPIC,
                                                        POSE_TOPIC, REWARD_TOPIC, ZONE_TOPIC)
                or topic.startswith(REWARD_TOPIC + "/") or topic.startswith(LIDAR_PREFIX))

    def take(self, schema, channel, message):
        topic = channel.topic
        self.topics.add(topic)
        if not self.wants(topic):
            return
        where = f"{self.path} topic {topic}"
        if schema is None or channel.message_encoding != "ros1":
            raise RecordingError(f"{where}: not a ROS 1 message (encoding {channel.message_encoding!r})")
        decoder = self.decoders.get(schema.id)
        if decoder is None:
            decoder = self.decoders[schema.id] = self.factory.decoder_for(channel.message_encoding, schema)
        ros_msg = decoder(message.data)
        ns = int(message.log_time)
        if topic in self.image_topics:
            key = self.image_topics[topic]
            value = _decode_image(ros_msg, where)
            if key in ("depth", "rejected") and (value.dtype != np.float32 or value.ndim != 2):
                raise RecordingError(f"{where}: expected a depth image, got encoding {ros_msg.encoding!r}")
            if key == "rgb" and value.ndim != 3:
                raise RecordingError(f"{where}: expected an RGB image, got encoding {ros_msg.encoding!r}")
            self.add(key, value, _stamp_ns(ros_msg.header.stamp))
        elif topic == self.cmd_topic:
            self.add("twist", (ros_msg.linear.x, ros_msg.linear.y, ros_msg.linear.z, ros_msg.angular.z), ns)
        elif topic == COMMAND_TOPIC:
            self.add("command", (ros_msg.linear.x, ros_msg.angular.z, ros_msg.linear.z), ns)
        elif topic == ACTION_TOPIC:
            self.add("action", ros_msg.data, ns)
        elif topic == STATUS_TOPIC:
            self.add("status", ros_msg.data, ns)
        elif topic == POSE_TOPIC:
            p, q = ros_msg.pose.position, ros_msg.pose.orientation
            self.add("pose", (p.x, p.y, p.z, q.x, q.y, q.z, q.w), _stamp_ns(ros_msg.header.stamp))
        elif topic == REWARD_TOPIC:
            self.add("reward", ros_msg.data, ns)
        elif topic.startswith(REWARD_TOPIC + "/"):
            self.add("term:" + topic[len(REWARD_TOPIC) + 1:], ros_msg.data, ns)
        elif topic.startswith(LIDAR_PREFIX) and topic[len(LIDAR_PREFIX):] in LIDAR_KEYS:
            self.add("lidar:" + topic[len(LIDAR_PREFIX):], ros_msg.range, _stamp_ns(ros_msg.header.stamp))
        elif topic == ZONE_TOPIC:
            self.add("zone", ros_msg.data, ns)

    def result(self) -> dict:
        out: dict = {}
        empty = {"depth": ((0, 0, 0), np.float32), "rgb": ((0, 0, 0, 3), np.uint8), "twist": ((0, 4), np.float64),
                 "command": ((0, 3), np.float64), "action": ((0,), np.int64), "status": ((0,), "<U1"),
                 "pose": ((0, 7), np.float64), "reward": ((0,), np.float64), "lidar": ((0, 5), np.float64),
                 "zone": ((0,), np.int64)}
        for key, (shape, dtype) in empty.items():
            out[key] = np.zeros(shape, dtype)
            out[key + "_stamps_ns"] = np.zeros(0, np.int64)
        rejected = list(zip(self.stamps.get("rejected", []), self.series.get("rejected", [])))
        # images of one series change size (another writer's file): the odd ones join the rejected frames
        for key in ("depth", "rgb"):
            values = self.series.get(key)
            if not values:
                continue
            stamps = self.stamps[key]
            shape = Counter(v.shape for v in values).most_common(1)[0][0]
            keep = [i for i, v in enumerate(values) if v.shape == shape]
            if key == "depth":
                rejected += [(stamps[i], values[i]) for i in range(len(values)) if values[i].shape != shape]
            out[key] = np.stack([values[i] for i in keep])
            out[key + "_stamps_ns"] = np.asarray([stamps[i] for i in keep], dtype=np.int64)
        rejected.sort(key=lambda r: r[0])
        out["rejected"] = [v for _, v in rejected]
        out["rejected_stamps_ns"] = np.asarray([s for s, _ in rejected], dtype=np.int64)
        for key, dtype in (("twist", np.float64), ("command", np.float64), ("action", np.int64), ("status", str),
                           ("pose", np.float64), ("reward", np.float64), ("zone", np.int64)):
            if self.series.get(key):
                out[key], out[key + "_stamps_ns"] = _arrays(self.series[key], self.stamps[key], dtype)
        out["reward_terms"], out["reward_terms_stamps_ns"] = {}, {}
        for key in sorted(k for k in self.series if k.startswith("term:")):
            name = key[5:]
            out["reward_terms"][name], out["reward_terms_stamps_ns"][name] = _arrays(
                self.series[key], self.stamps[key], np.float64)
        rows: dict[int, dict] = {}
        for name in LIDAR_KEYS:
            for ns, v in zip(self.stamps.get("lidar:" + name, []), self.series.get("lidar:" + name, [])):
                rows.setdefault(ns, {})[name] = v
        full = sorted(ns for ns, r in rows.items() if len(r) == len(LIDAR_KEYS))  # a torn file may cut a row
        if full:
            out["lidar"] = np.asarray([[rows[ns][k] for k in LIDAR_KEYS] for ns in full], dtype=np.float64)
            out["lidar_stamps_ns"] = np.asarray(full, dtype=np.int64)
        for key in [k for k in out if k.endswith("_stamps_ns") and isinstance(out[k], np.ndarray)]:
            out[key[:-3]] = out[key] / 1e9
        out["reward_terms_stamps"] = {k: v / 1e9 for k, v in out["reward_terms_stamps_ns"].items()}
        out["pose_yaw"] = quaternion_yaw(out["pose"][:, 3:]) if len(out["pose"]) else np.zeros(0)
        out["topics"] = sorted(self.topics)
        return out


def read_flight(path, depth_topic: str = DEPTH_TOPIC, rgb_topic: str = RGB_TOPIC, cmd_topic: str = CMD_VEL_TOPIC,
                allow_truncated: bool = False) -> dict:
    """Read a recording back into numpy arrays, checking every chunk's CRC.

    Returns a dict with ``depth`` float32 ``[N, H, W]`` (the frames flown on; frames
    of another size on that topic move to ``rejected``), ``rejected`` (a list of the
    refused depth frames, each ``[h, w]``), ``rgb`` uint8 ``[N', H, W, 3]``, ``twist``
    float64 ``[M, 4]`` (``linear_x, linear_y, linear_z, angular_z`` of ``cmd_vel``),
    ``command`` float64 ``[M, 3]`` (``vx, wz, vz`` in m/s and rad/s), ``action`` int64
    ``[K]``, ``status`` str ``[K]``, ``pose`` float64 ``[P, 7]`` (``x, y, z, qx, qy, qz,
    qw``) and ``pose_yaw`` ``[P]``, and from the simulator ``reward`` ``[R]``,
    ``reward_terms`` (``{term: [R]}``), ``lidar`` float64 ``[L, 5]`` (:data:`LIDAR_KEYS`,
    inf = nothing hit) and ``zone`` int64 ``[Z]``; each with ``<key>_stamps`` (float64
    seconds: the header stamp for images, poses and Lidar readings, the log time
    otherwise) and ``<key>_stamps_ns`` (int64 nanoseconds); plus ``metadata`` (the
    ``vertinav`` record, JSON values decoded), ``topics`` and ``truncated`` (bool).
    Messages are in log-time order.

    Raises ``FileNotFoundError`` for a missing file and :class:`RecordingError` (a
    ``ValueError``) naming the file when it is not an MCAP file, is truncated (unless
    ``allow_truncated``: then the complete chunks are read, each still CRC-checked), is
    corrupt (a CRC mismatch included), holds none of the flight topics, or its metadata
    holds a bad setting (:func:`check_metadata`).
    """
    _require_mcap_ros1()
    from mcap.stream_reader import CRCValidationError
    from mcap.reader import NonSeekingReader, make_reader

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"recording {path} does not exist")
    with open(path, "rb") as f:
        head = f.read(len(_MAGIC))
        f.seek(0, 2)
        size = f.tell()
        f.seek(max(0, size - len(_MAGIC)))
        tail = f.read(len(_MAGIC))
    if head != _MAGIC:
        raise RecordingError(f"{path} is not an MCAP recording (its first bytes are {head!r}, not the MCAP magic)")
    truncated = size < 2 * len(_MAGIC) or tail != _MAGIC
    if truncated and not allow_truncated:
        raise RecordingError(f"{path} is truncated: it has no MCAP footer (the recorder did not close it, e.g. the "
                         f"flight was killed or the copy is incomplete); read_flight(..., allow_truncated=True) "
                         f"recovers the complete chunks")

    got = _Collector(path, depth_topic, rgb_topic, cmd_topic)
    metadata: dict = {}

    def keep_metadata(record):
        if record.name == METADATA_NAME:
            for k, v in record.metadata.items():
                try:
                    metadata[k] = json.loads(v)
                except ValueError:
                    metadata[k] = v

    try:
        with open(path, "rb") as f:
            if truncated:
                from mcap.records import Metadata

                reader = NonSeekingReader(f, validate_crcs=True)
                try:
                    for schema, channel, message in reader.iter_messages(log_time_order=False):
                        got.take(schema, channel, message)
                except (ValueError, CRCValidationError):
                    raise
                except Exception:  # noqa: BLE001 -- the tear: keep what was complete
                    pass
                f.seek(0)
                try:  # metadata written at the start survive the tear
                    from mcap.stream_reader import StreamReader

                    for record in StreamReader(f, validate_crcs=False).records:
                        if isinstance(record, Metadata):
                            keep_metadata(record)
                except Exception:  # noqa: BLE001 -- the tear again
                    pass
            else:
                reader = make_reader(f, validate_crcs=True)
                summary = reader.get_summary()
                if summary is not None:
                    got.topics.update(c.topic for c in summary.channels.values())
                for schema, channel, message in reader.iter_messages(log_time_order=True):
                    got.take(schema, channel, message)
                for record in reader.iter_metadata():
                    keep_metadata(record)
    except CRCValidationError as err:
        raise RecordingError(f"{path} is corrupt: {err}") from err
    except ValueError as err:
        if str(path) in str(err):
            raise
        raise RecordingError(f"{path} is not a readable flight recording: {err}") from err
    except Exception as err:  # noqa: BLE001 -- mcap raises many kinds (InvalidMagic, EndOfFile, CRC...)
        raise RecordingError(f"{path} is corrupt or not a ROS 1 MCAP flight recording: "
                             f"{type(err).__name__}: {err}") from err
    if not got.series and truncated:
        raise RecordingError(f"{path} is truncated and holds no complete chunk of messages ({size} bytes)")
    if not got.series:
        raise RecordingError(f"{path} holds none of the flight topics (/vertinav/*, {rgb_topic}, {cmd_topic})"
                             f" (its topics: {sorted(got.topics) or 'none'})")
    result = {"path": str(path), "metadata": check_metadata(metadata, path), "truncated": truncated}
    result.update(got.result())
    return result


# ------------------------------------------------------------------------ ROS 1 bags
def write_bag(mcap_path, bag_path) -> Path:
    """Convert a recording to a ROS 1 bag (needs ROS's ``rosbag`` Python package).

    Messages are copied as they are serialised (no decoding); each topic's type,
    MD5 sum and definition come from the file's ``ros1msg`` schema.
    """
    try:
        import genpy
        import rosbag
    except ImportError as err:
        raise ImportError("write_bag needs ROS 1's rosbag and genpy (Debian: apt-get install python3-rosbag)") \
            from err
    from mcap.reader import make_reader

    bag_path = Path(bag_path)
    classes: dict[int, type] = {}
    with open(mcap_path, "rb") as f, rosbag.Bag(str(bag_path), "w") as bag:
        reader = make_reader(f, validate_crcs=True)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if schema is None or schema.encoding != "ros1msg":
                raise ValueError(f"{mcap_path}: topic {channel.topic} is not a ROS 1 message "
                                 f"(schema encoding {getattr(schema, 'encoding', None)!r})")
            if schema.id not in classes:
                classes[schema.id] = message_class(schema.name, schema.data.decode())
            cls = classes[schema.id]
            bag.write(channel.topic, (cls._type, message.data, cls._md5sum, cls),
                      t=genpy.Time(nsecs=message.log_time), raw=True)
    return bag_path


# ------------------------------------------------------------------ simulated flights
def record_sim_flight(path, checkpoint_or_runner, steps: int = 50, seed: int = 0, map: str = "map_a",
                      start_index: int | None = 0, fly: str = "envelope", env: dict | None = None,
                      start_time: float = 0.0, **runner_kwargs) -> dict:
    """Fly the simulator with a :class:`~vertinav.deploy.runner.PolicyRunner` and record it.

    ``checkpoint_or_runner``: a checkpoint path (a runner is built with
    ``runner_kwargs``) or a runner. ``fly="envelope"``: the simulated drone flies the
    commanded real-world speeds (the runner's action table, plus an all-zero hover
    action for hover commands); ``fly="sim"``: it flies the simulator's own action
    speeds (hover still hovers). The flight ends after ``steps`` decisions, at the
    simulator's termination, or on a *land* command.

    Every decision ``k`` records, at ``start_time + k * step_time`` (whole
    nanoseconds): the depth frame the runner got, the pose, the command, and the
    simulator's reward, reward terms, Lidar summaries and zone that came with the
    frame. Returns the recorded data as :func:`read_flight` would return it (less
    ``metadata``).
    """
    from vertinav.deploy.runner import LAND, PolicyRunner
    from vertinav.envs import NavSimulator
    from vertinav.envs.rewards.paper import ZONE_NAMES

    runner = checkpoint_or_runner if isinstance(checkpoint_or_runner, PolicyRunner) else \
        PolicyRunner(checkpoint_or_runner, **runner_kwargs)
    if fly not in ("envelope", "sim"):
        raise ValueError(f"fly must be 'envelope' or 'sim', got {fly!r}")
    ckpt_env = dict(((runner.info.get("config") or {}).get("env") or {}).get("sim") or {})
    ckpt_env.pop("actions", None)
    cfg = {**{k: v for k, v in ckpt_env.items() if k in ("dynamics", "camera", "control_hz", "physics_dt",
                                                         "controller_decimation")},
           **(env or {}), "map": map, "max_steps": max(int(steps), 1) + 1}
    if fly == "envelope":
        actions = [{"name": a.name, "vx": a.vx, "wz": a.wz, "vz": a.vz} for a in runner.actions]
    else:
        actions = [dict(a) for a in runner.info["actions"]]
    cfg["actions"] = actions + [{"name": "hover"}]
    hover_index = len(actions)
    sim = NavSimulator(cfg)
    sim.seed(seed)
    obs = sim.reset(start_index)
    if obs["depth"].shape != runner.input_shape:
        raise ValueError(f"the simulator's depth frames are {obs['depth'].shape} but the runner "
                         f"takes {runner.input_shape}: build the runner with input_shape={obs['depth'].shape}")
    step_ns = int(round(sim.step_time * 1e9))
    t0_ns = _ns(start_time)
    metadata = {"source": f"simulator map={map} seed={seed} start_index={start_index} fly={fly}",
                "checkpoint": str(runner.checkpoint_path), "envelope": runner.envelope.as_dict(),
                "twist_scale": runner.twist_scale, "frame_timeout": runner.frame_timeout,
                "control_period": runner.control_period,
                "action_names": [a.name for a in runner.actions], "zone_names": list(ZONE_NAMES)}
    out = {k: [] for k in ("depth", "twist", "command", "action", "status", "pose", "reward", "lidar", "zone", "ns")}
    terms: dict[str, list] = {}
    with FlightRecorder(path, metadata=metadata) as rec:
        for k in range(int(steps)):
            ns = t0_ns + k * step_ns
            stamp = ns / 1e9
            depth = np.asarray(obs["depth"], dtype=np.float32)
            cmd = runner.step(depth, stamp)
            rec.write_depth(stamp, depth)
            rec.write_pose(stamp, obs["pose"])
            rec.write_command(cmd, stamp)
            rec.write_reward(stamp, obs["reward"], obs["terms"])
            rec.write_lidar(stamp, obs["lidar"])
            rec.write_zone(stamp, obs["zone"])
            out["depth"].append(depth.copy())
            out["command"].append((cmd.vx, cmd.wz, cmd.vz))
            out["reward"].append(float(obs["reward"]))
            out["lidar"].append(np.asarray(obs["lidar"], np.float64))
            out["zone"].append(int(obs["zone"]))
            for name, value in obs["terms"].items():
                terms.setdefault(name, []).append(float(value))
            out["pose"].append(pose_to_array(obs["pose"]))
            out["twist"].append(cmd.twist.as_tuple())
            out["action"].append(cmd.action_index)
            out["status"].append(f"{cmd.status}:{cmd.reason}")
            out["ns"].append(ns)
            if cmd.status == LAND:
                break
            obs = sim.step(cmd.action_index if cmd.action_index >= 0 else hover_index)
            if obs["terminated"] or obs["truncated"]:
                break
    ns = np.asarray(out["ns"], dtype=np.int64)
    result = {"path": str(path), "truncated": False}
    result.update(_Collector(path, DEPTH_TOPIC, RGB_TOPIC, CMD_VEL_TOPIC).result())  # the empty series
    result.update(depth=np.stack(out["depth"]), twist=np.asarray(out["twist"], np.float64),
                  command=np.asarray(out["command"], np.float64), action=np.asarray(out["action"], np.int64),
                  status=np.asarray(out["status"], dtype=str), pose=np.stack(out["pose"]),
                  reward=np.asarray(out["reward"], np.float64), lidar=np.stack(out["lidar"]),
                  zone=np.asarray(out["zone"], np.int64))
    for key in ("depth", "twist", "command", "action", "status", "pose", "reward", "lidar", "zone"):
        result[key + "_stamps_ns"] = ns
        result[key + "_stamps"] = ns / 1e9
    result["reward_terms"] = {k: np.asarray(v, np.float64) for k, v in sorted(terms.items())}
    result["reward_terms_stamps_ns"] = {k: ns for k in result["reward_terms"]}
    result["reward_terms_stamps"] = {k: ns / 1e9 for k in result["reward_terms"]}
    result["pose_yaw"] = quaternion_yaw(result["pose"][:, 3:])
    result.pop("topics")
    return result
