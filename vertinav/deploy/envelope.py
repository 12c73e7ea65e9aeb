"""The real-world safety envelope (paper §V-B2) and the bebop_autonomy ``cmd_vel`` convention.

The paper flies the Bebop 2 with reduced speeds: ``v_x in {0.2, 0.1}`` m/s,
``omega in {+-0.3, +-0.15, 0}`` rad/s and ``v_z in {+-0.2, +-0.1}`` m/s. The
simulator's action set has the same structure (fast/slow on each axis) at
larger speeds, so each simulator action is mapped **by axis and magnitude
rank**: on each axis the largest simulator magnitude gets the first (fast)
level, the next one the second (slow) level; the sign is kept.

    sim forward_fast  vx=0.8   ->  vx=0.2        sim yaw_left_fast  wz=+0.5  ->  wz=+0.3
    sim forward_slow  vx=0.4   ->  vx=0.1        sim yaw_right_slow wz=-0.25 ->  wz=-0.15
    sim climb_fast    vz=+0.4  ->  vz=+0.2       sim descend_slow   vz=-0.2  ->  vz=-0.1

:class:`SafetyEnvelope` also holds hard limits; :meth:`SafetyEnvelope.clamp`
clips *any* command into them (non-finite values become 0), and the
:class:`~vertinav.deploy.runner.PolicyRunner` applies it after the network, so
a command outside the envelope is never produced, whatever the network or the
action table says. The envelope bounds the ``cmd_vel`` fractions too
(``max_twist_linear_x``, ``max_twist_linear_z``, ``max_twist_angular_z``):
:meth:`SafetyEnvelope.clamp_twist` clips the normalised command, so a
mis-set normaliser (``max_linear = 0.01`` turns 0.2 m/s into 20 x full tilt)
cannot send more than the limit, and the runner refuses such a configuration
at start-up (:meth:`SafetyEnvelope.check_twist_scale`).

:func:`to_twist` converts a physical command to bebop_autonomy's ``cmd_vel``
``geometry_msgs/Twist``, whose fields are fractions in ``[-1, 1]``:

=============  =========================  ==============================================
field          physical quantity           normaliser (bebop_autonomy setting)
=============  =========================  ==============================================
``linear.x``   forward, a **tilt**         ``max_linear`` m/s per unit: the speed taken to
               fraction of                 correspond to full tilt
               ``PilotingSettingsMax-      (``linear.x = v_x / max_linear``); a calibration
               TiltCurrent``               gain, default 1.0 (see docs/deploy.md)
``linear.y``   left (tilt fraction)        always 0: the action set has no lateral motion
``linear.z``   up, fraction of             ``max_vertical`` = 1.0 m/s by default
               ``SpeedSettingsMax-
               VerticalSpeedCurrent``
``angular.z``  counter-clockwise yaw       ``max_angular`` = 100 deg/s = 1.7453 rad/s
               rate, fraction of
               ``SpeedSettingsMax-
               RotationSpeedCurrent``
=============  =========================  ==============================================

``linear.x`` sets the pitch angle, not a speed: the speed it gives settles
where drag balances thrust tilt, so ``max_linear`` (m/s of steady forward
speed at full tilt) is a gain to calibrate on the drone. With the default
1.0 the Twist value equals the speed in m/s (``v_x = 0.2`` -> ``linear.x =
0.2``), which is how the paper's numbers read as ``cmd_vel`` values.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields

AXES = ("vx", "wz", "vz")
# normalised cmd_vel field -> the SafetyEnvelope limit on it
TWIST_LIMITS = {"linear_x": "max_twist_linear_x", "linear_z": "max_twist_linear_z",
                "angular_z": "max_twist_angular_z"}

# §V-B2: "the velocity is reduced to [0.2, 0.1] for x velocity, [+-0.3, +-0.15, 0]
# for angular velocity, and [+-0.2, +-0.1] for z velocity".
PAPER_LEVELS = {"vx": (0.2, 0.1), "wz": (0.3, 0.15), "vz": (0.2, 0.1)}

# bebop_autonomy defaults used by to_twist (the drone's own settings are what count:
# read them off the driver before a flight, docs/deploy.md).
DEFAULT_MAX_LINEAR = 1.0  # m/s of forward speed mapped to linear.x = 1 (full tilt); calibrate
DEFAULT_MAX_VERTICAL = 1.0  # m/s, SpeedSettingsMaxVerticalSpeedCurrent
DEFAULT_MAX_ANGULAR = math.radians(100.0)  # rad/s, SpeedSettingsMaxRotationSpeedCurrent = 100 deg/s


@dataclass(frozen=True)
class Velocity:
    """A body-frame velocity command: forward ``vx`` (m/s), yaw rate ``wz`` (rad/s, CCW), up ``vz`` (m/s)."""

    vx: float = 0.0
    wz: float = 0.0
    vz: float = 0.0


HOVER = Velocity(0.0, 0.0, 0.0)


@dataclass(frozen=True)
class EnvelopeAction:
    """One simulator action and the real-world command it maps to."""

    name: str
    vx: float
    wz: float
    vz: float
    sim_vx: float = 0.0
    sim_wz: float = 0.0
    sim_vz: float = 0.0

    @property
    def velocity(self) -> Velocity:
        return Velocity(self.vx, self.wz, self.vz)


@dataclass(frozen=True)
class Twist:
    """bebop_autonomy ``cmd_vel`` (``geometry_msgs/Twist``) fields, each in ``[-1, 1]``; no ROS import."""

    linear_x: float = 0.0
    linear_y: float = 0.0
    linear_z: float = 0.0
    angular_z: float = 0.0

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.linear_x, self.linear_y, self.linear_z, self.angular_z)


def _as_velocity(cmd) -> Velocity:
    if isinstance(cmd, Velocity):
        return cmd
    if isinstance(cmd, Mapping):
        return Velocity(*(cmd.get(a, 0.0) for a in AXES))
    if all(hasattr(cmd, a) for a in AXES):
        return Velocity(*(getattr(cmd, a) for a in AXES))
    if isinstance(cmd, Sequence) and not isinstance(cmd, (str, bytes)) and len(cmd) == 3:
        return Velocity(*cmd)
    raise TypeError(f"expected a velocity command (vx, wz, vz): a Velocity, a mapping, an object with "
                    f"vx/wz/vz attributes or a 3-sequence, got {cmd!r}")


def _finite_or_zero(x) -> float:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return 0.0
    return x if math.isfinite(x) else 0.0


@dataclass(frozen=True)
class SafetyEnvelope:
    """Speed levels for the action mapping and hard limits for every command.

    ``max_vx``, ``max_wz``, ``max_vz``: limits on ``|v_x|`` (m/s), ``|omega|``
    (rad/s) and ``|v_z|`` (m/s). ``forward_only``: also forbid ``v_x < 0`` (the
    camera looks forward only; the action set never flies backwards).
    ``vx_levels``, ``wz_levels``, ``vz_levels``: the speeds that the simulator's
    magnitude ranks map to, fastest first (:meth:`map_actions`). Levels above
    a limit are allowed; :meth:`clamp` cuts them down.
    ``max_twist_linear_x``, ``max_twist_linear_z``, ``max_twist_angular_z``: limits on
    ``|linear.x|``, ``|linear.z|``, ``|angular.z|`` of the normalised ``cmd_vel``
    (fractions of the drone's max tilt, vertical speed and rotation speed;
    :meth:`clamp_twist`). The paper's speeds with the default normalisers give
    0.2, 0.2 and 0.172; the limits default to 0.25.
    """

    max_vx: float = 0.2
    max_wz: float = 0.3
    max_vz: float = 0.2
    forward_only: bool = False
    max_twist_linear_x: float = 0.25
    max_twist_linear_z: float = 0.25
    max_twist_angular_z: float = 0.25
    vx_levels: tuple[float, ...] = field(default=PAPER_LEVELS["vx"])
    wz_levels: tuple[float, ...] = field(default=PAPER_LEVELS["wz"])
    vz_levels: tuple[float, ...] = field(default=PAPER_LEVELS["vz"])

    def __post_init__(self):
        for name in ("max_vx", "max_wz", "max_vz"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"SafetyEnvelope.{name} must be a finite number >= 0, got {v!r}")
        for name in TWIST_LIMITS.values():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not 0 <= v <= 1:
                raise ValueError(f"SafetyEnvelope.{name} must be a fraction in [0, 1] of the drone's maximum, "
                                 f"got {v!r}")
        for axis in AXES:
            name = f"{axis}_levels"
            levels = tuple(float(x) for x in getattr(self, name))
            if not levels or any(not math.isfinite(x) or x <= 0 for x in levels):
                raise ValueError(f"SafetyEnvelope.{name} must be positive finite speeds, fastest first, "
                                 f"got {getattr(self, name)!r}")
            if list(levels) != sorted(levels, reverse=True):
                raise ValueError(f"SafetyEnvelope.{name} must be ordered fastest first, got {levels}")
            object.__setattr__(self, name, levels)

    @classmethod
    def from_dict(cls, cfg: Mapping | None) -> SafetyEnvelope:
        """Build from a plain mapping (YAML, ROS ``~envelope/*`` parameters); unknown keys are errors."""
        cfg = dict(cfg or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(cfg) - known)
        if unknown:
            raise KeyError(f"unknown envelope key(s) {unknown}; known keys: {sorted(known)}")
        for key in ("vx_levels", "wz_levels", "vz_levels"):
            if key in cfg:
                cfg[key] = tuple(cfg[key])
        return cls(**cfg)

    def as_dict(self) -> dict:
        d = asdict(self)
        for key in ("vx_levels", "wz_levels", "vz_levels"):
            d[key] = list(d[key])
        return d

    # ------------------------------------------------------------------ limits
    def clamp(self, cmd) -> Velocity:
        """Clip any command into the envelope; NaN, inf and non-numbers become 0 (hover on that axis)."""
        v = _as_velocity(cmd)
        vx, wz, vz = (_finite_or_zero(x) for x in (v.vx, v.wz, v.vz))
        lo_vx = 0.0 if self.forward_only else -self.max_vx
        vx = min(max(vx, lo_vx), self.max_vx)
        wz = min(max(wz, -self.max_wz), self.max_wz)
        vz = min(max(vz, -self.max_vz), self.max_vz)
        return Velocity(vx + 0.0, wz + 0.0, vz + 0.0)  # + 0.0: no -0.0

    def contains(self, cmd, tol: float = 1e-12) -> bool:
        v = _as_velocity(cmd)
        vals = (v.vx, v.wz, v.vz)
        if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in vals):
            return False
        lo_vx = 0.0 if self.forward_only else -self.max_vx
        return (lo_vx - tol <= v.vx <= self.max_vx + tol and abs(v.wz) <= self.max_wz + tol
                and abs(v.vz) <= self.max_vz + tol)

    def clamp_twist(self, twist: Twist) -> Twist:
        """Clip a normalised ``cmd_vel`` into ``max_twist_*``; non-finite fields become 0, ``linear.y`` is 0."""
        vals = {f: _finite_or_zero(getattr(twist, f)) for f in ("linear_x", "linear_z", "angular_z")}
        out = {f: min(max(v, -getattr(self, TWIST_LIMITS[f])), getattr(self, TWIST_LIMITS[f])) + 0.0
               for f, v in vals.items()}
        return Twist(linear_x=out["linear_x"], linear_y=0.0, linear_z=out["linear_z"], angular_z=out["angular_z"])

    def check_twist_scale(self, actions, **twist_scale):
        """Raise ``ValueError`` when an action's ``cmd_vel`` under ``twist_scale`` exceeds a ``max_twist_*`` limit.

        ``actions``: :class:`EnvelopeAction` (or velocity) objects; ``twist_scale``: the
        keyword arguments of :func:`to_twist`. A normaliser set far too low would make the
        slow speeds of the envelope full-tilt commands; this refuses it before a flight.
        """
        scale_key = {"linear_x": "max_linear", "linear_z": "max_vertical", "angular_z": "max_angular"}
        scale = {**_DEFAULT_SCALE, **twist_scale}
        to_twist(Velocity(), **scale)  # validates the scale
        for a in actions:
            v = _as_velocity(a)
            raw = {"linear_x": v.vx / scale["max_linear"], "linear_z": v.vz / scale["max_vertical"],
                   "angular_z": v.wz / scale["max_angular"]}  # before to_twist's clip to [-1, 1]
            for f, limit_name in TWIST_LIMITS.items():
                value, limit = abs(raw[f]), getattr(self, limit_name)
                if value > limit + 1e-9:
                    name = getattr(a, "name", repr(a))
                    raise ValueError(
                        f"action {name}: cmd_vel {f} = {raw[f]:.4g} exceeds the envelope's {limit_name} = "
                        f"{limit} with twist scale {scale_key[f]} = "
                        f"{scale[scale_key[f]]:.4g}; check the normaliser "
                        f"(twist/{scale_key[f]}, docs/deploy.md 'Twist scaling') or raise envelope/{limit_name}")

    # ----------------------------------------------------------------- mapping
    def map_actions(self, actions) -> list[EnvelopeAction]:
        """Map simulator actions (dicts ``{name, vx, wz, vz}`` or objects with those fields) to real speeds.

        On each axis the distinct non-zero simulator magnitudes are ranked, largest
        first; rank ``r`` gets ``<axis>_levels[r]`` with the simulator's sign. An axis
        with more magnitudes than levels is an error (configure more levels). The
        result is clamped into the envelope.
        """
        sims = []
        for i, a in enumerate(actions):
            if isinstance(a, Mapping):
                name = str(a.get("name", f"action{i}"))
            else:
                name = str(getattr(a, "name", f"action{i}"))
            v = _as_velocity(a)
            sim = tuple(float(x) for x in (v.vx, v.wz, v.vz))
            if not all(math.isfinite(x) for x in sim):
                raise ValueError(f"action {i} ({name}): non-finite simulator speed {sim}")
            sims.append((name, sim))
        ranks = {}
        for k, axis in enumerate(AXES):
            mags = sorted({abs(s[k]) for _, s in sims if s[k] != 0.0}, reverse=True)
            levels = getattr(self, f"{axis}_levels")
            if len(mags) > len(levels):
                raise ValueError(f"the action set has {len(mags)} distinct {axis} magnitudes {mags} but the "
                                 f"envelope has only {len(levels)} {axis}_levels {levels}: give one level per "
                                 f"magnitude, fastest first")
            ranks[axis] = {m: levels[r] for r, m in enumerate(mags)}
        out = []
        for name, sim in sims:
            real = [math.copysign(ranks[axis][abs(s)], s) if s != 0.0 else 0.0 for axis, s in zip(AXES, sim)]
            safe = self.clamp(real)
            out.append(EnvelopeAction(name, safe.vx, safe.wz, safe.vz, *sim))
        return out


PAPER_ENVELOPE = SafetyEnvelope()
_DEFAULT_SCALE = {"max_linear": DEFAULT_MAX_LINEAR, "max_vertical": DEFAULT_MAX_VERTICAL,
                  "max_angular": DEFAULT_MAX_ANGULAR}


def _clip_unit(x: float) -> float:
    return min(max(x, -1.0), 1.0) + 0.0


def to_twist(cmd, max_linear: float = DEFAULT_MAX_LINEAR, max_angular: float = DEFAULT_MAX_ANGULAR,
             max_vertical: float = DEFAULT_MAX_VERTICAL) -> Twist:
    """Physical command -> bebop_autonomy ``cmd_vel`` fractions, each clipped to ``[-1, 1]``.

    ``linear.x = v_x / max_linear`` (a fraction of the max tilt; ``max_linear`` is
    the steady forward speed at full tilt, a calibration gain),
    ``linear.z = v_z / max_vertical`` (fraction of ``SpeedSettingsMaxVerticalSpeedCurrent``,
    m/s), ``angular.z = omega / max_angular`` (fraction of
    ``SpeedSettingsMaxRotationSpeedCurrent``, given here in rad/s), ``linear.y = 0``.
    Both follow REP 103 (x forward, z up, yaw counter-clockwise), as bebop_autonomy does.
    Non-finite inputs give 0.
    """
    for name, val in (("max_linear", max_linear), ("max_angular", max_angular), ("max_vertical", max_vertical)):
        if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
            raise ValueError(f"to_twist: {name} must be a positive finite number, got {val!r}")
    v = _as_velocity(cmd)
    vx, wz, vz = (_finite_or_zero(x) for x in (v.vx, v.wz, v.vz))
    return Twist(linear_x=_clip_unit(vx / max_linear), linear_y=0.0, linear_z=_clip_unit(vz / max_vertical),
                 angular_z=_clip_unit(wz / max_angular))


def from_twist(twist, max_linear: float = DEFAULT_MAX_LINEAR, max_angular: float = DEFAULT_MAX_ANGULAR,
               max_vertical: float = DEFAULT_MAX_VERTICAL) -> Velocity:
    """Inverse of :func:`to_twist` (for recorded ``cmd_vel``): fractions -> ``Velocity``."""
    if isinstance(twist, Twist):
        lx, lz, az = twist.linear_x, twist.linear_z, twist.angular_z
    else:
        lx, _, lz, az = twist
    return Velocity(float(lx) * max_linear, float(az) * max_angular, float(lz) * max_vertical)
