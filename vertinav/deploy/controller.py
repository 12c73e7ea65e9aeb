"""``FlightController``: the ROS node's flight logic, without ROS.

``ros/vertinav_bebop_node.py`` only wires ``rospy`` subscribers, publishers and a
watchdog thread to this class, so every decision the node makes -- when to send
``cmd_vel``, when to hover, when to land -- is plain Python, testable here.

States: ``idle`` (frames are processed and recorded but nothing is sent: a
dry run, or the operator flies), ``taking_off`` (takeoff sent, hover for
``takeoff_settle`` s), ``flying`` (policy commands are sent), ``landed``
(land sent; everything else is ignored).

While ``flying`` the watchdog (:meth:`on_timer`, 20 Hz) re-sends the latest
command: bebop_autonomy zeroes ``cmd_vel`` that is older than its
``cmd_vel_timeout`` (0.2 s by default) while the policy decides at 5 Hz; and it
sends hover when frames are stale (:meth:`PolicyRunner.tick`).

Timing rules kept here (docs/deploy.md §3):

- **Faults after thinning**: a frame that cannot be decoded (:meth:`on_fault`)
  counts as a fault only when a frame is due (``PolicyRunner.due``), like any
  frame: at most one per control period.
- **Clock steps**: every call reads the ROS clock (``clock``, else the time it is
  given) and ``time.monotonic()`` together; when their difference moved by more
  than ``clock_jump_tolerance`` and the next call confirms the new difference,
  the clock stepped (backwards or forwards): one fault, hover, and the runner
  restarts its timers from the new time. The call that first sees the step is
  not passed on (a thread stalled between the two reads shows a one-call blip,
  which the next call does not confirm).
- **Takeoff timeout**: when the settle ends the runner's watchdog is armed at
  that time, so a flight that gets no valid frame lands after
  ``max_faults * frame_timeout`` (2.5 s; 7.5 s after takeoff with the defaults).
- **Slow processing**: depth estimation and inference run outside this class's
  lock, so the watchdog keeps running; a frame whose processing overruns the
  runner's ``inference_timeout`` is a fault, and frames arriving meanwhile are
  dropped (``busy_drops``), not queued.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from vertinav.deploy.envelope import Twist
from vertinav.deploy.runner import HOVER, LAND, REJECTED, Command, PolicyRunner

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
        clock_jump_tolerance: seconds by which the ROS clock and the monotonic clock
            may move apart before it counts as a clock step.
        clock: the ROS clock (``rospy.get_time``), read back to back with ``monotonic``
            for the clock-step check; None: the times given to each call are used.
        monotonic: the monotonic clock (``time.monotonic``; tests pass their own).
    """

    def __init__(self, runner: PolicyRunner, publish_twist: Callable[[Twist], None],
                 publish_takeoff: Callable[[], None], publish_land: Callable[[], None], estimator=None,
                 recorder=None, record_rgb: bool = False, takeoff_settle: float = 5.0,
                 log: Callable[[str], None] = print, clock_jump_tolerance: float = 0.25,
                 clock: Callable[[], float] | None = None, monotonic: Callable[[], float] = time.monotonic):
        self.runner = runner
        self.publish_twist, self.publish_takeoff, self.publish_land = publish_twist, publish_takeoff, publish_land
        self.estimator = estimator
        self._to_depth = None
        if estimator is not None:
            from vertinav.deploy.depth_estimation import RGBToDepth

            self._to_depth = RGBToDepth(estimator, out_size=runner.input_shape)
        self.recorder, self.record_rgb = recorder, record_rgb
        self.takeoff_settle = float(takeoff_settle)
        if not clock_jump_tolerance > 0:
            raise ValueError(f"clock_jump_tolerance must be > 0 s, got {clock_jump_tolerance!r}")
        self.clock_jump_tolerance = float(clock_jump_tolerance)
        self.monotonic, self.clock = monotonic, clock
        self.log = log
        self.state = IDLE
        self.last_command: Command | None = None
        self.busy_drops = 0
        self._twist = ZERO_TWIST
        self._flying_at = None
        self._logged = None
        self._offset: float | None = None  # ROS time - monotonic time, as last accepted
        self._pending: tuple[float, int] | None = None  # a new offset awaiting confirmation, runner's clock_steps
        self._lock = threading.Lock()  # state; held briefly, never during estimation or inference
        self._frame_lock = threading.Lock()  # one frame in processing at a time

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

    # ------------------------------------------------------------- helpers
    def _record(self, what: str, *args):
        if self.recorder is None:
            return
        try:
            getattr(self.recorder, what)(*args)
        except Exception as err:  # noqa: BLE001 -- a full disk must not stop the flight logic
            self.log(f"vertinav: recording failed: {err}")

    def _read_clocks(self, now: float) -> tuple[float, float]:
        if self.clock is not None:
            return float(self.clock()), float(self.monotonic())
        return float(now), float(self.monotonic())

    def _check_clock(self, ros_now: float, mono: float) -> tuple[bool, Command | None]:
        """Under the lock: (skip this call, the clock-step command). See the module docstring."""
        off = ros_now - mono
        if self._offset is None:
            self._offset = off
            return False, None
        if abs(off - self._offset) <= self.clock_jump_tolerance:
            self._offset, self._pending = off, None  # follows a slow drift (a simulator's clock)
            return False, None
        if self._pending is None or abs(off - self._pending[0]) > self.clock_jump_tolerance:
            self._pending = (off, self.runner.stats.clock_steps)  # first sight: wait for the next call
            return True, None
        jump, steps_before = off - self._offset, self._pending[1]
        self._offset, self._pending = off, None
        if self.state == TAKING_OFF and self._flying_at is not None:
            self._flying_at += jump  # the settle lasts its real duration
        if self.runner.stats.clock_steps > steps_before:  # the runner saw this step itself
            return True, None
        cmd = self.runner.clock_jump(ros_now, f"the clock stepped {jump:+.3f} s against the monotonic clock")
        if self.state != LANDED:
            self._apply(cmd)
        return True, cmd

    def _apply(self, cmd: Command):
        self.last_command = cmd
        if self.state != LANDED:
            self._record("write_command", cmd)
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

    # ------------------------------------------------------------- streams
    def on_frame(self, image: np.ndarray, stamp: float) -> Command | None:
        """A camera frame (RGB when there is an estimator, else metric depth) received at ``stamp``."""
        started = time.monotonic()  # processing time
        if not self._frame_lock.acquire(blocking=False):
            self.busy_drops += 1  # the previous frame is still being processed
            return None
        try:
            with self._lock:
                skip, step = self._check_clock(*self._read_clocks(stamp))
                if skip:  # the frame that shows a clock step is not flown
                    return step
                if self.state == LANDED or not self.runner.due(stamp):
                    return None
            with self.runner.working(started):
                if self.record_rgb and self._to_depth is not None:
                    self._record("write_rgb", stamp, np.asarray(image))
                if self._to_depth is not None:
                    try:
                        depth = self._to_depth.estimate(image)
                    except Exception as err:  # noqa: BLE001 -- any estimator failure is a fault
                        cmd = self.runner.report_fault(stamp, "depth_estimation", f"{type(err).__name__}: {err}")
                        with self._lock:
                            self._apply(cmd)
                        return cmd
                else:
                    depth = image
                cmd = self.runner.step(depth, stamp)
            if isinstance(depth, np.ndarray) and depth.ndim == 2 and depth.dtype.kind in "fiu":
                self._record("write_rejected" if cmd.reason in REJECTED else "write_depth", stamp, depth)
            with self._lock:
                if self.state == LANDED:
                    return cmd
                self._apply(cmd)
            return cmd
        finally:
            self._frame_lock.release()

    def on_fault(self, stamp: float, reason: str, detail: str = "") -> Command | None:
        """A frame that the caller could not decode, at ``stamp``: a fault if a frame is due, else ignored."""
        with self._lock:
            skip, step = self._check_clock(*self._read_clocks(stamp))
            if skip:
                return step
            if self.state == LANDED or not self.runner.due(stamp):
                return None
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
        self._record("write_pose", stamp, pose)

    def on_timer(self, now: float) -> Command | None:
        """Watchdog and ``cmd_vel`` keep-alive; call at 10-20 Hz."""
        with self._lock:
            skip, step = self._check_clock(*self._read_clocks(now))
            if skip:
                if step is None and self.state == FLYING:
                    self.publish_twist(self._twist)  # keep-alive while a step is being confirmed
                return step
            if self.state == LANDED:
                return None
            if self.state == TAKING_OFF:
                if now < self._flying_at:
                    return None
                self.state = FLYING
                # frames seen during takeoff do not count as flight history; the watchdog starts now
                self.runner.reset(now)
                self._twist = ZERO_TWIST
            cmd = self.runner.tick(now)
            if cmd is not None:
                self._apply(cmd)
            elif self.state == FLYING:
                self.publish_twist(self._twist)
            return cmd
