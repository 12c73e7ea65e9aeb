"""``PolicyRunner``: depth frames in, safe velocity commands out, one frame at a time.

The runner rebuilds the Q network from a recipe checkpoint (weights only), turns
each metric depth frame into the network's input exactly as training does
(:class:`~vertinav.envs.transforms.DepthToImage`, then a 6-frame history with
``CatFrames``' "same" padding), picks the greedy action and maps it into the
real-world :class:`~vertinav.deploy.envelope.SafetyEnvelope`.

Safety rules (each tested in ``tests/test_deploy.py`` and, through ROS, in
``tests/ros/``; listed in docs/deploy.md §3):

1. **Envelope**: the command is clamped into the envelope *after* the network
   and the action table, and its normalised Twist into the envelope's
   ``max_twist_*`` limits; a Twist scale that would push an action past them is
   refused at start-up.
2. **Frames**: a frame is flown only if it has the input shape, a real-number
   dtype, only finite pixels, every pixel in ``depth_limits`` (0..100 m), at least
   ``min_valid_fraction`` (half) of its pixels at or beyond the training range's
   ``min_depth`` (0.1 m), and a finite stamp in ROS time's range ``[0, 2**32)`` s.
   Anything else is dropped (``dropped_frames``), never reaches the network, and
   gives *hover*.
3. **Faults**: a rejected frame, an inference error, an inference slower than
   ``inference_timeout``, a depth-estimator failure (:meth:`report_fault`), each
   ``frame_timeout`` period in which no frame at all arrived, and a clock step.
   Frame faults are thinned like frames (:meth:`due`): at most one per control
   period. The fault count rises by one per fault and falls by one per flown frame
   (never below 0); at ``max_faults`` the status is *land*, latched until
   :meth:`reset`. So a steady run of bad frames lands at its 5th due frame
   (0.8 s at 5 Hz), while 4 bad frames in every 5 still land (the count climbs by
   3 per cycle).
4. **Stale frames**: :meth:`tick` hovers when no valid frame arrived for more than
   ``frame_timeout``; after :meth:`reset` with a time (the start of a flight) it
   counts the silence from then, so a flight that never gets a frame lands.
5. **Clock steps**: a frame's (or fault's) stamp earlier than the latest frame
   stamp, or a ``now`` earlier than the latest time seen, by more than
   ``clock_tolerance``, is one fault (``clock_backwards``); the runner then
   restarts its history and timers from the new time and hovers until the next
   valid frame. A frame may lag the watchdog's ``now`` by its processing time:
   it keeps the time it arrived at. Fed the monotonic clock (the flight
   controller), the runner never sees a step.
6. **Inference watchdog**: the network runs outside the runner's lock, so
   :meth:`tick` is never blocked by it; while the processing of a frame takes
   longer than ``inference_timeout`` :meth:`tick` hovers and counts one fault,
   and the late result is discarded.
7. **History reset**: after a gap of more than ``frame_timeout`` between valid
   frames the frame history restarts from the new frame (padded by repeating
   it, as at the start of an episode).

``stamp`` (in :meth:`step`) and ``now`` (in :meth:`tick`) must come from the
same clock, in seconds: the recorded stamps in a replay, the monotonic clock
in flight (:class:`~vertinav.deploy.controller.FlightController`).
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter, deque
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from vertinav.deploy.envelope import PAPER_ENVELOPE, EnvelopeAction, SafetyEnvelope, Twist, Velocity, to_twist
from vertinav.envs.transforms import MAX_DEPTH, MIN_DEPTH, DepthToImage

OK, HOVER, LAND = "ok", "hover", "land"
MAX_STAMP = float(2 ** 32)  # ROS 1 time: uint32 seconds
# reasons for which the frame itself was refused (the node records those frames apart)
REJECTED = ("malformed_frame", "depth_range", "bad_stamp")


@dataclass(frozen=True)
class Command:
    """What the runner decided for one frame (or one watchdog tick).

    ``status``: ``"ok"`` (a policy action), ``"hover"`` (all zeros) or ``"land"``.
    ``reason``: why it is not ``ok``: ``waiting`` (no frame yet, watchdog not armed),
    ``no_frame`` (armed, no frame yet), ``stale``, ``malformed_frame``, ``depth_range``,
    ``bad_stamp``, ``out_of_order``, ``clock_backwards``, ``inference_error``,
    ``inference_timeout``, ``superseded`` (an inference overtaken by a reset or a
    clock step), ``depth_estimation`` (reported by the caller), ``max_faults`` (the
    fault that latched *land*) or ``latched`` (already landing); ``detail`` says
    more. ``action_index`` is -1 for hover and land. ``stamp`` is in the clock of
    the runner's inputs; the flight controller returns its commands stamped with
    ROS time.
    """

    stamp: float
    status: str
    action_index: int
    action_name: str
    vx: float
    wz: float
    vz: float
    twist: Twist
    q_values: np.ndarray | None = None
    reason: str = ""
    detail: str = ""

    @property
    def velocity(self) -> Velocity:
        return Velocity(self.vx, self.wz, self.vz)


@dataclass
class RunnerStats:
    frames: int = 0  # frames offered to step()
    commands: int = 0  # "ok" commands
    hovers: int = 0
    inference_errors: int = 0
    inference_timeouts: int = 0
    stale_periods: int = 0
    clock_steps: int = 0
    history_resets: int = 0
    drop_reasons: Counter = field(default_factory=Counter)


class PolicyRunner:
    """Runs a D3QN checkpoint on a stream of metric depth frames.

    Args:
        checkpoint_path: a recipe checkpoint (``checkpoint.pt``); loaded with
            ``weights_only=True`` through :func:`~vertinav.policy.load_q_network`.
        envelope: a :class:`SafetyEnvelope` (default: the paper's, §V-B2) or a mapping for
            :meth:`SafetyEnvelope.from_dict`.
        frame_timeout: seconds without a valid frame after which :meth:`tick` hovers and
            the history restarts; also the period of the no-frame faults.
        max_faults: the fault count at which the runner lands (rule 3).
        device: torch device for the network.
        twist_scale: keyword arguments of :func:`~vertinav.deploy.envelope.to_twist`
            (``max_linear``, ``max_angular``, ``max_vertical``).
        input_shape: the (H, W) of the depth frames :meth:`step` accepts; default the
            policy's training camera (``env.sim.camera``: the frames its training env rendered).
            When it differs from the network's input, frames are resized with
            ``cv2.INTER_AREA``, as ``DepthToImage(size=...)`` does in training.
        control_period: the training control period in seconds (default from the
            checkpoint: ``1 / env.control_hz``); see :meth:`due`.
        inference_timeout: seconds of processing (depth estimation and network, on a
            monotonic clock) after which a frame's result is discarded (rule 6).
        depth_limits: ``(lo, hi)`` metres; a frame with a pixel outside is refused.
        min_valid_fraction: the fraction of pixels that must be at or beyond the
            training range's ``min_depth`` (an all-zero frame is refused).
        clock_tolerance: seconds a time may run backwards without counting as a clock
            step (threads reading the clock race by a few milliseconds).
    """

    def __init__(self, checkpoint_path, envelope=None, frame_timeout: float = 0.5, max_faults: int = 5,
                 device: str = "cpu", twist_scale: dict | None = None, input_shape=None,
                 control_period: float | None = None, inference_timeout: float = 0.25,
                 depth_limits=(0.0, 100.0), min_valid_fraction: float = 0.5, clock_tolerance: float = 0.1):
        from vertinav.policy import load_q_network

        self.checkpoint_path = Path(checkpoint_path)
        net, info = load_q_network(checkpoint_path)
        self._setup(net, info, envelope, frame_timeout, max_faults, device, twist_scale, input_shape,
                    control_period, inference_timeout, depth_limits, min_valid_fraction, clock_tolerance)

    @classmethod
    def from_network(cls, net: torch.nn.Module, info: dict, **kwargs) -> PolicyRunner:
        """A runner around an already built network and its ``info`` (as ``load_q_network`` returns)."""
        self = cls.__new__(cls)
        self.checkpoint_path = None
        defaults = dict(envelope=None, frame_timeout=0.5, max_faults=5, device="cpu", twist_scale=None,
                        input_shape=None, control_period=None, inference_timeout=0.25, depth_limits=(0.0, 100.0),
                        min_valid_fraction=0.5, clock_tolerance=0.1)
        unknown = set(kwargs) - set(defaults)
        if unknown:
            raise TypeError(f"unknown PolicyRunner argument(s) {sorted(unknown)}")
        defaults.update(kwargs)
        self._setup(net, info, **defaults)
        return self

    @staticmethod
    def _positive(name, value, allow_zero=False):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and (
            value >= 0 if allow_zero else value > 0)
        if not ok:
            raise ValueError(f"{name} must be a {'non-negative' if allow_zero else 'positive'} number of seconds, "
                             f"got {value!r}")
        return float(value)

    def _setup(self, net, info, envelope, frame_timeout, max_faults, device, twist_scale, input_shape,
               control_period, inference_timeout, depth_limits, min_valid_fraction, clock_tolerance):
        self.frame_timeout = self._positive("frame_timeout", frame_timeout)
        self.inference_timeout = self._positive("inference_timeout", inference_timeout)
        self.clock_tolerance = self._positive("clock_tolerance", clock_tolerance, allow_zero=True)
        if isinstance(max_faults, bool) or not isinstance(max_faults, int) or max_faults < 1:
            raise ValueError(f"max_faults must be an int >= 1, got {max_faults!r}")
        lo, hi = (float(v) for v in depth_limits)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
            raise ValueError(f"depth_limits must be (lo, hi) metres with 0 <= lo < hi, got {depth_limits!r}")
        self.depth_limits = (lo, hi)
        if not 0.0 <= float(min_valid_fraction) <= 1.0:
            raise ValueError(f"min_valid_fraction must lie in [0, 1], got {min_valid_fraction!r}")
        self.min_valid_fraction = float(min_valid_fraction)
        if envelope is None:
            envelope = PAPER_ENVELOPE
        elif not isinstance(envelope, SafetyEnvelope):
            envelope = SafetyEnvelope.from_dict(envelope)
        self.envelope = envelope
        self.max_faults = int(max_faults)
        self.device = torch.device(device)
        self.twist_scale = dict(twist_scale or {})
        to_twist(Velocity(), **self.twist_scale)  # validates the scale now, not mid-flight
        self.net = net.to(self.device).eval()
        self.info = info
        self.frames = int(info["frames"])
        self.height, self.width = int(info["height"]), int(info["width"])
        camera = info.get("camera") or {}
        trained = (camera["height"], camera["width"]) if "height" in camera else (self.height, self.width)
        self.input_shape = tuple(int(s) for s in (input_shape or trained))
        if len(self.input_shape) != 2 or min(self.input_shape) < 1:
            raise ValueError(f"input_shape must be (H, W), got {input_shape!r}")
        image = info.get("image", {})
        self.min_depth = float(image.get("min_depth", MIN_DEPTH))
        self.to_image = DepthToImage(min_depth=self.min_depth, max_depth=image.get("max_depth", MAX_DEPTH),
                                     mode=image.get("mode", "scale"), size=(self.height, self.width))
        self.actions: list[EnvelopeAction] = self.envelope.map_actions(info["actions"])
        self.envelope.check_twist_scale(self.actions, **self.twist_scale)  # rule 1, before any flight
        self.num_actions = len(self.actions)
        if control_period is None:
            env_cfg = ((info.get("config") or {}).get("env") or {}).get("sim") or {}
            control_period = 1.0 / float(env_cfg.get("control_hz", 5.0))
        self.control_period = float(control_period)
        self._lock = threading.Lock()
        # the frame being processed (rule 6); reset() leaves these alone: a step may be running in another thread
        self._busy_since: float | None = None  # its monotonic start
        self._busy_counted = False
        self._busy_depth = 0
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, now: float | None = None):
        """Forget the history, the faults, a latched *land*, and the counters.

        With ``now`` (the start of a flight) the watchdog is armed: from ``now`` on each
        ``frame_timeout`` without a frame counts a fault, so a flight whose camera never
        delivers lands after ``max_faults * frame_timeout``. Without it the runner
        hovers (``waiting``) without faults until its first frame.
        """
        with self._lock:
            self.history: deque[torch.Tensor] = deque(maxlen=self.frames)
            self.last_stamp: float | None = None  # the last valid frame's
            self._last_offered: float | None = None  # the last due frame given to step()/report_fault (for due())
            self._latest: float | None = None  # the latest time seen from any input (clock steps, rule 5)
            self._latest_frame: float | None = None  # the latest frame or fault stamp (clock steps, rule 5)
            self._silent_since: float | None = None  # since when no frame at all arrived (no-frame faults)
            self._stale_counted = 0
            self._rebased = False  # a clock step: hover until the next valid frame
            self.faults = 0
            self.landed = False
            self.dropped_frames = 0
            self.stats = RunnerStats()
            self.last_input: torch.Tensor | None = None  # the [T, H, W] uint8 stack of the last inference
            self.last_command: Command | None = None
            self._generation = getattr(self, "_generation", 0) + 1  # an inference in progress is discarded
            if now is not None:
                now = float(now)
                if not math.isfinite(now):
                    raise ValueError(f"reset(now): now must be finite, got {now}")
                self._silent_since = self._latest = now

    def action_table(self) -> list[EnvelopeAction]:
        return list(self.actions)

    def due(self, stamp: float) -> bool:
        """True when a frame at ``stamp`` should go to :meth:`step` (or a fault at ``stamp`` be counted).

        The policy was trained at one decision per ``control_period`` (5 Hz), so its
        6-frame history spans 1.2 s. A 30 Hz camera must be thinned to that rate or
        the history spans 0.2 s; frames earlier than 0.9 periods after the last used
        frame are not due. Dropped frames count as used here, so faults, too, accrue at
        most once per period. A stamp that is not finite, or earlier than the last used
        one by more than ``clock_tolerance`` (a clock step), is always due, so
        :meth:`step` sees and counts it. ``control_period = 0`` makes every frame due.
        """
        try:
            stamp = float(stamp)
        except (TypeError, ValueError):
            return True
        if self._last_offered is None or self.control_period <= 0 or not math.isfinite(stamp):
            return True
        if stamp < self._last_offered - self.clock_tolerance:
            return True
        return stamp - self._last_offered >= 0.9 * self.control_period

    # ------------------------------------------------------------- commands
    def _make(self, stamp, status, reason="", detail="", index: int | None = None, q=None) -> Command:
        if index is None:
            vel = Velocity()
            idx, name = -1, status
        else:
            action = self.actions[index]
            vel = self.envelope.clamp(action.velocity)  # rule 1: after the network and the table
            idx, name = index, action.name
        twist = self.envelope.clamp_twist(to_twist(vel, **self.twist_scale))  # rule 1: the normalised command too
        cmd = Command(stamp=float(stamp), status=status, action_index=idx, action_name=name, vx=vel.vx,
                      wz=vel.wz, vz=vel.vz, twist=twist, q_values=q, reason=reason, detail=detail)
        self.last_command = cmd
        if status == HOVER:
            self.stats.hovers += 1
        return cmd

    def _land(self, stamp, reason="latched", detail=""):
        return self._make(stamp, LAND, reason, detail)

    def _fault(self, stamp, reason, detail="", count: int = 1) -> Command:
        self.faults += count
        if self.faults >= self.max_faults:
            self.landed = True
            self._generation += 1
            return self._land(stamp, "max_faults", f"fault count {self.faults}, last: {reason} {detail}".strip())
        return self._make(stamp, HOVER, reason, detail)

    def _rebase(self, t: float, reason: str, detail: str) -> Command:
        """A clock step to ``t``: one fault; history, thinning and watchdog restart from ``t``."""
        self.stats.clock_steps += 1
        self.history.clear()
        self.last_stamp = None
        self._last_offered = self._latest_frame = None
        self._latest = self._silent_since = t
        self._stale_counted = 0
        self._rebased = True
        self._generation += 1  # an inference started before the step is discarded
        return self._fault(t, reason, detail)

    def _seen(self, t: float, frame: bool) -> Command | None:
        """Record time ``t`` (of a frame or fault, else of a tick); a step backwards re-bases (rule 5)."""
        ref = self._latest_frame if frame else self._latest
        if ref is not None and t < ref - self.clock_tolerance:
            return self._rebase(t, "clock_backwards", f"time {t:.3f} s is {ref - t:.3f} s before the "
                                                      f"latest seen ({ref:.3f} s)")
        if self._latest is None or t > self._latest:
            self._latest = t
        if frame and (self._latest_frame is None or t > self._latest_frame):
            self._latest_frame = t
        return None

    def _validate(self, depth) -> tuple[np.ndarray | None, str, str]:
        if isinstance(depth, torch.Tensor):
            depth = depth.detach().cpu().numpy()
        if not isinstance(depth, np.ndarray):
            return None, "malformed_frame", f"expected a numpy array, got {type(depth).__name__}"
        if depth.dtype.kind not in "fiu":
            return None, "malformed_frame", f"dtype {depth.dtype} is not a real number type"
        if depth.shape != self.input_shape:
            return None, "malformed_frame", f"shape {depth.shape} != expected {self.input_shape}"
        with np.errstate(over="ignore", invalid="ignore"):  # float64 beyond float32 becomes inf: caught below
            frame = depth.astype(np.float32, copy=False)
        if not np.isfinite(frame).all():
            return None, "malformed_frame", f"{int((~np.isfinite(frame)).sum())} non-finite (NaN/inf) pixels"
        lo, hi = self.depth_limits
        fmin, fmax = float(frame.min()), float(frame.max())
        if fmin < lo or fmax > hi:
            return None, "depth_range", (f"depth {fmin:.3g}..{fmax:.3g} m outside the limits {lo:g}..{hi:g} m "
                                         f"(depth_limits)")
        valid = float((frame >= self.min_depth).mean())
        if valid < self.min_valid_fraction:
            return None, "depth_range", (f"only {valid:.0%} of the pixels at or beyond {self.min_depth:g} m "
                                         f"(min_valid_fraction {self.min_valid_fraction:.0%})")
        return frame, "", ""

    def _preprocess(self, frame: np.ndarray) -> torch.Tensor:
        return self.to_image._apply_transform(torch.from_numpy(np.ascontiguousarray(frame)))[0]

    def _infer(self, x: torch.Tensor) -> torch.Tensor:
        with torch.inference_mode():
            q = self.net(x.to(self.device).unsqueeze(0))
        if not isinstance(q, torch.Tensor):
            raise TypeError(f"the network returned {type(q).__name__}, not a tensor")
        q = q.reshape(-1) if q.numel() == self.num_actions else q
        if tuple(q.shape) != (self.num_actions,):
            raise ValueError(f"Q-values of shape {tuple(q.shape)}, expected ({self.num_actions},)")
        if not torch.isfinite(q).all():
            raise ValueError("non-finite Q-values")
        return q.detach().float().cpu()

    @contextmanager
    def working(self, started: float | None = None):
        """Mark a frame as being processed (``started``: its ``time.monotonic()`` start, default now).

        While it runs longer than ``inference_timeout`` :meth:`tick` hovers and counts
        one fault. The flight controller wraps depth estimation and :meth:`step` in it;
        :meth:`step` opens it itself when nobody did.
        """
        with self._lock:
            if self._busy_depth == 0:
                self._busy_since = time.monotonic() if started is None else float(started)
                self._busy_counted = False
            self._busy_depth += 1
        try:
            yield
        finally:
            with self._lock:
                self._busy_depth -= 1
                if self._busy_depth == 0:
                    self._busy_since = None

    def _prepare(self, depth, stamp):
        """Under the lock: checks, history update. Returns a Command (not flown) or (input, generation)."""
        self.stats.frames += 1
        if self.landed:
            return self._land(stamp if isinstance(stamp, (int, float)) and math.isfinite(stamp) else 0.0)
        try:
            stamp = float(stamp)
        except (TypeError, ValueError):
            stamp = float("nan")
        fallback = self.last_stamp if self.last_stamp is not None else (self._latest or 0.0)
        if not (math.isfinite(stamp) and 0.0 <= stamp < MAX_STAMP):
            self.dropped_frames += 1
            self.stats.drop_reasons["bad_stamp"] += 1
            return self._fault(fallback, "bad_stamp", f"stamp {stamp} is not a time in [0, 2**32) s")
        step = self._seen(stamp, frame=True)
        if step is not None:  # a clock step: this frame starts the new time base but is not flown
            self.dropped_frames += 1
            self.stats.drop_reasons["clock_backwards"] += 1
            self._last_offered = stamp
            return step
        if self._last_offered is None or stamp > self._last_offered:
            self._last_offered = stamp
        self._silent_since, self._stale_counted = stamp, 0  # a frame arrived, valid or not
        frame, reason, why = self._validate(depth)
        if frame is None:
            self.dropped_frames += 1
            self.stats.drop_reasons[reason] += 1
            return self._fault(stamp, reason, why)
        if self.last_stamp is not None and stamp <= self.last_stamp:
            self.dropped_frames += 1
            self.stats.drop_reasons["out_of_order"] += 1
            return self._fault(stamp, "out_of_order", f"stamp {stamp} <= last frame's {self.last_stamp}")
        try:
            image = self._preprocess(frame)
        except Exception as err:  # noqa: BLE001 -- e.g. an OpenCV resize failure
            self.dropped_frames += 1
            self.stats.drop_reasons["malformed_frame"] += 1
            return self._fault(stamp, "malformed_frame", f"preprocessing failed: {err}")
        gap = None if self.last_stamp is None else stamp - self.last_stamp
        if gap is None or gap > self.frame_timeout:  # rule 7; CatFrames "same" padding
            if gap is not None:
                self.stats.history_resets += 1
            self.history.clear()
            self.history.extend([image] * self.frames)
        else:
            self.history.append(image)
        self.last_stamp = stamp
        self._rebased = False
        x = torch.stack(tuple(self.history))
        self.last_input = x
        return x, self._generation, stamp

    def step(self, depth, stamp: float) -> Command:
        """One depth frame (metric, float, shape ``input_shape``) at ``stamp`` seconds -> a :class:`Command`."""
        with self.working():
            with self._lock:
                prepared = self._prepare(depth, stamp)
                if isinstance(prepared, Command):
                    return prepared
                x, generation, stamp = prepared
                started = self._busy_since if self._busy_since is not None else time.monotonic()
            try:  # rule 6: outside the lock, so tick() keeps running
                q, err = self._infer(x), None
            except Exception as e:  # noqa: BLE001 -- rule 3: any failure hovers
                q, err = None, e
            elapsed = time.monotonic() - started
            with self._lock:
                if self.landed:
                    return self._land(stamp)
                if generation != self._generation:  # a reset or a clock step happened meanwhile
                    return self._make(stamp, HOVER, "superseded", "the runner was reset or its clock stepped "
                                                                  "during this inference; result discarded")
                if err is not None:
                    self.stats.inference_errors += 1
                    return self._fault(stamp, "inference_error", f"{type(err).__name__}: {err}")
                if elapsed > self.inference_timeout:
                    detail = (f"processing took {elapsed:.3f} s > inference_timeout {self.inference_timeout} s; "
                              f"result discarded")
                    if self._busy_counted:  # tick() already counted this one
                        return self._make(stamp, HOVER, "inference_timeout", detail)
                    self._busy_counted = True
                    self.stats.inference_timeouts += 1
                    return self._fault(stamp, "inference_timeout", detail)
                index = int(torch.argmax(q))
                self.faults = max(0, self.faults - 1)
                self.stats.commands += 1
                return self._make(stamp, OK, index=index, q=q.numpy())

    def report_fault(self, stamp: float, reason: str, detail: str = "") -> Command:
        """Count a fault found outside the runner (e.g. the depth estimator failed): *hover*, or *land*.

        The caller thins faults like frames: count one only when :meth:`due` says so.
        """
        with self._lock:
            try:
                stamp = float(stamp)
            except (TypeError, ValueError):
                stamp = float("nan")
            if not math.isfinite(stamp):
                stamp = self._latest if self._latest is not None else 0.0
            if self.landed:
                return self._land(stamp)
            step = self._seen(stamp, frame=True)
            if step is not None:
                self._last_offered = stamp
                return step
            if self._last_offered is None or stamp > self._last_offered:
                self._last_offered = stamp
            self._silent_since, self._stale_counted = stamp, 0
            return self._fault(stamp, reason, detail)

    def tick(self, now: float) -> Command | None:
        """Watchdog: *hover* (or *land*) when the last valid frame is older than ``frame_timeout``, else None.

        Each full ``frame_timeout`` period in which no frame at all arrived counts as one
        fault, so with the defaults the runner lands after 5 x 0.5 s = 2.5 s without
        frames, however often ``tick`` is called (frames that arrive but are refused
        count as frame faults instead, once per control period). Before the first frame
        it hovers: ``waiting`` without faults, or ``no_frame`` with faults once
        :meth:`reset` armed it. It also hovers, counting one fault, while a frame's
        processing overruns ``inference_timeout``, and after a clock step until the next
        valid frame. It never blocks on an inference.
        """
        with self._lock:
            try:
                now = float(now)
            except (TypeError, ValueError):
                now = float("nan")
            if self.landed:
                return self._land(now if math.isfinite(now) else (self.last_stamp or 0.0))
            if not math.isfinite(now):
                return self._make(self.last_stamp or 0.0, HOVER, "stale", f"non-finite clock {now}")
            step = self._seen(now, frame=False)
            if step is not None:
                return step
            if self._busy_since is not None:
                busy = time.monotonic() - self._busy_since
                if busy > self.inference_timeout:
                    detail = f"a frame has been processing for {busy:.3f} s (inference_timeout {self.inference_timeout} s)"
                    if not self._busy_counted:
                        self._busy_counted = True
                        self.stats.inference_timeouts += 1
                        return self._fault(now, "inference_timeout", detail)
                    return self._make(now, HOVER, "inference_timeout", detail)
            if self.last_stamp is None and self._silent_since is None:
                return self._make(now, HOVER, "waiting", "no frame received yet")
            ref = self.last_stamp if self.last_stamp is not None else self._silent_since
            age = now - ref
            if age <= self.frame_timeout and not self._rebased and self.last_stamp is not None:
                return None
            silent = now - self._silent_since if self._silent_since is not None else 0.0
            periods = max(0, int(silent // self.frame_timeout))
            new = periods - self._stale_counted
            if self.last_stamp is None:
                reason = "no_frame"
                detail = f"no valid frame for {age:.3f} s since the watchdog started (timeout {self.frame_timeout} s)"
            else:
                reason = "stale"
                detail = f"no valid frame for {age:.3f} s (timeout {self.frame_timeout} s)"
            if new > 0:
                self._stale_counted = periods
                self.stats.stale_periods += new
                return self._fault(now, reason, detail, count=new)
            return self._make(now, HOVER, reason, detail)
