"""``PolicyRunner``: depth frames in, safe velocity commands out, one frame at a time.

The runner rebuilds the Q network from a recipe checkpoint (weights only), turns
each metric depth frame into the network's input exactly as training does
(:class:`~vertinav.envs.transforms.DepthToImage`, then a 6-frame history with
``CatFrames``' "same" padding), picks the greedy action and maps it into the
real-world :class:`~vertinav.deploy.envelope.SafetyEnvelope`.

Safety rules (each tested in ``tests/test_deploy.py``, listed in docs/deploy.md):

1. **Envelope**: the command is clamped into the envelope *after* the network
   and the action table; no command outside it is ever returned.
2. **Stale frames**: :meth:`PolicyRunner.tick` returns *hover* (all zeros) when no
   valid frame arrived for more than ``frame_timeout`` seconds.
3. **Inference errors**: an exception in the network, or Q-values of the wrong
   shape or not finite, give *hover*.
4. **Malformed frames** (wrong shape, NaN/inf, a dtype that is not a real
   number) are dropped, counted in ``dropped_frames``, never fed to the
   network, and give *hover*.
5. **Land**: after ``max_faults`` consecutive faults (malformed frames,
   inference errors, and each ``frame_timeout`` period without frames) the
   status is *land*, and every later call returns *land* until :meth:`reset`.
6. **History reset**: after a gap of more than ``frame_timeout`` between valid
   frames the frame history restarts from the new frame (padded by repeating
   it, as at the start of an episode).

``stamp`` (in :meth:`step`) and ``now`` (in :meth:`tick`) must come from the
same clock, in seconds.
"""

from __future__ import annotations

import math
import threading
from collections import Counter, deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from vertinav.deploy.envelope import PAPER_ENVELOPE, EnvelopeAction, SafetyEnvelope, Twist, Velocity, to_twist
from vertinav.envs.transforms import DepthToImage

OK, HOVER, LAND = "ok", "hover", "land"


@dataclass(frozen=True)
class Command:
    """What the runner decided for one frame (or one watchdog tick).

    ``status``: ``"ok"`` (a policy action), ``"hover"`` (all zeros) or ``"land"``.
    ``reason``: why it is not ``ok``: ``stale``, ``waiting`` (no frame yet),
    ``malformed_frame``, ``out_of_order``, ``inference_error``, ``max_faults``
    (the fault that latched *land*) or ``latched`` (already landing);
    ``detail`` says more. ``action_index`` is -1 for hover and land.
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
    stale_periods: int = 0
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
            the history restarts.
        max_faults: consecutive faults before *land*.
        device: torch device for the network.
        twist_scale: keyword arguments of :func:`~vertinav.deploy.envelope.to_twist`
            (``max_linear``, ``max_angular``, ``max_vertical``).
        input_shape: the (H, W) of the depth frames :meth:`step` accepts; default the
            network's. When it differs from the network's, frames are resized with
            ``cv2.INTER_AREA``, as ``DepthToImage(size=...)`` does in training.
        control_period: the training control period in seconds (default from the
            checkpoint: ``1 / env.control_hz``); see :meth:`due`.
    """

    def __init__(self, checkpoint_path, envelope=None, frame_timeout: float = 0.5, max_faults: int = 5,
                 device: str = "cpu", twist_scale: dict | None = None, input_shape=None,
                 control_period: float | None = None):
        from vertinav.policy import load_q_network

        self.checkpoint_path = Path(checkpoint_path)
        net, info = load_q_network(checkpoint_path)
        self._setup(net, info, envelope, frame_timeout, max_faults, device, twist_scale, input_shape,
                    control_period)

    @classmethod
    def from_network(cls, net: torch.nn.Module, info: dict, **kwargs) -> PolicyRunner:
        """A runner around an already built network and its ``info`` (as ``load_q_network`` returns)."""
        self = cls.__new__(cls)
        self.checkpoint_path = None
        defaults = dict(envelope=None, frame_timeout=0.5, max_faults=5, device="cpu", twist_scale=None,
                        input_shape=None, control_period=None)
        unknown = set(kwargs) - set(defaults)
        if unknown:
            raise TypeError(f"unknown PolicyRunner argument(s) {sorted(unknown)}")
        defaults.update(kwargs)
        self._setup(net, info, **defaults)
        return self

    def _setup(self, net, info, envelope, frame_timeout, max_faults, device, twist_scale, input_shape,
               control_period):
        if not (isinstance(frame_timeout, (int, float)) and math.isfinite(frame_timeout) and frame_timeout > 0):
            raise ValueError(f"frame_timeout must be a positive number of seconds, got {frame_timeout!r}")
        if isinstance(max_faults, bool) or not isinstance(max_faults, int) or max_faults < 1:
            raise ValueError(f"max_faults must be an int >= 1, got {max_faults!r}")
        if envelope is None:
            envelope = PAPER_ENVELOPE
        elif not isinstance(envelope, SafetyEnvelope):
            envelope = SafetyEnvelope.from_dict(envelope)
        self.envelope = envelope
        self.frame_timeout = float(frame_timeout)
        self.max_faults = int(max_faults)
        self.device = torch.device(device)
        self.twist_scale = dict(twist_scale or {})
        to_twist(Velocity(), **self.twist_scale)  # validates the scale now, not mid-flight
        self.net = net.to(self.device).eval()
        self.info = info
        self.frames = int(info["frames"])
        self.height, self.width = int(info["height"]), int(info["width"])
        self.input_shape = tuple(int(s) for s in (input_shape or (self.height, self.width)))
        if len(self.input_shape) != 2 or min(self.input_shape) < 1:
            raise ValueError(f"input_shape must be (H, W), got {input_shape!r}")
        image = info.get("image", {})
        self.to_image = DepthToImage(min_depth=image.get("min_depth", 0.1), max_depth=image.get("max_depth", 6.0),
                                     mode=image.get("mode", "scale"), size=(self.height, self.width))
        self.actions: list[EnvelopeAction] = self.envelope.map_actions(info["actions"])
        self.num_actions = len(self.actions)
        if control_period is None:
            env_cfg = ((info.get("config") or {}).get("env") or {}).get("env") or {}
            control_period = 1.0 / float(env_cfg.get("control_hz", 5.0))
        self.control_period = float(control_period)
        self._lock = threading.Lock()
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self):
        """Forget the history, the faults, a latched *land*, and the counters."""
        self.history: deque[torch.Tensor] = deque(maxlen=self.frames)
        self.last_stamp: float | None = None  # the last valid frame's
        self._last_offered: float | None = None  # the last frame given to step(), valid or not (for due())
        self.faults = 0
        self.landed = False
        self.dropped_frames = 0
        self.stats = RunnerStats()
        self.last_input: torch.Tensor | None = None  # the [T, H, W] uint8 stack of the last inference
        self.last_command: Command | None = None
        self._stale_counted = 0

    def action_table(self) -> list[EnvelopeAction]:
        return list(self.actions)

    def due(self, stamp: float) -> bool:
        """True when a frame at ``stamp`` should go to :meth:`step`.

        The policy was trained at one decision per ``control_period`` (5 Hz), so its
        6-frame history spans 1.2 s. A 30 Hz camera must be thinned to that rate or
        the history spans 0.2 s; frames earlier than 0.9 periods after the last used
        frame are not due. Dropped frames count as used here, so faults, too, accrue at
        most once per period. ``control_period = 0`` makes every frame due.
        """
        if self._last_offered is None or self.control_period <= 0:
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
        cmd = Command(stamp=float(stamp), status=status, action_index=idx, action_name=name, vx=vel.vx,
                      wz=vel.wz, vz=vel.vz, twist=to_twist(vel, **self.twist_scale), q_values=q, reason=reason,
                      detail=detail)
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
            return self._land(stamp, "max_faults", f"{self.faults} consecutive faults, last: {reason} {detail}".strip())
        return self._make(stamp, HOVER, reason, detail)

    def _validate(self, depth) -> tuple[np.ndarray | None, str]:
        if isinstance(depth, torch.Tensor):
            depth = depth.detach().cpu().numpy()
        if not isinstance(depth, np.ndarray):
            return None, f"expected a numpy array, got {type(depth).__name__}"
        if depth.dtype.kind not in "fiu":
            return None, f"dtype {depth.dtype} is not a real number type"
        if depth.shape != self.input_shape:
            return None, f"shape {depth.shape} != expected {self.input_shape}"
        with np.errstate(over="ignore", invalid="ignore"):  # float64 beyond float32 becomes inf: caught below
            frame = depth.astype(np.float32, copy=False)
        if not np.isfinite(frame).all():
            return None, f"{int((~np.isfinite(frame)).sum())} non-finite (NaN/inf) pixels"
        return frame, ""

    def _preprocess(self, frame: np.ndarray) -> torch.Tensor:
        return self.to_image._apply_transform(torch.from_numpy(np.ascontiguousarray(frame)))[0]

    def _infer(self) -> torch.Tensor:
        x = torch.stack(tuple(self.history)).to(self.device)
        self.last_input = x
        with torch.inference_mode():
            q = self.net(x.unsqueeze(0))
        if not isinstance(q, torch.Tensor):
            raise TypeError(f"the network returned {type(q).__name__}, not a tensor")
        q = q.reshape(-1) if q.numel() == self.num_actions else q
        if tuple(q.shape) != (self.num_actions,):
            raise ValueError(f"Q-values of shape {tuple(q.shape)}, expected ({self.num_actions},)")
        if not torch.isfinite(q).all():
            raise ValueError("non-finite Q-values")
        return q.detach().float().cpu()

    def step(self, depth, stamp: float) -> Command:
        """One depth frame (metric, float, shape ``input_shape``) at ``stamp`` seconds -> a :class:`Command`."""
        with self._lock:
            self.stats.frames += 1
            if self.landed:
                return self._land(stamp)
            try:
                stamp = float(stamp)
            except (TypeError, ValueError):
                stamp = float("nan")
            if math.isfinite(stamp) and (self._last_offered is None or stamp > self._last_offered):
                self._last_offered = stamp
            frame, why = self._validate(depth)
            if frame is None or not math.isfinite(stamp):
                why = why or f"non-finite stamp {stamp}"
                self.dropped_frames += 1
                self.stats.drop_reasons["malformed_frame"] += 1
                return self._fault(stamp if math.isfinite(stamp) else (self.last_stamp or 0.0),
                                   "malformed_frame", why)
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
            if gap is None or gap > self.frame_timeout:  # rule 6; CatFrames "same" padding
                if gap is not None:
                    self.stats.history_resets += 1
                self.history.clear()
                self.history.extend([image] * self.frames)
            else:
                self.history.append(image)
            self.last_stamp = stamp
            self._stale_counted = 0
            try:
                q = self._infer()
            except Exception as err:  # noqa: BLE001 -- rule 3: any failure hovers
                self.stats.inference_errors += 1
                return self._fault(stamp, "inference_error", f"{type(err).__name__}: {err}")
            index = int(torch.argmax(q))
            self.faults = 0
            self.stats.commands += 1
            return self._make(stamp, OK, index=index, q=q.numpy())

    def report_fault(self, stamp: float, reason: str, detail: str = "") -> Command:
        """Count a fault found outside the runner (e.g. the depth estimator failed): *hover*, or *land*."""
        with self._lock:
            if self.landed:
                return self._land(stamp)
            if self._last_offered is None or stamp > self._last_offered:
                self._last_offered = float(stamp)
            return self._fault(stamp, reason, detail)

    def tick(self, now: float) -> Command | None:
        """Watchdog: *hover* (or *land*) when the last valid frame is older than ``frame_timeout``, else None.

        Each full ``frame_timeout`` period without a frame counts as one fault, so with
        the defaults the runner lands after 5 x 0.5 s = 2.5 s without frames, however
        often ``tick`` is called. Before the first frame it hovers (``reason="waiting"``)
        without counting faults.
        """
        with self._lock:
            if self.landed:
                return self._land(now)
            if self.last_stamp is None:
                return self._make(now, HOVER, "waiting", "no frame received yet")
            try:
                now = float(now)
            except (TypeError, ValueError):
                now = float("nan")
            if not math.isfinite(now):
                return self._make(self.last_stamp, HOVER, "stale", f"non-finite clock {now}")
            age = now - self.last_stamp
            if age <= self.frame_timeout:
                return None
            periods = int(age // self.frame_timeout)
            new = periods - self._stale_counted
            detail = f"no valid frame for {age:.3f} s (timeout {self.frame_timeout} s)"
            if new > 0:
                self._stale_counted = periods
                self.stats.stale_periods += new
                return self._fault(now, "stale", detail, count=new)
            return self._make(now, HOVER, "stale", detail)
