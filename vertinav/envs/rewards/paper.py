"""The paper's rewards, literally: the Lidar-zone reward (§IV-C, Eqs. 7-9 and the collision
rule of §IV-C4) and the baseline reward (§IV-D, Eq. 10).

Only the paper's own parameters live here. Where the paper leaves a gap, a named
reading in :mod:`vertinav.envs.rewards.readings` fills it; ``ProposedReward`` takes
them as pieces and calls them at the few points the equations leave open (which Lidar
hits decide the zone, what a wall-like face means off the flight level, extra terms).
With no readings, this is the paper as printed.

Every reward returns its per-term values so the env can report them (as Gymnasium's
MuJoCo envs report ``reward_info``). Velocities are the *commanded* ones by default
(env ``velocity_source``): Eq. 10's case ``v_x = 0`` only makes sense for commands.
Interpretations and the reason for each are in ``docs/interpretations.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vertinav.envs.sensors import LidarReading

ZONE_HIGH_SPEED, ZONE_TURNING, ZONE_UP, ZONE_DOWN, ZONE_COLLISION = 0, 1, 2, 3, 4
ZONE_NAMES = ("high_speed", "turning", "up", "down", "collision")


@dataclass
class ProposedRewardConfig:
    """The eight parameters of the Lidar-zone reward (§IV-C)."""

    turning_distance: float = 1.7  # m, §IV-C1: closer obstacles are in the turning zone
    collision_distance: float = 0.8  # m, §IV-C4: min distance that counts as a collision
    vertical_clearance: float = 0.4  # m, §IV-C4: L4/L5 ground/ceiling clearance
    lam: float = 2.0  # lambda, Eqs. 7-8 weight of |v_z| (not given): = beta, so no altitude cycle pays
    alpha: float = 0.1  # Eq. 8 temporal discount of consecutive yaws (not given)
    beta: float = 2.0  # Eq. 9, given in the paper
    equal_tolerance: float = 0.15  # m, "min_x2 equals min_x3" (Turning condition 2; not given)
    collision_reward: float = -1.0  # §IV-C4

    def __post_init__(self):
        for name in ("turning_distance", "collision_distance", "vertical_clearance", "equal_tolerance"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"proposed reward: {name} must be a finite distance >= 0 m, got {value!r}")
        for name in ("lam", "alpha", "beta", "collision_reward"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"proposed reward: {name} must be a finite number, got {value!r}")


def _nanmin_or_inf(values: np.ndarray) -> float:
    return float(np.nanmin(values)) if values.size and not np.all(np.isnan(values)) else math.inf


class ProposedReward:
    """Lidar-zone reward: Eqs. 7-9 in their zones, plus the collision reward of §IV-C4.

    ``readings``: pieces of :mod:`~vertinav.envs.rewards.readings`, each filling one gap
    of the paper; none gives the paper literally.
    """

    PAPER_TERMS = ("high_speed", "turning", "up_down", "collision")

    def __init__(self, cfg: ProposedRewardConfig | None = None, readings=()):
        self.cfg = cfg or ProposedRewardConfig()
        self.readings = tuple(readings)
        names = [r.name for r in self.readings]
        if len(set(names)) != len(names):
            raise ValueError(f"proposed reward: a reading is given twice: {names}")
        self.reading = {r.name: r for r in self.readings}
        for r in self.readings:
            r.check(self)
        self.TERMS = self.PAPER_TERMS + tuple(t for r in self.readings for t in r.terms)

    def count_yaws(self, n_yaw: int, vx: float, wz: float) -> int:
        """Eq. 8's n_yaw after an action: +1 for a yaw, 0 after any action without one."""
        return n_yaw + 1 if wz != 0.0 else 0

    # -- the three equations ------------------------------------------------
    def high_speed(self, vx, wz, vz):
        """Eq. 7, high-speed reward: R = v_x - |omega| - lambda |v_z|."""
        return vx - abs(wz) - self.cfg.lam * abs(vz)

    def turning(self, vx, wz, vz, n_yaw):
        """Eq. 8, turning reward: R = |omega| (1 - alpha (n_yaw - 1)) - v_x - lambda |v_z|."""
        return abs(wz) * (1.0 - self.cfg.alpha * (n_yaw - 1)) - vx - self.cfg.lam * abs(vz)

    def up_down(self, vx, wz, vz, lower: bool):
        """Eq. 9, up/down reward: R = +-beta v_z - v_x - |omega|.

        The paper prints both cases with +beta v_z; read as the text says: climbing
        is rewarded for an obstacle in the lower zone (min_x3 < min_x2), descending
        for one in the upper zone (min_x3 > min_x2).
        """
        sign = 1.0 if lower else -1.0
        return sign * self.cfg.beta * vz - vx - abs(wz)

    # -- zones (§IV-C1-3) ----------------------------------------------------
    def gated_points(self, lidar: LidarReading) -> tuple[np.ndarray, np.ndarray]:
        """L2 and L3 hit points (heading frame) that decide the zone; ``nan`` for a miss.

        Literally every hit; a reading may mask some (``gate``).
        """
        p2, p3 = lidar.points2, lidar.points3
        for r in self.readings:
            p2, p3 = r.gate(self, p2), r.gate(self, p3)
        return p2, p3

    def ahead_distance(self, lidar: LidarReading) -> float:
        """L1's nearest hit for the zone decision (literally ``d1``; a reading may restrict it)."""
        d = lidar.d1
        for r in self.readings:
            d = r.ahead(self, lidar, d)
        return d

    def zone_inputs(self, lidar: LidarReading) -> tuple[float, float, float]:
        """Nearest forward distance (L1-L3) and the min x of the (gated) L2 and L3 hits."""
        p2, p3 = self.gated_points(lidar)
        min_x2, min_x3 = _nanmin_or_inf(p2[:, 0]), _nanmin_or_inf(p3[:, 0])
        with np.errstate(invalid="ignore"):
            d23 = np.linalg.norm(np.concatenate([p2, p3]), axis=1)
        return min(self.ahead_distance(lidar), _nanmin_or_inf(d23)), min_x2, min_x3

    def zone(self, lidar: LidarReading, altitude: float | None = None) -> int:
        """§IV-C zones: high speed beyond ``turning_distance``; else turning (nothing in L2/L3,
        or Turning condition 2: min_x2 == min_x3); else up (min_x3 < min_x2) or down.

        A reading may read condition 2 otherwise (``face_zone``), given the ``altitude``.
        """
        near, min_x2, min_x3 = self.zone_inputs(lidar)
        if near >= self.cfg.turning_distance:
            return ZONE_HIGH_SPEED
        if math.isinf(min_x2) and math.isinf(min_x3):
            return ZONE_TURNING
        if abs(min_x2 - min_x3) <= self.cfg.equal_tolerance:
            for r in self.readings:
                zone = r.face_zone(self, lidar, altitude)
                if zone is not None:
                    return zone
            return ZONE_TURNING
        return ZONE_UP if min_x3 < min_x2 else ZONE_DOWN

    def lidar_collision(self, lidar: LidarReading) -> bool:
        """§IV-C4: min distance < 0.8 m, or ground/ceiling clearance < 0.4 m."""
        c = self.cfg
        return lidar.d1 < c.collision_distance or lidar.up < c.vertical_clearance or lidar.down < c.vertical_clearance

    def __call__(self, vx, wz, vz, lidar: LidarReading, contact: bool, n_yaw: int, altitude: float | None = None):
        """Returns (reward, per-term dict, zone id). ``altitude`` (m) feeds the readings that need it."""
        terms = dict.fromkeys(self.TERMS, 0.0)
        if contact or self.lidar_collision(lidar):
            terms["collision"] = self.cfg.collision_reward
            return self.cfg.collision_reward, terms, ZONE_COLLISION
        zone = self.zone(lidar, altitude)
        if zone == ZONE_HIGH_SPEED:
            r = terms["high_speed"] = self.high_speed(vx, wz, vz)
        elif zone == ZONE_TURNING:
            r = terms["turning"] = self.turning(vx, wz, vz, n_yaw)
        else:
            r = terms["up_down"] = self.up_down(vx, wz, vz, lower=zone == ZONE_UP)
        for reading in self.readings:
            for name, value in reading.extra_terms(self, zone, altitude).items():
                terms[name] = value
                r += value
        return r, terms, zone


@dataclass
class BaselineRewardConfig:
    """The three parameters of Eq. 10 (§IV-D)."""

    collision_reward: float = -10.0
    turn_scale: float = 1.2
    climb_scale: float = 1.25

    def __post_init__(self):
        for name in ("collision_reward", "turn_scale", "climb_scale"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"baseline reward: {name} must be a finite number, got {value!r}")


class BaselineReward:
    """Eq. 10, baseline reward (no Lidar): v_x forward, 1.2 (|omega| + 1.25 |v_z|) otherwise, -10 on collision."""

    TERMS = ("forward", "maneuver", "collision")
    readings = ()

    def __init__(self, cfg: BaselineRewardConfig | None = None):
        self.cfg = cfg or BaselineRewardConfig()

    def lidar_collision(self, lidar: LidarReading) -> bool:
        return False  # the baseline uses no Lidar (§IV-D)

    def count_yaws(self, n_yaw: int, vx: float, wz: float) -> int:
        """Consecutive yaws (unused by Eq. 10, kept for the env's reporting)."""
        return n_yaw + 1 if wz != 0.0 else 0

    def __call__(self, vx, wz, vz, lidar: LidarReading, contact: bool, n_yaw: int, altitude: float | None = None):
        terms = dict.fromkeys(self.TERMS, 0.0)
        if contact:
            terms["collision"] = self.cfg.collision_reward
            return self.cfg.collision_reward, terms, ZONE_COLLISION
        if vx > 0:
            r = terms["forward"] = vx
        else:
            r = terms["maneuver"] = self.cfg.turn_scale * (abs(wz) + self.cfg.climb_scale * abs(vz))
        return r, terms, -1
