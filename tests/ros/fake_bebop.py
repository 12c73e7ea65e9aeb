"""A fake Parrot Bebop for the ROS tests: a camera publisher and a cmd_vel / takeoff / land subscriber.

    python tests/ros/fake_bebop.py SCENARIO.json OUT.json

SCENARIO.json: ``{"encoding": "32FC1" | "rgb8", "size": [H, W], "sim_clock": bool, "engage": bool,
"sigint_pid": int | null, "phases": [{"kind": K, "duration": s, "jump": s}, ...]}`` with kinds
``good`` (30 Hz frames), ``none`` (nothing), ``undecodable`` (yuv422 messages), ``nan`` (all-NaN
32FC1 frames), ``clock_jump`` (the simulated /clock steps by ``jump`` s) and ``sigint`` (SIGINT to
``sigint_pid``, roslaunch). It waits for the node to subscribe, engages it, plays the phases and
writes OUT.json: every message it received from the node, with its time in seconds since the
engage command (monotonic clock), and the phases' start and end times.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time

import numpy as np
import rospy
from geometry_msgs.msg import Twist
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image
from std_msgs.msg import Empty, Int32, String

FPS = 30.0


def main(scenario_path, out_path):
    sc = json.load(open(scenario_path))
    rospy.init_node("fake_bebop", anonymous=False, disable_signals=True)
    lock = threading.Lock()
    events = []
    t0 = [None]  # monotonic time of the engage command
    offset = [1000.0 - time.monotonic()]  # simulated clock = monotonic + offset

    def now_rel():
        return time.monotonic() - t0[0] if t0[0] is not None else -1.0

    def log(kind, data=None):
        with lock:
            events.append([now_rel(), kind, data])

    subs = [rospy.Subscriber("/bebop/cmd_vel", Twist, lambda m: log("cmd_vel", [m.linear.x, m.linear.y, m.linear.z,
                                                                                m.angular.z]), queue_size=100),
            rospy.Subscriber("/bebop/takeoff", Empty, lambda m: log("takeoff"), queue_size=10),
            rospy.Subscriber("/bebop/land", Empty, lambda m: log("land"), queue_size=10),
            rospy.Subscriber("/vertinav/status", String, lambda m: log("status", m.data), queue_size=100),
            rospy.Subscriber("/vertinav/action", Int32, lambda m: log("action", m.data), queue_size=100)]
    image_pub = rospy.Publisher("/bebop/image_raw", Image, queue_size=2)
    engage_pub = rospy.Publisher("/vertinav/engage", Empty, queue_size=1, latch=True)
    stop = threading.Event()
    if sc.get("sim_clock"):
        clock_pub = rospy.Publisher("/clock", Clock, queue_size=10)

        def clock_loop():
            while not stop.is_set():
                clock_pub.publish(Clock(clock=rospy.Time.from_sec(time.monotonic() + offset[0])))
                time.sleep(0.005)

        threading.Thread(target=clock_loop, daemon=True).start()

    def stamp():
        t = time.monotonic() + offset[0] if sc.get("sim_clock") else time.time()
        return rospy.Time.from_sec(t)

    h, w = sc.get("size", [36, 48])
    rng = np.random.default_rng(0)

    def frame(kind):
        m = Image()
        m.header.stamp = stamp()
        m.header.frame_id = "camera"
        m.height, m.width, m.is_bigendian = h, w, 0
        if kind == "undecodable":
            m.encoding, m.step, m.data = "yuv422", 2 * w, bytes(2 * w * h)
        elif kind == "nan":
            m.encoding, m.step = "32FC1", 4 * w
            m.data = np.full((h, w), np.nan, "<f4").tobytes()
        elif sc["encoding"] == "32FC1":
            m.encoding, m.step = "32FC1", 4 * w
            m.data = rng.uniform(0.5, 5.0, (h, w)).astype("<f4").tobytes()
        else:
            m.encoding, m.step = "rgb8", 3 * w
            m.data = rng.integers(0, 256, (h, w, 3), dtype=np.uint8).tobytes()
        return m

    deadline = time.monotonic() + 120.0  # the node imports torch: give it time on a loaded machine
    # the node subscribed to us, and we to each of its publishers (else its one takeoff message is lost)
    while (image_pub.get_num_connections() < 1 or engage_pub.get_num_connections() < 1
           or any(sub.get_num_connections() < 1 for sub in subs)):
        if time.monotonic() > deadline:
            raise SystemExit("fake_bebop: the node and the fake Bebop never connected: "
                             f"image {image_pub.get_num_connections()}, engage {engage_pub.get_num_connections()}, "
                             f"subscriptions {[sub.get_num_connections() for sub in subs]}")
        time.sleep(0.05)
    time.sleep(0.5)
    t0[0] = time.monotonic()
    if sc.get("engage", True):
        engage_pub.publish(Empty())
    phases = []
    for ph in sc["phases"]:
        start = now_rel()
        kind, duration = ph["kind"], float(ph.get("duration", 0.0))
        if kind == "clock_jump":
            offset[0] += float(ph["jump"])
        elif kind == "sigint":
            os.kill(int(sc["sigint_pid"]), signal.SIGINT)
        end_at = time.monotonic() + duration
        k = 0
        while time.monotonic() < end_at:
            if kind in ("good", "undecodable", "nan"):
                image_pub.publish(frame(kind))
            k += 1
            time.sleep(max(0.0, start + t0[0] + k / FPS - time.monotonic()))
        phases.append({"kind": kind, "start": start, "end": now_rel(), **{k: v for k, v in ph.items()
                                                                           if k not in ("kind",)}})
    stop.set()
    with lock:
        json.dump({"phases": phases, "events": events}, open(out_path, "w"))


if __name__ == "__main__":
    main(*sys.argv[1:3])
