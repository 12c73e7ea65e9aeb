"""Software in the loop on a real roscore: ``ros/sitl.launch`` -- the simulated Bebop and the real node with its
real launch parameters -- flies the committed proposed agent.

Simulated time runs at up to twice real time (``rate 2``); the node times its decisions on it (``timing_clock
ros``). One recorded 60 s flight serves the flight test and the replay test. Each test prints what it measured.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import ROOT, Ros

SITL_LAUNCH = ROOT / "ros" / "sitl.launch"
CKPT = ROOT / "checkpoints" / "d3qn_proposed.pt"
TRAINING_ENVELOPE = ROOT / "ros" / "sitl_training_envelope.yaml"


def sitl(ros, timeout, **args) -> dict:
    """Run sitl.launch to its ``duration``; returns the simulated Bebop's result (metrics, events, samples)."""
    result = ros.tmp / "sitl.json"
    args = {"checkpoint": CKPT, "python": sys.executable, "result": result, **args}
    cmd = ["roslaunch", "--screen", str(SITL_LAUNCH), *(f"{k}:={v}" for k, v in args.items())]
    t0 = time.monotonic()
    launch = ros._spawn("roslaunch", cmd)
    try:
        launch.wait(timeout)
    except subprocess.TimeoutExpired:
        pass
    assert result.exists(), f"no SITL result after {time.monotonic() - t0:.0f} s:\n{ros.log('roslaunch')}"
    out = json.loads(result.read_text())
    out["launch_wall_s"] = time.monotonic() - t0
    return out


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """One 60 s SITL flight of the proposed agent on map A from start 0, recorded: two tests read it."""
    ros = Ros(tmp_path_factory.mktemp("sitl_flight"))
    try:
        record = ros.tmp / "sitl_flight.mcap"
        out = sitl(ros, 300, map="map_a", start_index=0, duration=60.0, rate=2.0, takeoff_settle=1.0,
                   envelope_file=TRAINING_ENVELOPE, record=record)
        out["record"], out["log"] = record, ros.log("roslaunch")
        yield out
    finally:
        ros.close()


def test_the_node_flies_the_proposed_agent_past_a_bar_without_contact(flight):
    m, ctx = flight["metrics"], flight["log"]
    assert not m["contact"] and m["end"] == "", (m, flight["events"], ctx)
    assert m["bars_crossed"] >= 1 and m["net_progress"] > 10.0, (m, ctx)
    print(f"\nmeasured: 60 s simulated in {flight['wall_s']:.1f} s (real-time factor "
          f"{flight['real_time_factor']:.2f}; launch to end {flight['launch_wall_s']:.1f} s): TD "
          f"{m['travel_distance']:.1f} m, net progress {m['net_progress']:.1f} m, {m['bars_crossed']} bars, no contact")


def test_a_sitl_recording_replays_to_the_nodes_own_actions(flight, tmp_path):
    record = flight["record"]
    assert record.exists(), flight["log"]
    rep = subprocess.run([sys.executable, str(ROOT / "recipes" / "replay.py"), f"recording={record}",
                          f"checkpoint={CKPT}",
                          f"out={tmp_path / 'replay'}"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert rep.returncode == 0, rep.stdout + rep.stderr
    last = rep.stdout.strip().splitlines()[-1]
    fields = dict(kv.split("=") for kv in last.split())
    n, agreement = int(fields["replay_commands"]), float(fields["agreement"])
    assert n >= 100 and agreement == 1.0, rep.stdout
    print(f"\nmeasured: {n} replayed commands, agreement {agreement:.2f}")


def test_camera_stops_the_drone_stops_within_a_second_and_lands(ros):
    stop = 6.0
    out = sitl(ros, 200, map="map_a", start_index=0, duration=stop + 5.0, rate=2.0, takeoff_settle=1.0,
               camera_stop_at=stop)
    ctx = ros.log("roslaunch")
    s = np.array([[t, v] for t, v, _, _ in out["samples"]])
    flying = s[(s[:, 0] > stop - 1.0) & (s[:, 0] <= stop)]
    assert flying[:, 1].max() > 0.1, (flying, ctx)  # moving when the camera stops
    after = s[s[:, 0] > stop]
    slow = after[after[:, 1] < 0.1]
    t_slow = slow[0, 0] - stop
    assert np.all(after[after[:, 0] >= slow[0, 0] + 0.3, 1] < 0.1), (after, ctx)  # and stays slow
    assert t_slow <= 1.0, (t_slow, after[:30], ctx)
    land = [t for t, what in out["events"] if what == "land"]
    assert land and land[0] > stop and out["metrics"]["state"] == "landed", (out["events"], ctx)
    assert not out["metrics"]["contact"]
    print(f"\nmeasured: speed < 0.1 m/s {t_slow:.2f} s after the camera stopped, land sent at "
          f"{land[0] - stop:.2f} s, landed (simulated time)")

