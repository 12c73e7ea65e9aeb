"""The ROS 1 node flown against a real roscore: the launch file (driver off), the node, a fake Bebop.

Times are seconds since the fake Bebop sent /vertinav/engage; the launch file's takeoff settle is set
to 1 s. Bounds are loose: the machine has 2 shared cores. Each test prints what it measured.
"""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

SETTLE = 1.0
ENVELOPE = {"linear_x": (0.0, 0.2), "linear_z": (-0.2, 0.2), "angular_z": (-0.3 / 1.7453, 0.3 / 1.7453)}


def _inside_envelope(twist) -> bool:
    lx, ly, lz, az = twist
    return (ENVELOPE["linear_x"][0] - 1e-6 <= lx <= ENVELOPE["linear_x"][1] + 1e-6 and ly == 0.0
            and abs(lz) <= 0.2 + 1e-6 and abs(az) <= ENVELOPE["angular_z"][1] + 1e-4)


def _zero(twist) -> bool:
    return all(v == 0.0 for v in twist)


def test_normal_flight_rate_envelope_decisions_sigint_and_recording(ros, node_files, tmp_path):
    record = tmp_path / "flight.mcap"
    ros.launch(checkpoint=node_files["checkpoint"], frames_are_depth="true", record=record)
    f = ros.fly([{"kind": "good", "duration": SETTLE + 4.0}, {"kind": "sigint"}, {"kind": "none", "duration": 2.0}],
                sigint_pid=None)
    ctx = f.context()
    assert f.times("takeoff") and f.times("takeoff")[0] < 0.5, ctx
    t0, t1 = SETTLE + 0.5, SETTLE + 3.5  # well inside the flight
    cmds = f.data("cmd_vel", t0, t1)
    rate = len(cmds) / (t1 - t0)
    decisions = sum(1 for s in f.statuses(t0, t1) if s == "ok:") / (t1 - t0)
    assert 15.0 <= rate <= 40.0, ctx  # 20 Hz keep-alive + 5 Hz decisions
    assert 3.5 <= decisions <= 6.5, ctx  # the 30 Hz camera thinned to the 5 Hz training rate
    assert all(_inside_envelope(d) for _, d in f.data("cmd_vel")), ctx
    assert any(not _zero(d) for _, d in cmds), ctx  # the policy flies
    assert not [t for t in f.times("land") if t < f.phase(1)["start"]], ctx  # no land before the signal
    sigint = f.phase(1)["start"]
    land = f.first("land", sigint)
    assert land is not None and land - sigint < 1.5, ctx
    assert ros.roslaunch.wait(20) is not None
    print(f"\nmeasured: cmd_vel {rate:.1f} Hz, decisions {decisions:.2f} Hz, land {land - sigint:.3f} s after SIGINT")

    # the node's recording: our reader (CRC-checked), Foxglove's MCAP reader, a ROS bag for rosbag
    from mcap.reader import make_reader

    from vertinav.deploy.recording import message_class, read_flight, write_bag

    got = read_flight(record)
    assert len(got["depth"]) >= 10 and got["depth"].shape[1:] == (36, 48) and not got["truncated"]
    assert "ok:" in set(got["status"].tolist()) and "hover:clock_jump" not in set(got["status"].tolist())
    with open(record, "rb") as fh:
        summary = make_reader(fh, validate_crcs=True).get_summary()
    schemas = {s.name for s in summary.schemas.values()}
    assert {s.encoding for s in summary.schemas.values()} == {"ros1msg"} and "sensor_msgs/Image" in schemas
    import importlib

    for name in schemas:  # the recording's definitions are ROS's own (same MD5 sums)
        pkg, msg = name.split("/")
        assert message_class(name)._md5sum == getattr(importlib.import_module(f"{pkg}.msg"), msg)._md5sum, name
    bag = write_bag(record, tmp_path / "flight.bag")
    info = subprocess.run(["rosbag", "info", str(bag)], capture_output=True, text=True, env=ros.env, timeout=60)
    assert info.returncode == 0, info.stderr
    assert "/vertinav/depth" in info.stdout and "sensor_msgs/Image" in info.stdout, info.stdout
    import rosbag

    with rosbag.Bag(str(bag)) as b:
        n_depth = b.get_message_count("/vertinav/depth")
        depth = next(m for _, m, _ in b.read_messages(topics=["/vertinav/depth"]))
    assert n_depth == len(got["depth"])
    np.testing.assert_array_equal(np.frombuffer(depth.data, "<f4").reshape(36, 48), got["depth"][0])
