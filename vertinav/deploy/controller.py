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

- **One clock for safety**: every decision -- thinning, stale frames, hover,
  the no-frame faults, land, the takeoff settle, the keep-alive -- is timed on
  the monotonic clock (``monotonic``, read under the lock on every call), which
  the runner gets as its only time. The ROS times given to the calls only stamp:
  the commands this class returns and records, and the recorded frames. A ROS
  clock that steps, jitters, pauses or runs backwards changes no decision; a
  step of more than ``clock_jump_tolerance`` against the monotonic clock is
  counted (``clock_steps``) and logged, nothing else.
- **Keep-alive**: a command is sent, first or again, only while the frame it was
  decided on is at most ``runner.frame_timeout`` old; after that the watchdog
  sends hover.
- **Faults after thinning**: a frame that cannot be decoded (:meth:`on_fault`)
  counts as a fault only when a frame is due (``PolicyRunner.due``), like any
  frame: at most one per control period.
- **Takeoff timeout**: when the settle ends the runner's watchdog is armed at
  that time, so a flight that gets no valid frame lands after
  ``max_faults * frame_timeout`` (2.5 s; 7.5 s after takeoff with the defaults).
- **Slow processing**: depth estimation and inference run outside this class's
  lock, so the watchdog keeps running; a frame whose processing overruns the
  runner's ``inference_timeout`` is a fault, and frames arriving meanwhile are
  dropped (``busy_drops``), not queued. A frame keeps the time it arrived at,
  however long it is processed.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable

import numpy as np

from vertinav.deploy.envelope import Twist
from vertinav.deploy.runner import HOVER, LAND, OK, REJECTED, Command, PolicyRunner

IDLE, TAKING_OFF, FLYING, LANDED = "idle", "taking_off", "flying", "landed"
ZERO_TWIST = Twist()


class FlightController:
    """Frames in, ``cmd_vel`` / takeoff / land out through the given callables.

    Every call takes the ROS time of its event (``stamp`` / ``now``: what ``rospy.get_time``
    said); it stamps the commands returned and recorded, and is never used for timing.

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
        clock_jump_tolerance: seconds by which the ROS clock may move against the
            monotonic clock before the move is counted and logged as a step.
        monotonic: the clock of every timing decision (``time.monotonic``; tests pass their own).
        stamps_from_clock: stamp frames and commands with ``monotonic``'s reading instead of the ROS time
            given, for a ``monotonic`` that is itself the ROS clock (software in the loop, ``/clock``): the
            recording then holds the times the decisions were made at, and a replay makes the same ones.
    """

    def __init__(self, runner: PolicyRunner, publish_twist: Callable[[Twist], None],
                 publish_takeoff: Callable[[], None], publish_land: Callable[[], None], estimator=None,
                 recorder=None, record_rgb: bool = False, takeoff_settle: float = 5.0,
                 log: Callable[[str], None] = print, clock_jump_tolerance: float = 0.25,
                 monotonic: Callable[[], float] = time.monotonic, stamps_from_clock: bool = False):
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
        self.monotonic = monotonic
        self.stamps_from_clock = bool(stamps_from_clock)
        self.log = log
        self.state = IDLE
        self.last_command: Command | None = None
        self.busy_drops = 0
        self.clock_steps = 0  # steps of the ROS clock against the monotonic clock (logged, not acted on)
        self._twist = ZERO_TWIST
        self._twist_at: float | None = None  # monotonic time of the frame that ``_twist`` was decided on
        self._flying_at: float | None = None  # monotonic end of the takeoff settle
        self._mono = -math.inf  # the latest monotonic reading
        self._offset: float | None = None  # ROS time - monotonic time, at the latest call
        self._step_logged_at = -math.inf
        self._logged = None
        self._lock = threading.Lock()  # state; held briefly, never during estimation or inference
        self._frame_lock = threading.Lock()  # one frame in processing at a time

    # ------------------------------------------------------------ operator
    def engage(self, now: float | None = None):
        """Take off, hover ``takeoff_settle`` s (monotonic), then fly the policy; ``now``: ROS time."""
        with self._lock:
            t = self._now(now)
            if self.state == LANDED:
                self.log("vertinav: landed; reset the node before engaging again")
                return
            if self.state in (TAKING_OFF, FLYING):
                return
            self.runner.reset()
            self.state = TAKING_OFF
            self._flying_at = t + self.takeoff_settle
            self._hold(ZERO_TWIST)
            self.publish_takeoff()

    def disengage(self):
        """Stop sending policy commands: hover once, then leave ``cmd_vel`` to the operator."""
        with self._lock:
            if self.state in (TAKING_OFF, FLYING):
                self.publish_twist(ZERO_TWIST)
                self.state = IDLE
            self._hold(ZERO_TWIST)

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
        self._hold(ZERO_TWIST)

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

    def _now(self, ros_now=None) -> float:
        """Under the lock: the monotonic time of this call (never earlier than the last); watches the ROS clock."""
        t = float(self.monotonic())
        if not t >= self._mono:
            t = self._mono
        self._mono = t
        try:
            ros = float(ros_now)
        except (TypeError, ValueError):
            ros = math.nan
        if math.isfinite(ros) and ros > 0:  # 0: ROS time not yet received (use_sim_time before /clock)
            off = ros - t
            if self._offset is not None and abs(off - self._offset) > self.clock_jump_tolerance:
                self.clock_steps += 1
                if t - self._step_logged_at >= 1.0:  # a jittering clock logs once a second
                    self._step_logged_at = t
                    self.log(f"vertinav: the ROS clock stepped {off - self._offset:+.3f} s against the monotonic "
                             f"clock ({self.clock_steps} steps so far); it only stamps, flight timing is monotonic")
            self._offset = off
        return t

    def _hold(self, twist: Twist, at: float | None = None):
        """The command to send (and re-send) from now on, decided on a frame at monotonic ``at``."""
        self._twist, self._twist_at = twist, (at if twist != ZERO_TWIST else None)

    def _send(self, t: float):
        """Under the lock, while flying: send the held command, or hover once its frame is older than frame_timeout."""
        if self._twist_at is not None and t - self._twist_at > self.runner.frame_timeout:
            self._hold(ZERO_TWIST)
        self.publish_twist(self._twist)

    @staticmethod
    def _stamped(cmd: Command, stamp) -> Command:
        try:
            stamp = float(stamp)
        except (TypeError, ValueError):
            stamp = math.nan
        return dataclasses.replace(cmd, stamp=stamp)

    def _apply(self, cmd: Command, stamp, t: float) -> Command:
        """Under the lock: act on the runner's ``cmd`` (timed in monotonic seconds) at monotonic ``t``.

        Returns the command stamped with the event's ROS time ``stamp``.
        """
        at = cmd.stamp  # the monotonic time of the frame (or tick) it was decided on
        cmd = self._stamped(cmd, stamp)
        self.last_command = cmd
        if self.state != LANDED:
            self._record("write_command", cmd)
        if cmd.status == LAND:
            if self.state in (TAKING_OFF, FLYING):
                self._land(f"{cmd.reason}: {cmd.detail}")
            return cmd
        key = (cmd.status, cmd.reason)
        if key != self._logged and cmd.status == HOVER and cmd.reason != "waiting":
            self.log(f"vertinav: hover ({cmd.reason}: {cmd.detail})")
        self._logged = key
        self._hold(cmd.twist if cmd.status == OK else ZERO_TWIST, at)
        if self.state == FLYING:
            self._send(t)
        return cmd

    # ------------------------------------------------------------- streams
    def on_frame(self, image: np.ndarray, stamp: float) -> Command | None:
        """A camera frame (RGB when there is an estimator, else metric depth) received at ROS time ``stamp``."""
        started = time.monotonic()  # processing time
        if not self._frame_lock.acquire(blocking=False):
            self.busy_drops += 1  # the previous frame is still being processed
            return None
        try:
            with self._lock:
                t = self._now(stamp)  # the frame's time, however long it is processed
                if self.stamps_from_clock:
                    stamp = t
                if self.state == LANDED or not self.runner.due(t):
                    return None
            with self.runner.working(started):
                if self.record_rgb and self._to_depth is not None:
                    self._record("write_rgb", stamp, np.asarray(image))
                if self._to_depth is not None:
                    try:
                        depth = self._to_depth.estimate(image)
                    except Exception as err:  # noqa: BLE001 -- any estimator failure is a fault
                        cmd = self.runner.report_fault(t, "depth_estimation", f"{type(err).__name__}: {err}")
                        with self._lock:
                            return self._apply(cmd, stamp, self._now())
                else:
                    depth = image
                cmd = self.runner.step(depth, t)
            if isinstance(depth, np.ndarray) and depth.ndim == 2 and depth.dtype.kind in "fiu":
                self._record("write_rejected" if cmd.reason in REJECTED else "write_depth", stamp, depth)
            with self._lock:
                if self.state == LANDED:
                    return self._stamped(cmd, stamp)
                return self._apply(cmd, stamp, self._now())
        finally:
            self._frame_lock.release()

    def on_fault(self, stamp: float, reason: str, detail: str = "") -> Command | None:
        """A frame that the caller could not decode, at ROS time ``stamp``: a fault if a frame is due, else ignored."""
        with self._lock:
            t = self._now(stamp)
            if self.stamps_from_clock:
                stamp = t
            if self.state == LANDED or not self.runner.due(t):
                return None
            return self._apply(self.runner.report_fault(t, reason, detail), stamp, t)

    def stopped_externally(self, what: str):
        """Someone else sent land or emergency to the driver: stop sending anything."""
        with self._lock:
            if self.state != LANDED:
                self.log(f"vertinav: {what} seen on the driver topic; no more commands from this node")
                self.state = LANDED
                self._hold(ZERO_TWIST)

    def on_pose(self, pose, stamp: float):
        self._record("write_pose", stamp, pose)

    def on_timer(self, now: float) -> Command | None:
        """Watchdog and ``cmd_vel`` keep-alive, at ROS time ``now``; call at 10-20 Hz."""
        with self._lock:
            t = self._now(now)
            if self.stamps_from_clock:
                now = t
            if self.state == LANDED:
                return None
            if self.state == TAKING_OFF:
                if t < self._flying_at:
                    return None
                self.state = FLYING
                # frames seen during takeoff do not count as flight history; the watchdog starts now
                self.runner.reset(t)
                self._hold(ZERO_TWIST)
            cmd = self.runner.tick(t)
            if cmd is not None:
                return self._apply(cmd, now, t)
            if self.state == FLYING:
                self._send(t)
            return None
