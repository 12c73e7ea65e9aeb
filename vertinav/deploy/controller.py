"""``FlightController``: the ROS node's flight logic, without ROS.

``ros/vertinav_bebop_node.py`` only wires ``rospy`` subscribers, publishers and a
timer to this class, so every decision the node makes -- when to send
``cmd_vel``, when to hover, when to land -- is plain Python, testable here.

States: ``idle`` (frames are processed and recorded but nothing is sent: a
dry run, or the operator flies), ``taking_off`` (takeoff sent, hover for
``takeoff_settle`` s), ``flying`` (policy commands are sent), ``landed``
(land sent; everything else is ignored).

While ``flying`` the timer (:meth:`on_timer`, 10-20 Hz) re-sends the latest
command: bebop_autonomy zeroes ``cmd_vel`` that is older than its
``cmd_vel_timeout`` (0.2 s by default) while the policy decides at 5 Hz; and the
timer sends hover when frames are stale (:meth:`PolicyRunner.tick`).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np

from vertinav.deploy.envelope import Twist
from vertinav.deploy.runner import HOVER, LAND, Command, PolicyRunner

IDLE, TAKING_OFF, FLYING, LANDED = "idle", "taking_off", "flying", "landed"
ZERO_TWIST = Twist()


class FlightController:
    """Frames in, ``cmd_vel`` / takeoff / land out through the given callables.

    Args:
        runner: the :class:`PolicyRunner`.
        publish_twist: ``f(Twist)``, sends ``cmd_vel``.
        publish_takeoff, publish_land: ``f()``, send ``std_msgs/Empty``.
        estimator: ``f(rgb [H, W, 3] uint8) -> depth [h, w]`` metres; None when frames
            are already metric depth. Its output is resized to ``runner.input_shape``.
        recorder: a :class:`~vertinav.deploy.recording.FlightRecorder` or None.
        record_rgb: also record the camera frames (large).
        takeoff_settle: seconds of hover after takeoff before the policy flies.
        log: ``f(str)`` for warnings (``rospy.logwarn`` in the node).
    """

    def __init__(self, runner: PolicyRunner, publish_twist: Callable[[Twist], None],
                 publish_takeoff: Callable[[], None], publish_land: Callable[[], None], estimator=None,
                 recorder=None, record_rgb: bool = False, takeoff_settle: float = 5.0,
                 log: Callable[[str], None] = print):
        self.runner = runner
        self.publish_twist, self.publish_takeoff, self.publish_land = publish_twist, publish_takeoff, publish_land
        self.estimator = estimator
        self._to_depth = None
        if estimator is not None:
            from vertinav.deploy.depth_estimation import RGBToDepth

            self._to_depth = RGBToDepth(estimator, out_size=runner.input_shape)
        self.recorder, self.record_rgb = recorder, record_rgb
        self.takeoff_settle = float(takeoff_settle)
        self.log = log
        self.state = IDLE
        self.last_command: Command | None = None
        self._twist = ZERO_TWIST
        self._flying_at = None
        self._logged = None
        self._lock = threading.Lock()

    # ------------------------------------------------------------ operator
    def engage(self, now: float):
        """Take off, hover ``takeoff_settle`` s, then fly the policy."""
        with self._lock:
            if self.state == LANDED:
                self.log("vertinav: landed; reset the node before engaging again")
                return
            if self.state in (TAKING_OFF, FLYING):
                return
            self.runner.reset()
            self.state = TAKING_OFF
            self._flying_at = float(now) + self.takeoff_settle
            self._twist = ZERO_TWIST
            self.publish_takeoff()

    def disengage(self):
        """Stop sending policy commands: hover once, then leave ``cmd_vel`` to the operator."""
        with self._lock:
            if self.state in (TAKING_OFF, FLYING):
                self.publish_twist(ZERO_TWIST)
                self.state = IDLE
            self._twist = ZERO_TWIST

    def land(self, reason: str = "operator"):
        with self._lock:
            self._land(reason)

    def _land(self, reason: str):
        if self.state == LANDED:
            return
        self.log(f"vertinav: landing ({reason})")
        self.publish_twist(ZERO_TWIST)
        self.publish_land()
        self.state = LANDED
        self._twist = ZERO_TWIST

    def shutdown(self):
        """Node shutdown: land if airborne, close the recording."""
        with self._lock:
            if self.state in (TAKING_OFF, FLYING):
                self._land("shutdown")
            if self.recorder is not None:
                self.recorder.close()

    # ------------------------------------------------------------- streams
    def _apply(self, cmd: Command):
        self.last_command = cmd
        if self.recorder is not None and self.state != LANDED:
            try:
                self.recorder.write_command(cmd)
            except Exception as err:  # noqa: BLE001 -- a full disk must not stop the flight logic
                self.log(f"vertinav: recording failed: {err}")
        if cmd.status == LAND:
            if self.state in (TAKING_OFF, FLYING):
                self._land(f"{cmd.reason}: {cmd.detail}")
            return
        key = (cmd.status, cmd.reason)
        if key != self._logged and cmd.status == HOVER and cmd.reason != "waiting":
            self.log(f"vertinav: hover ({cmd.reason}: {cmd.detail})")
        self._logged = key
        self._twist = cmd.twist if cmd.status != HOVER else ZERO_TWIST
        if self.state == FLYING:
            self.publish_twist(self._twist)

    def on_frame(self, image: np.ndarray, stamp: float) -> Command | None:
        """A camera frame (RGB when there is an estimator, else metric depth) received at ``stamp``."""
        with self._lock:
            if self.state == LANDED or not self.runner.due(stamp):
                return None
            if self.recorder is not None and self.record_rgb and self._to_depth is not None:
                try:
                    self.recorder.write_rgb(stamp, np.asarray(image))
                except Exception as err:  # noqa: BLE001
                    self.log(f"vertinav: recording failed: {err}")
            if self._to_depth is not None:
                try:
                    depth = self._to_depth.estimate(image)
                except Exception as err:  # noqa: BLE001 -- any estimator failure is a fault
                    cmd = self.runner.report_fault(stamp, "depth_estimation", f"{type(err).__name__}: {err}")
                    self._apply(cmd)
                    return cmd
            else:
                depth = image
            if self.recorder is not None and isinstance(depth, np.ndarray) and depth.ndim == 2:
                try:
                    self.recorder.write_depth(stamp, depth)
                except Exception as err:  # noqa: BLE001
                    self.log(f"vertinav: recording failed: {err}")
            cmd = self.runner.step(depth, stamp)
            self._apply(cmd)
            return cmd

    def on_fault(self, stamp: float, reason: str, detail: str = "") -> Command:
        """A fault found by the caller (e.g. an image message that cannot be decoded)."""
        with self._lock:
            cmd = self.runner.report_fault(stamp, reason, detail)
            self._apply(cmd)
            return cmd

    def stopped_externally(self, what: str):
        """Someone else sent land or emergency to the driver: stop sending anything."""
        with self._lock:
            if self.state != LANDED:
                self.log(f"vertinav: {what} seen on the driver topic; no more commands from this node")
                self.state = LANDED
                self._twist = ZERO_TWIST

    def on_pose(self, pose, stamp: float):
        if self.recorder is not None:
            with self._lock:
                try:
                    self.recorder.write_pose(stamp, pose)
                except Exception as err:  # noqa: BLE001
                    self.log(f"vertinav: recording failed: {err}")

    def on_timer(self, now: float) -> Command | None:
        """Watchdog and ``cmd_vel`` keep-alive; call at 10-20 Hz."""
        with self._lock:
            if self.state == LANDED:
                return None
            if self.state == TAKING_OFF:
                if now < self._flying_at:
                    return None
                self.state = FLYING
                self.runner.reset()  # frames seen during takeoff do not count as flight history
                self._twist = ZERO_TWIST
            cmd = self.runner.tick(now)
            if cmd is not None:
                self._apply(cmd)
            elif self.state == FLYING:
                self.publish_twist(self._twist)
            return cmd
