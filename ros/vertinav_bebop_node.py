#!/usr/bin/env python3
"""ROS 1 (Noetic) node: fly a vertinav D3QN policy on a Parrot Bebop 2 through bebop_autonomy.

    /bebop/image_raw (sensor_msgs/Image, rgb8) -> depth estimator (ONNX) -> PolicyRunner
        -> /bebop/cmd_vel (geometry_msgs/Twist), /bebop/takeoff, /bebop/land (std_msgs/Empty)

The flight logic is ``vertinav.deploy.controller.FlightController`` (plain Python,
tested without ROS); this file only wires rospy to it. rospy is imported inside
``main()``, so the helpers below import without ROS. Run-book: docs/deploy.md.

Operator topics (std_msgs/Empty): ``/vertinav/engage`` (take off, settle, fly the
policy), ``/vertinav/disengage`` (hover, stop sending cmd_vel), ``/vertinav/land``.
A land or emergency (``/bebop/land``, ``/bebop/reset``) published by anyone also
stops the node. Monitoring: ``/vertinav/action`` (std_msgs/Int32),
``/vertinav/status`` (std_msgs/String, ``status:reason``).

Parameters (private; the launch file sets every one and clears the node's namespace first):
  ~checkpoint           recipe checkpoint (required)
  ~depth_model          ONNX depth model (required unless ~frames_are_depth)
  ~depth/input_size     [256, 256]   ~depth/output  relative_inverse | metric
  ~depth/scale, ~depth/shift  metric conversion (docs/deploy.md calibration)
  ~depth/min_depth 0.1, ~depth/max_depth 6.0, ~depth/threads 2
  ~frames_are_depth     false: the image topic already carries metric depth (32FC1)
  ~envelope/*           SafetyEnvelope fields (max_vx, max_wz, max_vz, forward_only, *_levels)
  ~twist/max_linear 1.0 (m/s at full tilt), ~twist/max_angular 1.7453 (rad/s), ~twist/max_vertical 1.0 (m/s)
  ~frame_timeout 0.5, ~max_faults 5, ~inference_timeout 0.25,
  ~clock_jump_tolerance 0.25 (s; a larger step of ROS time against the monotonic clock is logged),
  ~watchdog_hz 20, ~takeoff_settle 5.0, ~auto_engage false
  ~timing_clock monotonic: the clock of every flight decision; "ros" times them on ROS time instead, for a
                        simulator publishing /clock (software in the loop, ros/sitl.launch; needs /use_sim_time)
  ~record               MCAP path ("" = no recording); ~record_rgb false
  ~image_topic /bebop/image_raw, ~cmd_vel_topic /bebop/cmd_vel, ~takeoff_topic /bebop/takeoff,
  ~land_topic /bebop/land, ~reset_topic /bebop/reset, ~odom_topic /bebop/odom ("" = none)
"""

from __future__ import annotations

import math
import sys
import threading
import time

import numpy as np


def image_msg_to_array(msg) -> np.ndarray:
    """sensor_msgs/Image -> numpy without cv_bridge: RGB uint8 [H, W, 3] or float32 [H, W] (32FC1 / 16UC1 mm).

    Raises ``ValueError`` for an unsupported encoding or a message whose data does not fit its header.
    """
    h, w, step, enc = int(msg.height), int(msg.width), int(msg.step), msg.encoding
    data = msg.data if isinstance(msg.data, (bytes, bytearray)) else bytes(msg.data)
    big = bool(msg.is_bigendian)
    try:
        if enc in ("rgb8", "bgr8", "rgba8", "bgra8"):
            c = 4 if enc.endswith("a8") else 3
            arr = np.frombuffer(data, np.uint8).reshape(h, step)[:, : w * c].reshape(h, w, c)[..., :3]
            return np.ascontiguousarray(arr[..., ::-1] if enc.startswith("bgr") else arr)
        if enc == "32FC1":
            return np.frombuffer(data, ">f4" if big else "<f4").reshape(h, step // 4)[:, :w].astype(np.float32)
        if enc == "16UC1":
            return np.frombuffer(data, ">u2" if big else "<u2").reshape(h, step // 2)[:, :w].astype(
                np.float32) / 1000.0
    except ValueError as err:
        raise ValueError(f"a {h} x {w} {enc} image with step {step} does not fit its {len(data)} bytes") from err
    raise ValueError(f"unsupported image encoding {enc!r} (rgb8, bgr8, rgba8, bgra8, 32FC1, 16UC1)")


def odom_to_pose(msg) -> tuple[float, ...]:
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return (p.x, p.y, p.z, q.x, q.y, q.z, q.w)


def main(argv=None):  # pragma: no cover - needs ROS
    import rospy
    from geometry_msgs.msg import Twist as TwistMsg
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Image
    from std_msgs.msg import Empty, Int32, String

    from vertinav.deploy.controller import FlightController
    from vertinav.deploy.runner import PolicyRunner

    rospy.init_node("vertinav_bebop", argv=argv)
    p = lambda name, default=None: rospy.get_param("~" + name, default)  # noqa: E731
    checkpoint = p("checkpoint")
    if not checkpoint:
        rospy.logfatal("vertinav: ~checkpoint is required")
        sys.exit(2)
    twist_scale = {"max_linear": float(p("twist/max_linear", 1.0)),
                   "max_angular": float(p("twist/max_angular", math.radians(100.0))),
                   "max_vertical": float(p("twist/max_vertical", 1.0))}
    runner = PolicyRunner(checkpoint, envelope=p("envelope", {}) or None, frame_timeout=float(p("frame_timeout", 0.5)),
                          max_faults=int(p("max_faults", 5)), twist_scale=twist_scale,
                          inference_timeout=float(p("inference_timeout", 0.25)))
    estimator = None
    if not p("frames_are_depth", False):
        from vertinav.deploy.depth_estimation import OnnxDepthEstimator

        model = p("depth_model")
        if not model:
            rospy.logfatal("vertinav: ~depth_model is required (or set ~frames_are_depth)")
            sys.exit(2)
        estimator = OnnxDepthEstimator(model, input_size=tuple(p("depth/input_size", [256, 256])),
                                       output=p("depth/output", "relative_inverse"),
                                       scale=float(p("depth/scale", 1.0)), shift=float(p("depth/shift", 0.0)),
                                       min_depth=float(p("depth/min_depth", 0.1)),
                                       max_depth=float(p("depth/max_depth", 6.0)),
                                       output_size=runner.input_shape, threads=int(p("depth/threads", 2)))
    recorder = None
    if p("record", ""):
        from vertinav.deploy.recording import FlightRecorder

        recorder = FlightRecorder(p("record"), metadata={
            "source": "vertinav_bebop_node", "checkpoint": str(checkpoint), "envelope": runner.envelope.as_dict(),
            "twist_scale": twist_scale, "frame_timeout": runner.frame_timeout,
            "control_period": runner.control_period, "depth_model": str(p("depth_model", ""))})

    cmd_pub = rospy.Publisher(p("cmd_vel_topic", "/bebop/cmd_vel"), TwistMsg, queue_size=1)
    takeoff_pub = rospy.Publisher(p("takeoff_topic", "/bebop/takeoff"), Empty, queue_size=1, latch=False)
    land_pub = rospy.Publisher(p("land_topic", "/bebop/land"), Empty, queue_size=1, latch=False)
    action_pub = rospy.Publisher("/vertinav/action", Int32, queue_size=10)
    status_pub = rospy.Publisher("/vertinav/status", String, queue_size=10)

    def publish_twist(t):
        m = TwistMsg()
        m.linear.x, m.linear.y, m.linear.z, m.angular.z = t.linear_x, t.linear_y, t.linear_z, t.angular_z
        cmd_pub.publish(m)

    timing = p("timing_clock", "monotonic")
    if timing not in ("monotonic", "ros") or (timing == "ros" and not rospy.get_param("/use_sim_time", False)):
        rospy.logfatal(f"vertinav: ~timing_clock {timing!r}: 'monotonic', or 'ros' with /use_sim_time true "
                       "(a simulator's /clock)")
        sys.exit(2)
    ctl = FlightController(runner, publish_twist, lambda: takeoff_pub.publish(Empty()),
                           lambda: land_pub.publish(Empty()), estimator=estimator, recorder=recorder,
                           record_rgb=bool(p("record_rgb", False)), takeoff_settle=float(p("takeoff_settle", 5.0)),
                           log=rospy.logwarn, clock_jump_tolerance=float(p("clock_jump_tolerance", 0.25)),
                           **({"monotonic": rospy.get_time, "stamps_from_clock": True} if timing == "ros" else {}))

    def report(cmd):
        if cmd is not None:
            action_pub.publish(Int32(cmd.action_index))
            status_pub.publish(String(f"{cmd.status}:{cmd.reason}"))

    def on_image(msg):
        now = rospy.get_time()
        sent = msg.header.stamp.to_sec()
        if sent > 0 and now - sent > runner.frame_timeout:  # a frame that waited in a queue is not "now"
            rospy.logwarn_throttle(2.0, f"vertinav: dropping a frame {now - sent:.2f} s old")
            return
        try:
            image = image_msg_to_array(msg)
        except Exception as err:  # noqa: BLE001 -- an undecodable message is a (thinned) fault
            report(ctl.on_fault(now, "malformed_frame", str(err)))
            return
        report(ctl.on_frame(image, now))

    def on_external_stop(_msg, what):
        ctl.stopped_externally(what)

    rospy.Subscriber(p("image_topic", "/bebop/image_raw"), Image, on_image, queue_size=1, buff_size=2 ** 24)
    rospy.Subscriber("/vertinav/engage", Empty, lambda _m: ctl.engage(rospy.get_time()), queue_size=1)
    rospy.Subscriber("/vertinav/disengage", Empty, lambda _m: ctl.disengage(), queue_size=1)
    rospy.Subscriber("/vertinav/land", Empty, lambda _m: ctl.land("operator"), queue_size=1)
    rospy.Subscriber(p("land_topic", "/bebop/land"), Empty, on_external_stop, "land", queue_size=1)
    rospy.Subscriber(p("reset_topic", "/bebop/reset"), Empty, on_external_stop, "emergency", queue_size=1)
    if p("odom_topic", "/bebop/odom"):
        rospy.Subscriber(p("odom_topic", "/bebop/odom"), Odometry,
                         lambda m: ctl.on_pose(odom_to_pose(m), m.header.stamp.to_sec()), queue_size=10)
    # The watchdog runs on the monotonic clock, not on a rospy.Timer: a ROS clock that steps backwards
    # (or a paused /clock) would stall a Timer. The controller times everything on the monotonic clock;
    # the ROS times passed here only stamp.
    period = 1.0 / float(p("watchdog_hz", 20.0))

    def watchdog():
        due = time.monotonic()
        while not rospy.is_shutdown():
            try:
                report(ctl.on_timer(rospy.get_time()))
            except Exception as err:  # noqa: BLE001 -- keep the watchdog alive; the log says why
                rospy.logerr_throttle(1.0, f"vertinav: watchdog error {type(err).__name__}: {err}")
            due += period
            time.sleep(max(0.0, due - time.monotonic()))
            due = max(due, time.monotonic() - period)  # after a stall, do not catch up in a burst

    threading.Thread(target=watchdog, name="vertinav_watchdog", daemon=True).start()
    rospy.on_shutdown(ctl.shutdown)
    rospy.loginfo(f"vertinav: ready; frames_are_depth={estimator is None}; actions {[(a.name, a.vx, a.wz, a.vz) for a in runner.actions]}; "
                  f"publish std_msgs/Empty on /vertinav/engage to take off")
    if p("auto_engage", False):
        time.sleep(1.0)
        ctl.engage(rospy.get_time())
    rospy.spin()


if __name__ == "__main__":
    main()
