#!/usr/bin/env python3
"""A simulated Parrot Bebop 2 on ROS 1: ``vertinav.deploy.sitl.SimBebop`` wired to bebop_autonomy's topics.

Publishes ``/clock`` (simulated time, one message per controller period; run everything else with
``/use_sim_time``), ``/bebop/image_raw`` (32FC1 metric depth, or rgb8 from ``mujoco.Renderer``),
``/bebop/odom`` (nav_msgs/Odometry) and ``/sitl/metrics`` (std_msgs/String, JSON: contact, TD, T, net
progress, bars crossed, state, speed, pose; twice a simulated second and at the end); takes
``/bebop/cmd_vel``, ``/bebop/takeoff``, ``/bebop/land`` and ``/bebop/reset``. Launch it with the node:
``ros/sitl.launch`` (docs/deploy.md, "Software in the loop").

Parameters (private): ~map map_a, ~checkpoint (the policy whose simulator settings -- physics, camera --
the sim takes; "" = the defaults), ~start_index 0, ~start ground|air, ~seed 0, ~rate 1.0 (simulated
seconds per wall second; 0 = as fast as possible), ~duration 0 (simulated s, then it writes the result and
exits; 0 = never), ~camera/rate_hz 30, ~camera/height 0 and ~camera/width 0 (0 = the policy's camera),
~camera/latency 0.0 s, ~camera/drop 0.0, ~camera/stop_at -1 (simulated s; < 0 = never),
~camera/encoding 32FC1|rgb8, ~twist/max_linear 1.0, ~twist/max_angular 1.7453, ~twist/max_vertical 1.0,
~takeoff_height 1.0, ~cmd_vel_timeout 0.2, ~odom_hz 10, ~result "" (JSON written at the end: the metrics,
the events and the speed every 0.05 simulated s), ~wait_for_node true (hold the clock at 0 until a node
subscribes to the camera and publishes cmd_vel).
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the vertinav checkout this file belongs to


def main(argv=None):  # pragma: no cover - needs ROS
    import numpy as np
    import rospy
    from geometry_msgs.msg import Twist as TwistMsg
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Image
    from std_msgs.msg import Empty, String

    from vertinav.deploy.envelope import Twist
    from vertinav.deploy.sitl import CameraConfig, SimBebop, TwistLimits

    rospy.init_node("sitl_bebop", argv=argv, disable_signals=False)
    p = lambda name, default=None: rospy.get_param("~" + name, default)  # noqa: E731
    sim_cfg = None
    if p("checkpoint", ""):
        from vertinav.eval.protocol import policy_flight
        from vertinav.policy import load_q_network

        sim_cfg = policy_flight(load_q_network(p("checkpoint"))[1])["sim"]
    encoding = p("camera/encoding", "32FC1")
    if encoding not in ("32FC1", "rgb8"):
        rospy.logfatal(f"sitl: ~camera/encoding must be 32FC1 or rgb8, got {encoding!r}")
        sys.exit(2)
    stop_at = float(p("camera/stop_at", -1.0))
    h, w = int(p("camera/height", 0)), int(p("camera/width", 0))
    camera = CameraConfig(float(p("camera/rate_hz", 30.0)), h or None, w or None, float(p("camera/latency", 0.0)),
                          float(p("camera/drop", 0.0)), stop_at if stop_at >= 0 else None, rgb=encoding == "rgb8",
                          rgb_size=(h or 240, w or 320))
    bebop = SimBebop(p("map", "map_a"), int(p("start_index", 0)), sim=sim_cfg, camera=camera,
                     limits=TwistLimits(float(p("twist/max_linear", 1.0)), float(p("twist/max_angular", 1.7453)),
                                        float(p("twist/max_vertical", 1.0))),
                     takeoff_height=float(p("takeoff_height", 1.0)), start=p("start", "ground"),
                     seed=int(p("seed", 0)), cmd_vel_timeout=float(p("cmd_vel_timeout", 0.2)),
                     odom_hz=float(p("odom_hz", 10.0)))
    rate, duration, result = float(p("rate", 1.0)), float(p("duration", 0.0)), p("result", "")
    lock = threading.Lock()

    clock_pub = rospy.Publisher("/clock", Clock, queue_size=10)
    image_pub = rospy.Publisher("/bebop/image_raw", Image, queue_size=2)
    odom_pub = rospy.Publisher("/bebop/odom", Odometry, queue_size=10)
    metrics_pub = rospy.Publisher("/sitl/metrics", String, queue_size=10, latch=True)

    def locked(fn):
        def cb(msg):
            with lock:
                fn(msg)
        return cb

    cmd_sub = rospy.Subscriber("/bebop/cmd_vel", TwistMsg, locked(lambda m: bebop.command(
        Twist(m.linear.x, m.linear.y, m.linear.z, m.angular.z))), queue_size=10)
    rospy.Subscriber("/bebop/takeoff", Empty, locked(lambda m: bebop.takeoff()), queue_size=10)
    rospy.Subscriber("/bebop/land", Empty, locked(lambda m: bebop.land()), queue_size=10)
    rospy.Subscriber("/bebop/reset", Empty, locked(lambda m: bebop.emergency()), queue_size=10)

    def stamp(t):
        return rospy.Time.from_sec(max(t, 1e-6))  # Time 0 means "no time yet" to a use_sim_time node

    def image_msg(frame):
        m = Image()
        m.header.stamp, m.header.frame_id = stamp(frame.stamp), "camera_optical"
        if encoding == "rgb8":
            arr = np.ascontiguousarray(frame.rgb, dtype=np.uint8)
            m.encoding, m.step = "rgb8", 3 * arr.shape[1]
        else:
            arr = np.ascontiguousarray(frame.depth, dtype="<f4")
            m.encoding, m.step = "32FC1", 4 * arr.shape[1]
        m.height, m.width, m.is_bigendian, m.data = arr.shape[0], arr.shape[1], 0, arr.tobytes()
        return m

    def odom_msg(o):
        m = Odometry()
        m.header.stamp, m.header.frame_id, m.child_frame_id = stamp(o.stamp), "odom", "base_link"
        pp, q = m.pose.pose.position, m.pose.pose.orientation
        pp.x, pp.y, pp.z = o.position
        q.x, q.y, q.z, q.w = o.orientation
        m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z = o.linear
        m.twist.twist.angular.x, m.twist.twist.angular.y, m.twist.twist.angular.z = o.angular
        return m

    clock_pub.publish(Clock(clock=stamp(0.0)))
    if p("wait_for_node", True):
        deadline = time.monotonic() + 180.0
        while not rospy.is_shutdown() and (image_pub.get_num_connections() < 1 or cmd_sub.get_num_connections() < 1):
            if time.monotonic() > deadline:
                rospy.logfatal("sitl: no node subscribed to /bebop/image_raw and published /bebop/cmd_vel in 180 s")
                sys.exit(3)
            clock_pub.publish(Clock(clock=stamp(0.0)))
            time.sleep(0.05)
    rospy.loginfo(f"sitl: flying {bebop.map_name} start {bebop.start_index} at rate {rate:g}; start pose "
                  f"{[round(v, 3) for v in bebop.start_pose]}")
    samples, events_seen = [], 0
    sample_every = max(1, int(round(0.05 / bebop.dt)))
    metrics_every = max(1, int(round(0.5 / bebop.dt)))
    wall0, k = time.monotonic(), 0
    while not rospy.is_shutdown() and (duration <= 0 or bebop.time < duration - 1e-9):
        with lock:
            bebop.step()
            frames, odom, now = bebop.pop_frames(), bebop.pop_odom(), bebop.time
            if k % sample_every == 0:
                samples.append([round(now, 4), bebop.speed(), float(bebop.data.qpos[2]), bebop.state])
            new_events = bebop.events[events_seen:]
            events_seen = len(bebop.events)
            metrics = bebop.metrics() if k % metrics_every == 0 or new_events else None
        k += 1
        clock_pub.publish(Clock(clock=stamp(now)))
        for f in frames:
            image_pub.publish(image_msg(f))
        if odom is not None:
            odom_pub.publish(odom_msg(odom))
        for t, what in new_events:
            rospy.loginfo(f"sitl: {what} at {t:.2f} s")
        if metrics is not None:
            metrics_pub.publish(String(json.dumps(metrics)))
        if rate > 0:
            time.sleep(max(0.0, wall0 + now / rate - time.monotonic()))
    wall = time.monotonic() - wall0
    with lock:
        metrics = bebop.metrics()
        out = {"metrics": metrics, "events": bebop.events, "samples": samples, "wall_s": wall,
               "real_time_factor": bebop.time / wall if wall > 0 else math.inf, "start_pose": bebop.start_pose,
               "camera_stop_at": camera.stop_at}
    metrics_pub.publish(String(json.dumps(metrics)))
    rospy.loginfo(f"sitl: end {json.dumps(metrics)}; {bebop.time:.1f} simulated s in {wall:.1f} s "
                  f"(real-time factor {out['real_time_factor']:.2f})")
    if result:
        Path(result).write_text(json.dumps(out))
    rospy.signal_shutdown("duration reached")


if __name__ == "__main__":
    main()
