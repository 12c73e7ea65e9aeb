"""Flight recordings: MCAP files of ROS 1 messages, written and read without ROS.

Topics (ROS 1 message types; the files open in Foxglove Studio and convert to
rosbags with the ``mcap`` CLI):

=====================  =========================  ===============================================
topic                  type                       content
=====================  =========================  ===============================================
``/vertinav/depth``    ``sensor_msgs/Image``      the metric depth the policy saw, ``32FC1``
``/bebop/image_raw``   ``sensor_msgs/Image``      the camera's RGB frames, ``rgb8`` (optional)
``/bebop/cmd_vel``     ``geometry_msgs/Twist``    the command sent (bebop_autonomy fractions)
``/vertinav/action``   ``std_msgs/Int32``         the action index (-1: hover or land)
``/vertinav/status``   ``std_msgs/String``        ``"<status>:<reason>"``, e.g. ``"hover:stale"``
``/vertinav/pose``     ``geometry_msgs/PoseStamped``  the pose (simulator truth or odometry)
=====================  =========================  ===============================================

Messages are serialised with the genpy code vendored in ``mcap-ros1-support``:
the classes are generated at run time from the message definitions below (the
same text ROS ships, so the MD5 sums match ROS's). A file-level metadata record
``vertinav`` keeps the settings of the flight (checkpoint, envelope, Twist
scale) as JSON strings.
"""

from __future__ import annotations

import json
import math
import threading
from pathlib import Path

import numpy as np

DEPTH_TOPIC = "/vertinav/depth"
RGB_TOPIC = "/bebop/image_raw"
CMD_VEL_TOPIC = "/bebop/cmd_vel"
ACTION_TOPIC = "/vertinav/action"
STATUS_TOPIC = "/vertinav/status"
POSE_TOPIC = "/vertinav/pose"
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
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n" + _SEP + _VECTOR3,
    "geometry_msgs/PoseStamped": ("std_msgs/Header header\ngeometry_msgs/Pose pose\n" + _SEP + _HEADER + _SEP
                                  + _POSE + _SEP + _POINT + _SEP + _QUAT),
    "std_msgs/Int32": "int32 data\n",
    "std_msgs/String": "string data\n",
}

_classes: dict = {}
_classes_lock = threading.Lock()


def _require_mcap_ros1():
    try:
        import mcap_ros1  # noqa: F401
    except ImportError as err:
        raise ImportError("flight recordings need mcap-ros1-support: pip install mcap-ros1-support "
                          "(or the 'deploy' extra of vertinav)") from err


def message_class(msg_type: str):
    """The genpy message class for one of :data:`MSG_DEFINITIONS` (generated once per process)."""
    with _classes_lock:
        if msg_type not in _classes:
            if msg_type not in MSG_DEFINITIONS:
                raise KeyError(f"no message definition for {msg_type}; known: {sorted(MSG_DEFINITIONS)}")
            try:
                from genpy import dynamic  # a ROS install's genpy, if there is one
            except ImportError:
                _require_mcap_ros1()
                from mcap_ros1._vendor.genpy import dynamic
            _classes[msg_type] = dynamic.generate_dynamic(msg_type, MSG_DEFINITIONS[msg_type])[msg_type]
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
    with ``allow_truncated=True``.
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
        depth = np.asarray(depth, dtype="<f4")
        if depth.ndim != 2:
            raise ValueError(f"depth must be [H, W], got shape {depth.shape}")
        ns = _ns(stamp)
        self._write(topic, self._image(ns, depth, "32FC1", frame_id), ns)

    def write_rgb(self, stamp: float, rgb: np.ndarray, frame_id: str = "camera", topic: str = RGB_TOPIC):
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be uint8 [H, W, 3], got {rgb.dtype} {rgb.shape}")
        ns = _ns(stamp)
        self._write(topic, self._image(ns, rgb, "rgb8", frame_id), ns)

    def write_twist(self, stamp: float, twist, topic: str = CMD_VEL_TOPIC):
        """A :class:`~vertinav.deploy.envelope.Twist` (or ``(linear_x, linear_y, linear_z, angular_z)``)."""
        lx, ly, lz, az = twist.as_tuple() if hasattr(twist, "as_tuple") else tuple(twist)
        msg = message_class("geometry_msgs/Twist")()
        msg.linear.x, msg.linear.y, msg.linear.z = float(lx), float(ly), float(lz)
        msg.angular.z = float(az)
        self._write(topic, msg, _ns(stamp))

    def write_action(self, stamp: float, action_index: int, status: str = "ok", reason: str = ""):
        ns = _ns(stamp)
        msg = message_class("std_msgs/Int32")()
        msg.data = int(action_index)
        self._write(ACTION_TOPIC, msg, ns)
        smsg = message_class("std_msgs/String")()
        smsg.data = f"{status}:{reason}"
        self._write(STATUS_TOPIC, smsg, ns)

    def write_command(self, cmd, stamp: float | None = None):
        """A runner :class:`~vertinav.deploy.runner.Command`: ``cmd_vel``, action and status."""
        stamp = cmd.stamp if stamp is None else stamp
        self.write_twist(stamp, cmd.twist)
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
    if enc == "32FC1":
        arr = np.frombuffer(data, dtype=">f4" if big else "<f4").reshape(h, step // 4)[:, :w]
        return arr.astype(np.float32)
    if enc == "16UC1":  # millimetres, the usual depth-camera encoding
        arr = np.frombuffer(data, dtype=">u2" if big else "<u2").reshape(h, step // 2)[:, :w]
        return arr.astype(np.float32) / 1000.0
    if enc in ("rgb8", "bgr8"):
        arr = np.frombuffer(data, dtype=np.uint8).reshape(h, step)[:, : w * 3].reshape(h, w, 3)
        return arr[..., ::-1].copy() if enc == "bgr8" else arr.copy()
    raise ValueError(f"{where}: unsupported image encoding {enc!r} (expected 32FC1, 16UC1, rgb8 or bgr8)")


def _empty(result: dict):
    for key, shape, dtype in (("depth", (0, 0, 0), np.float32), ("rgb", (0, 0, 0, 3), np.uint8),
                              ("twist", (0, 4), np.float64), ("action", (0,), np.int64),
                              ("status", (0,), "<U1"), ("pose", (0, 7), np.float64)):
        result[key] = np.zeros(shape, dtype)
        result[key + "_stamps"] = np.zeros(0, np.float64)
        result[key + "_stamps_ns"] = np.zeros(0, np.int64)


def read_flight(path, depth_topic: str = DEPTH_TOPIC, rgb_topic: str = RGB_TOPIC, cmd_topic: str = CMD_VEL_TOPIC,
                allow_truncated: bool = False) -> dict:
    """Read a recording back into numpy arrays.

    Returns a dict with ``depth`` float32 ``[N, H, W]``, ``rgb`` uint8 ``[N', H, W, 3]``,
    ``twist`` float64 ``[M, 4]`` (``linear_x, linear_y, linear_z, angular_z``), ``action``
    int64 ``[K]``, ``status`` str ``[K]``, ``pose`` float64 ``[P, 7]`` (``x, y, z, qx, qy,
    qz, qw``) and ``pose_yaw`` ``[P]``; each with ``<key>_stamps`` (float64 seconds: the
    header stamp for images and poses, the log time otherwise) and ``<key>_stamps_ns``
    (int64 nanoseconds); plus ``metadata`` (the ``vertinav`` record, JSON values decoded)
    and ``truncated`` (bool). Messages are in log-time order.

    Raises ``FileNotFoundError`` for a missing file and ``ValueError`` naming the file
    when it is not an MCAP file, is truncated (unless ``allow_truncated``: then the
    complete chunks are read), is corrupt, or holds none of the flight topics.
    """
    _require_mcap_ros1()
    from mcap.reader import NonSeekingReader, make_reader
    from mcap_ros1.decoder import DecoderFactory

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
        raise ValueError(f"{path} is not an MCAP recording (its first bytes are {head!r}, not the MCAP magic)")
    truncated = size < 2 * len(_MAGIC) or tail != _MAGIC
    if truncated and not allow_truncated:
        raise ValueError(f"{path} is truncated: it has no MCAP footer (the recorder did not close it, e.g. the "
                         f"flight was killed or the copy is incomplete); read_flight(..., allow_truncated=True) "
                         f"recovers the complete chunks")

    series: dict[str, list] = {k: [] for k in ("depth", "rgb", "twist", "action", "status", "pose")}
    stamps: dict[str, list] = {k: [] for k in series}
    metadata: dict = {}
    topics = {depth_topic: "depth", rgb_topic: "rgb", cmd_topic: "twist", ACTION_TOPIC: "action",
              STATUS_TOPIC: "status", POSE_TOPIC: "pose"}
    seen_topics = set()

    def take(channel, ros_msg, message):
        key = topics.get(channel.topic)
        seen_topics.add(channel.topic)
        if key is None:
            return
        where = f"{path} topic {channel.topic}"
        ns = int(message.log_time)
        if key in ("depth", "rgb"):
            value = _decode_image(ros_msg, where)
            ns = int(ros_msg.header.stamp.secs) * 1_000_000_000 + int(ros_msg.header.stamp.nsecs)
            if key == "depth" and value.dtype != np.float32:
                raise ValueError(f"{where}: expected a depth image")
            if key == "rgb" and value.ndim != 3:
                raise ValueError(f"{where}: expected an RGB image, got encoding {ros_msg.encoding!r}")
        elif key == "twist":
            value = (ros_msg.linear.x, ros_msg.linear.y, ros_msg.linear.z, ros_msg.angular.z)
        elif key == "pose":
            p, q = ros_msg.pose.position, ros_msg.pose.orientation
            value = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
            ns = int(ros_msg.header.stamp.secs) * 1_000_000_000 + int(ros_msg.header.stamp.nsecs)
        else:
            value = ros_msg.data
        series[key].append(value)
        stamps[key].append(ns)

    try:
        with open(path, "rb") as f:
            if truncated:
                reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
                it = reader.iter_decoded_messages(topics=list(topics), log_time_order=False)
                try:
                    for _schema, channel, message, ros_msg in it:
                        take(channel, ros_msg, message)
                except ValueError:
                    raise
                except Exception:  # noqa: BLE001 -- the truncation point: keep what was complete
                    pass
            else:
                reader = make_reader(f, decoder_factories=[DecoderFactory()])
                summary = reader.get_summary()
                if summary is not None:
                    seen_topics.update(c.topic for c in summary.channels.values())
                for _schema, channel, message, ros_msg in reader.iter_decoded_messages(topics=list(topics),
                                                                                       log_time_order=True):
                    take(channel, ros_msg, message)
                for record in reader.iter_metadata():
                    if record.name == METADATA_NAME:
                        for k, v in record.metadata.items():
                            try:
                                metadata[k] = json.loads(v)
                            except ValueError:
                                metadata[k] = v
    except ValueError as err:
        if str(path) in str(err):
            raise
        raise ValueError(f"{path} is not a readable flight recording: {err}") from err
    except Exception as err:  # noqa: BLE001 -- mcap raises many kinds (InvalidMagic, EndOfFile, CRC...)
        raise ValueError(f"{path} is corrupt or not a ROS 1 MCAP flight recording: "
                         f"{type(err).__name__}: {err}") from err
    if not any(series.values()) and truncated:
        raise ValueError(f"{path} is truncated and holds no complete chunk of messages ({size} bytes)")
    if not any(series.values()):
        raise ValueError(f"{path} holds none of the flight topics {sorted(topics)}"
                         f" (its topics: {sorted(seen_topics) or 'none'})")

    result: dict = {"path": str(path), "metadata": metadata, "truncated": truncated}
    _empty(result)
    for key, values in series.items():
        if not values:
            continue
        ns = np.asarray(stamps[key], dtype=np.int64)
        if key in ("depth", "rgb"):
            shapes = {v.shape for v in values}
            if len(shapes) > 1:
                raise ValueError(f"{path}: the {key} images change size ({sorted(shapes)})")
            arr = np.stack(values)
        elif key == "status":
            arr = np.asarray(values, dtype=str)
        elif key == "action":
            arr = np.asarray(values, dtype=np.int64)
        else:
            arr = np.asarray(values, dtype=np.float64)
        result[key] = arr
        result[key + "_stamps_ns"] = ns
        result[key + "_stamps"] = ns / 1e9
    q = result["pose"]
    result["pose_yaw"] = np.arctan2(2 * (q[:, 6] * q[:, 5] + q[:, 3] * q[:, 4]),
                                    1 - 2 * (q[:, 4] ** 2 + q[:, 5] ** 2)) if len(q) else np.zeros(0)
    return result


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
    nanoseconds): the depth frame the runner got, the pose, and the command. Returns
    the recorded data as :func:`read_flight` would return it (less ``metadata``).
    """
    from vertinav.deploy.runner import LAND, PolicyRunner
    from vertinav.envs import NavSimulator

    runner = checkpoint_or_runner if isinstance(checkpoint_or_runner, PolicyRunner) else \
        PolicyRunner(checkpoint_or_runner, **runner_kwargs)
    if fly not in ("envelope", "sim"):
        raise ValueError(f"fly must be 'envelope' or 'sim', got {fly!r}")
    ckpt_env = dict(((runner.info.get("config") or {}).get("env") or {}).get("env") or {})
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
                "control_period": runner.control_period}
    out = {k: [] for k in ("depth", "twist", "action", "status", "pose", "ns")}
    with FlightRecorder(path, metadata=metadata) as rec:
        for k in range(int(steps)):
            ns = t0_ns + k * step_ns
            stamp = ns / 1e9
            depth = np.asarray(obs["depth"], dtype=np.float32)
            cmd = runner.step(depth, stamp)
            rec.write_depth(stamp, depth)
            rec.write_pose(stamp, obs["pose"])
            rec.write_command(cmd, stamp)
            out["depth"].append(depth.copy())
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
    _empty(result)
    result.update(depth=np.stack(out["depth"]), twist=np.asarray(out["twist"], np.float64),
                  action=np.asarray(out["action"], np.int64), status=np.asarray(out["status"], dtype=str),
                  pose=np.stack(out["pose"]))
    for key in ("depth", "twist", "action", "status", "pose"):
        result[key + "_stamps_ns"] = ns
        result[key + "_stamps"] = ns / 1e9
    q = result["pose"]
    result["pose_yaw"] = np.arctan2(2 * (q[:, 6] * q[:, 5] + q[:, 3] * q[:, 4]), 1 - 2 * (q[:, 4] ** 2 + q[:, 5] ** 2))
    return result
