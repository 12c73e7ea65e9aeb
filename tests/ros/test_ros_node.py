"""The ROS 1 node flown against a real roscore: the launch file (driver off), the node, a fake Bebop.

Times are seconds since the fake Bebop sent /vertinav/engage; the launch file's takeoff settle is set
to 1 s. Bounds are loose: the machine has 2 shared cores. Each test prints what it measured.
"""

from __future__ import annotations

import re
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


def test_camera_stops_hover_then_land(ros, node_files):
    ros.launch(checkpoint=node_files["checkpoint"], frames_are_depth="true")
    f = ros.fly([{"kind": "good", "duration": SETTLE + 2.5}, {"kind": "none", "duration": 4.5}])
    ctx = f.context()
    stop = f.phase(1)["start"]
    assert f.statuses(stop - 1.0, stop).count("ok:") >= 3, ctx  # flying when the camera stops
    hover = f.first("status", stop, pred=lambda s: s.startswith("hover:stale"))
    zero = f.first("cmd_vel", stop, pred=_zero)
    land = f.first("land", stop)
    assert hover is not None and zero is not None and land is not None, ctx
    # the last flown frame is up to one control period (0.2 s) older than the stop
    assert hover - stop <= 0.5 + 0.25 and zero - stop <= 0.5 + 0.25, ctx
    assert 2.5 - 0.4 <= land - stop <= 2.5 + 0.6, ctx  # 5 periods of 0.5 s without a frame
    assert not f.times("land", ) or min(f.times("land")) >= stop, ctx
    print(f"\nmeasured: hover {hover - stop:.3f} s, zero cmd_vel {zero - stop:.3f} s, land {land - stop:.3f} s "
          f"after the camera stopped")


def test_bursts_of_bad_frames_hover_and_only_sustained_ones_land(ros, node_files):
    ros.launch(checkpoint=node_files["checkpoint"], frames_are_depth="true")
    f = ros.fly([{"kind": "good", "duration": SETTLE + 2.0},
                 {"kind": "undecodable", "duration": 0.5}, {"kind": "good", "duration": 2.0},
                 {"kind": "nan", "duration": 0.5}, {"kind": "good", "duration": 2.0},
                 {"kind": "undecodable", "duration": 3.0}, {"kind": "none", "duration": 0.5}])
    ctx = f.context()
    sustained = f.phase(5)["start"]
    land = f.first("land", 0.0)
    assert land is not None and land >= sustained, ctx  # the 0.5 s bursts do not land
    for i, reason in ((1, "hover:malformed_frame"), (3, "hover:malformed_frame")):
        ph = f.phase(i)
        assert reason in f.statuses(ph["start"], ph["end"] + 0.1), (i, ctx)
        assert any(_zero(d) for _, d in f.data("cmd_vel", ph["start"], ph["end"] + 0.1)), (i, ctx)
        assert "ok:" in f.statuses(ph["end"] + 0.2, ph["end"] + 1.0), (i, ctx)  # flies on after the burst
    # sustained: the 5th fault, one per control period: 0.8 s at 5 Hz
    assert 0.8 - 0.3 <= land - sustained <= 0.8 + 0.6, ctx
    print(f"\nmeasured: land {land - sustained:.3f} s after bad frames began (0.5 s bursts: no land)")


def test_clock_steps_backwards_and_forwards_change_no_decision(ros, node_files):
    """ROS time (use_sim_time) steps -10 s, then +20 s: the node flies on as if nothing happened, and logs it."""
    ros.launch(checkpoint=node_files["checkpoint"], frames_are_depth="true", use_sim_time="true")
    f = ros.fly([{"kind": "good", "duration": SETTLE + 2.0}, {"kind": "clock_jump", "jump": -10.0},
                 {"kind": "good", "duration": 2.5}, {"kind": "clock_jump", "jump": 20.0},
                 {"kind": "good", "duration": 2.5}], sim_clock=True)
    ctx = f.context()
    assert f.first("land", 0.0) is None, ctx
    assert not [s for s in f.statuses() if s.startswith("hover:clock")], ctx
    for i in (1, 3):
        tj = f.phase(i)["start"]
        assert "ok:" in f.statuses(tj - 0.6, tj), (i, ctx)
        assert f.statuses(tj, tj + 1.5).count("ok:") >= 5, (i, ctx)  # 5 Hz decisions straight through
        around = [t for t, _ in f.data("cmd_vel", tj - 0.5, tj + 1.5)]
        gap = max(b - a for a, b in zip(around, around[1:]))
        assert gap <= 0.25, (i, gap, ctx)  # the keep-alive never stalls
        assert not [d for _, d in f.data("cmd_vel", tj, tj + 1.5) if _zero(d)], (i, ctx)  # and never hovers
        print(f"\nmeasured: clock step {f.phase(i)['jump']:+.0f} s: longest cmd_vel gap {gap:.3f} s, "
              f"{f.statuses(tj, tj + 1.5).count('ok:') / 1.5:.2f} decisions/s after it")
    log = (ros.tmp / "roslaunch.log").read_text()
    logged = [float(s) for s in re.findall(r"the ROS clock stepped ([-+][0-9.]+) s", log)]
    assert len(logged) == 2 and abs(logged[0] + 10.0) < 0.1 and abs(logged[1] - 20.0) < 0.1, (logged, ctx)


def test_no_frames_after_takeoff_lands_after_the_timeout(ros, node_files):
    ros.launch(checkpoint=node_files["checkpoint"], frames_are_depth="true")
    f = ros.fly([{"kind": "none", "duration": SETTLE + 4.5}])
    ctx = f.context()
    land = f.first("land", 0.0)
    assert f.times("takeoff") and land is not None, ctx
    assert SETTLE + 2.5 - 0.3 <= land <= SETTLE + 2.5 + 0.6, ctx  # the watchdog starts when the settle ends
    assert all(_zero(d) for _, d in f.data("cmd_vel")), ctx
    print(f"\nmeasured: land {land:.3f} s after takeoff (settle {SETTLE} s + 2.5 s)")


def test_leftover_parameters_are_cleared_and_rgb_frames_fly(ros, node_files):
    if "depth_model" not in node_files:
        pytest.skip("onnx is not installed (the deploy extra): no depth model for the RGB path")
    # a previous run's parameters, still on the roscore
    ros.set_param("/vertinav_bebop/frames_are_depth", True)
    ros.set_param("/vertinav_bebop/max_faults", 1)
    ros.set_param("/vertinav_bebop/envelope/max_vx", 5.0)
    ros.launch(checkpoint=node_files["checkpoint"], depth_model=node_files["depth_model"],
               depth_input_size="[32, 40]", depth_scale="1.0")
    f = ros.fly([{"kind": "good", "duration": SETTLE + 3.0}], encoding="rgb8", size=[120, 160])
    ctx = f.context()
    assert ros.get_param("/vertinav_bebop/frames_are_depth") is False, ctx
    assert ros.get_param("/vertinav_bebop/max_faults") == 5, ctx
    assert f.first("land", 0.0) is None, ctx
    assert f.statuses(SETTLE + 0.5, SETTLE + 3.0).count("ok:") >= 6, ctx  # RGB -> depth model -> policy
    assert all(_inside_envelope(d) for _, d in f.data("cmd_vel")), ctx
