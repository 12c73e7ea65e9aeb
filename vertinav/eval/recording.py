"""Simulated flights to and from MCAP, with schemas Foxglove shows out of the box.

Topics (JSON encoding, ``jsonschema`` schemas):

| topic | schema | content |
|---|---|---|
| ``/drone/depth`` | ``foxglove.RawImage`` | z-depth frame, ``32FC1`` metres |
| ``/drone/pose`` | ``foxglove.PoseInFrame`` | position and yaw quaternion in ``world`` |
| ``/drone/action`` | ``vertinav.Action`` | action index and name |
| ``/drone/command`` | ``vertinav.VelocityCommand`` | commanded v_x, omega, v_z |
| ``/drone/reward`` | ``vertinav.Reward`` | reward and each reward term |
| ``/drone/lidar`` | ``vertinav.Lidar`` | d1, min_x2, min_x3, up, down (``null`` = nothing hit) |

:func:`read_recording` loads a file back into tensors. Real flights on the
Bebop are recorded as ROS 1 messages instead (``vertinav.deploy.recording``).
"""

from __future__ import annotations

import base64
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import Writer

TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
SCHEMAS = {
    "foxglove.RawImage": {"type": "object", "properties": {
        "timestamp": TIME, "frame_id": {"type": "string"}, "width": {"type": "integer"},
        "height": {"type": "integer"}, "encoding": {"type": "string"}, "step": {"type": "integer"},
        "data": {"type": "string", "contentEncoding": "base64"}}},
    "foxglove.PoseInFrame": {"type": "object", "properties": {
        "timestamp": TIME, "frame_id": {"type": "string"},
        "pose": {"type": "object", "properties": {"position": VEC3, "orientation": QUAT}}}},
    "vertinav.Action": {"type": "object", "properties": {"index": {"type": "integer"}, "name": {"type": "string"}}},
    "vertinav.VelocityCommand": {"type": "object", "properties": {k: {"type": "number"} for k in ("vx", "wz", "vz")}},
    "vertinav.Reward": {"type": "object", "properties": {"reward": {"type": "number"},
                                                          "terms": {"type": "object"}}},
    "vertinav.Lidar": {"type": "object", "properties": {k: {"type": ["number", "null"]}
                                                         for k in ("d1", "min_x2", "min_x3", "up", "down")}},
}
TOPICS = {"/drone/depth": "foxglove.RawImage", "/drone/pose": "foxglove.PoseInFrame",
          "/drone/action": "vertinav.Action", "/drone/command": "vertinav.VelocityCommand",
          "/drone/reward": "vertinav.Reward", "/drone/lidar": "vertinav.Lidar"}
LIDAR_KEYS = ("d1", "min_x2", "min_x3", "up", "down")


class RecordingError(ValueError):
    """A recording is truncated, corrupt, or not a vertinav flight recording."""


@dataclass
class FlightRecording:
    """One flight, step by step (N steps): what :func:`read_recording` returns."""

    time: torch.Tensor  # [N] s of simulated flight
    depth: torch.Tensor  # [N, H, W] float32 metres
    pose: torch.Tensor  # [N, 4] x, y, z, yaw
    action: torch.Tensor  # [N] int64
    action_names: list[str]
    command: torch.Tensor  # [N, 3] vx, wz, vz
    reward: torch.Tensor  # [N]
    terms: dict[str, torch.Tensor] = field(default_factory=dict)  # each [N]
    lidar: torch.Tensor | None = None  # [N, 5], inf where nothing was hit
    metadata: dict[str, str] = field(default_factory=dict)


def _stamp(t: float) -> dict:
    sec = int(math.floor(t))
    return {"sec": sec, "nsec": int(round((t - sec) * 1e9))}


def write_recording(path: str | Path, rec: FlightRecording):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="vertinav")
        schema_ids = {name: w.register_schema(name, "jsonschema", json.dumps(s).encode())
                      for name, s in SCHEMAS.items()}
        ch = {topic: w.register_channel(topic, "json", schema_ids[schema]) for topic, schema in TOPICS.items()}
        w.add_metadata("vertinav", {**rec.metadata, "action_names": json.dumps(rec.action_names)})
        n = len(rec.time)
        for i in range(n):
            t = float(rec.time[i])
            ns = int(round(t * 1e9))
            st = _stamp(t)
            depth = rec.depth[i].numpy().astype(np.float32)
            x, y, z, yaw = (float(v) for v in rec.pose[i])
            msgs = {
                "/drone/depth": {"timestamp": st, "frame_id": "camera", "width": depth.shape[1],
                                 "height": depth.shape[0], "encoding": "32FC1", "step": depth.shape[1] * 4,
                                 "data": base64.b64encode(depth.tobytes()).decode()},
                "/drone/pose": {"timestamp": st, "frame_id": "world", "pose": {
                    "position": {"x": x, "y": y, "z": z},
                    "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}},
                    "yaw": yaw},
                "/drone/action": {"index": int(rec.action[i]), "name": rec.action_names[int(rec.action[i])]},
                "/drone/command": dict(zip(("vx", "wz", "vz"), (float(v) for v in rec.command[i]))),
                "/drone/reward": {"reward": float(rec.reward[i]),
                                  "terms": {k: float(v[i]) for k, v in rec.terms.items()}},
            }
            if rec.lidar is not None:
                msgs["/drone/lidar"] = {k: (float(v) if math.isfinite(float(v)) else None)
                                        for k, v in zip(LIDAR_KEYS, rec.lidar[i])}
            for topic, msg in msgs.items():
                w.add_message(ch[topic], log_time=ns, data=json.dumps(msg).encode(), publish_time=ns, sequence=i)
        w.finish()


def read_recording(path: str | Path) -> FlightRecording:
    """Load a recording written by :func:`write_recording` back into tensors."""
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"recording {path} does not exist")
    rows: dict[str, list] = {t: [] for t in TOPICS}
    meta: dict[str, str] = {}
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            for record in reader.iter_metadata():
                if record.name == "vertinav":
                    meta = dict(record.metadata)
            f.seek(0)
            reader = make_reader(f)
            for schema, channel, message in reader.iter_messages(log_time_order=True):
                if channel.topic in rows:
                    rows[channel.topic].append((message.log_time, json.loads(message.data)))
    except (McapError, json.JSONDecodeError, UnicodeDecodeError, ValueError, EOFError, OSError) as err:
        raise RecordingError(f"{path} is truncated, corrupt or not an MCAP file: {type(err).__name__}: {err}") from err
    if not meta or not rows["/drone/pose"]:
        raise RecordingError(f"{path} is an MCAP file but not a vertinav flight recording (no vertinav metadata/pose)")
    names = json.loads(meta.pop("action_names"))
    depth = [np.frombuffer(base64.b64decode(m["data"]), np.float32).reshape(m["height"], m["width"])
             for _, m in rows["/drone/depth"]]
    poses = [[m["pose"]["position"][k] for k in "xyz"] + [m["yaw"]] for _, m in rows["/drone/pose"]]
    terms_rows = [m["terms"] for _, m in rows["/drone/reward"]]
    lidar = None
    if rows["/drone/lidar"]:
        lidar = torch.tensor([[math.inf if m[k] is None else m[k] for k in LIDAR_KEYS] for _, m in rows["/drone/lidar"]],
                             dtype=torch.float32)
    return FlightRecording(
        time=torch.tensor([t / 1e9 for t, _ in rows["/drone/pose"]], dtype=torch.float64),
        depth=torch.from_numpy(np.stack(depth)),
        pose=torch.tensor(poses, dtype=torch.float32),
        action=torch.tensor([m["index"] for _, m in rows["/drone/action"]], dtype=torch.int64),
        action_names=names,
        command=torch.tensor([[m["vx"], m["wz"], m["vz"]] for _, m in rows["/drone/command"]], dtype=torch.float32),
        reward=torch.tensor([m["reward"] for _, m in rows["/drone/reward"]], dtype=torch.float32),
        terms={k: torch.tensor([r[k] for r in terms_rows], dtype=torch.float32) for k in (terms_rows[0] if terms_rows else {})},
        lidar=lidar,
        metadata=meta,
    )
