"""SITL's real-time factor: simulated seconds per wall second, with and without the node attached.

    MUJOCO_GL=egl python benchmarks/sitl_rtf.py [--seconds 20] [--map map_a] [--no-ros]

In one process (no ROS): the simulated Bebop alone (a hover-and-forward command, 30 Hz depth frames), and with
the node's logic attached (``fly_sitl``: FlightController + PolicyRunner of checkpoints/d3qn_proposed.pt, the
training envelope). Over ROS (a roscore on a free port, ``ros/vertinav_sitl_node.py`` at ``rate 0``, as fast as
it goes): the simulated Bebop alone, then ``ros/sitl.launch`` with the real node. Prints one line per case.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
CKPT = ROOT / "checkpoints" / "d3qn_proposed.pt"
ENVELOPE = ROOT / "ros" / "sitl_training_envelope.yaml"


def in_process(seconds: float, map_name: str):
    import torch

    from vertinav.deploy.envelope import Twist
    from vertinav.deploy.sitl import SimBebop, fly_sitl, launch_parameters, load_envelope
    from vertinav.eval.protocol import policy_flight
    from vertinav.policy import load_q_network

    torch.set_num_threads(1)
    sim = policy_flight(load_q_network(CKPT)[1])["sim"]
    b = SimBebop(map_name, 0, sim=sim, start="air")
    t0 = time.perf_counter()
    frames = 0
    while b.time < seconds:
        b.command(Twist(linear_x=0.1))
        b.step()
        frames += len(b.pop_frames())
    wall = time.perf_counter() - t0
    print(f"in process, sim alone:      {seconds / wall:6.2f} x real time ({seconds:g} s simulated, {frames} frames, "
          f"{wall:.1f} s)", flush=True)
    b = SimBebop(map_name, 0, sim=sim, start="air")
    t0 = time.perf_counter()
    m = fly_sitl(b, CKPT, seconds, envelope=load_envelope(ENVELOPE), launch=launch_parameters(takeoff_settle=1.0))
    wall = time.perf_counter() - t0
    print(f"in process, with the node's logic: {b.time / wall:6.2f} x real time ({b.time:.1f} s simulated, "
          f"TD {m['travel_distance']:.1f} m, {wall:.1f} s)", flush=True)


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def over_ros(seconds: float, map_name: str):
    tmp = Path(tempfile.mkdtemp(prefix="sitl_rtf_"))
    port = _port()
    env = {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_IP": "127.0.0.1",
           "ROS_HOME": str(tmp), "ROS_LOG_DIR": str(tmp / "log"), "ROS_PACKAGE_PATH": str(ROOT / "ros"),
           "OMP_NUM_THREADS": "1"}
    core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, process_group=0)
    try:
        time.sleep(3.0)
        alone = tmp / "alone.json"
        subprocess.run([sys.executable, str(ROOT / "ros" / "vertinav_sitl_node.py"), f"_map:={map_name}",
                        f"_checkpoint:={CKPT}", "_start:=air", "_rate:=0", f"_duration:={seconds}",
                        "_wait_for_node:=false", f"_result:={alone}"], env=env, check=True, timeout=600,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        r = json.loads(alone.read_text())
        print(f"over ROS, sim alone:        {r['real_time_factor']:6.2f} x real time ({seconds:g} s simulated)",
              flush=True)
        attached = tmp / "attached.json"
        subprocess.run(["roslaunch", str(ROOT / "ros" / "sitl.launch"), f"map:={map_name}", f"checkpoint:={CKPT}",
                        f"python:={sys.executable}", "start:=air", "rate:=0", f"duration:={seconds}",
                        "takeoff_settle:=1.0", f"envelope_file:={ENVELOPE}", f"result:={attached}"], env=env,
                       timeout=600, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        r = json.loads(attached.read_text())
        print(f"over ROS, with the node:    {r['real_time_factor']:6.2f} x real time ({seconds:g} s simulated, "
              f"TD {r['metrics']['travel_distance']:.1f} m; at rate 0 the node's wall-clock keep-alive lags)",
              flush=True)
    finally:
        os.killpg(core.pid, signal.SIGINT)
        core.wait(20)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--map", default="map_a")
    ap.add_argument("--no-ros", action="store_true")
    a = ap.parse_args()
    in_process(a.seconds, a.map)
    if not a.no_ros:
        over_ros(a.seconds, a.map)


if __name__ == "__main__":
    main()
