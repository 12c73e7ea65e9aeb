"""Reward functions: the paper's Lidar-zone reward (§IV-C) and its baseline (§IV-D).

Every equation lives here, and each reward returns its per-term values so the
env can report them (as Gymnasium's MuJoCo envs do in ``info``).

Velocities are the *commanded* ones by default (``velocity_source``): Eq. 10's
case ``v_x = 0`` only makes sense for commands, a measured speed is never
exactly zero. Interpretations are recorded in ``docs/interpretations.md``.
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
    turning_distance: float = 1.7  # m, §IV-C1: closer obstacles are in the turning zone
    collision_distance: float = 0.8  # m, §IV-C4: min distance that counts as a collision
    vertical_clearance: float = 0.4  # m, §IV-C4: L4/L5 ground/ceiling clearance
    lam: float = 2.0  # lambda, Eq. 7/8 weight of |v_z| (not given): = beta, so no altitude cycle pays
    alpha: float = 0.1  # Eq. 8 temporal discount of consecutive yaws (not given)
    beta: float = 2.0  # Eq. 9, given in the paper
    equal_tolerance: float = 0.15  # m, "min_x2 equals min_x3" (Turning condition 2)
    collision_reward: float = -1.0
    # "clearance": L2/L3 hits count only within the vertical collision margin of
    # the flight level (closes the climb-and-bob loophole); "literal": all hits.
    zone_gating: str = "clearance"
    hull_half_height: float = 0.05  # m, added to the margin of the clearance gating
    # Cruise-altitude term (not in the paper, docs/interpretations.md): in the
    # high-speed and turning zones, -altitude_weight * |z - cruise_altitude| per
    # step. The zones of Eq. 9 only tell "lower" from "upper" bars near the flight
    # level the paper's drone keeps; without it an agent that climbed over one bar
    # stays high and sees the next high bar as a wall. None disables it (literal).
    cruise_altitude: float | None = 1.2  # m, the maps' start altitude
    # 0.1 since session 6: at 0.5 a clean crossing of a low bar netted about zero and
    # climbing then stopping paid most (recipes/crossing_reward.py; docs/results.md)
    altitude_weight: float = 0.1  # per metre of altitude error, per step
    # Yaw-reversal penalty (not in the paper, docs/interpretations.md): Eq. 8's
    # n_yaw is not observable beyond the 6-frame window, and an agent facing a
    # wall learned to yaw left-right-left in place (recipes/diagnose.py). With a
    # value w, a yaw that reverses the previous step's yaw earns -w |omega| in
    # place of Eq. 8's yaw term; the reversal is visible in the frames. None: literal.
    reversal_penalty: float | None = None
    # What ends a run of "consecutive yawing actions" (Eq. 8's n_yaw). "any": any
    # action without yaw (literal). "forward": only a forward action; climbs and
    # descends leave the count as it is. The paper's stated purpose is "preventing
    # it from hovering or circling near obstacles"; under "any" one slow climb
    # between yaws restarts the decay, and a seed-2 agent hovered at a bar that way.
    # Retrained with "forward", seeds 1-2 were no better (docs/results.md, "A fix tried").
    yaw_count_reset: str = "any"
    # Which vertical motion Eqs. 7-8's lambda |v_z| charges (not in the paper's words
    # beyond "without need", docs/interpretations.md). "any": all of it (literal).
    # "away_from_cruise": not a climb or descent back toward ``cruise_altitude``.
    # Under "any" with mu = 0.1 an agent that climbed over a bar stays high: going
    # back down costs lambda |v_z| per step and the altitude term repays it too slowly,
    # and from up there a high bar fills both L2 and L3, so Eq. 8 says turn back
    # (docs/results.md, session 7). Bobbing in front of a bar stays zero-sum: there the
    # descent is in the up zone, which Eq. 9 charges; only yawing away to descend in
    # the clear is cheaper, and that pays the yaw terms twice.
    vertical_penalty: str = "any"
    # What a wall-like reading (Turning condition 2, min_x2 == min_x3) means off the
    # flight level (not in the paper, docs/interpretations.md). "turn": Eq. 8's turning
    # zone at any altitude (literal). "toward_cruise": more than ``flight_level_band``
    # above ``cruise_altitude`` it is Eq. 9's upper zone (descend), as far below it the
    # lower zone (climb); within the band, turning. A bar that leaves a passage at the
    # flight level only shows a gap in L2/L3 near that level: from 2.2 m a high bar
    # (1.15-3.0 m) fills both, and agents turned back there (docs/results.md, session 7).
    off_level_face: str = "turn"
    # m. Wider than the altitude the velocity controller holds, narrower than the
    # 0.45 m clearance band: below 1.4 m the -8 deg L3 ray passes under a high bar
    # 1.5 m ahead, so the upper zone takes over where this band ends.
    flight_level_band: float = 0.2
    # deg. With a value, ``toward_cruise`` applies only to a face whose gated L2/L3 hits
    # span at least this azimuth, as a bar or wall across the corridor does (the default
    # fans span 40 deg). None: any face. Seeds 1 and 4 trained with None descended to the
    # floor in front of a pillar in mid-corridor (docs/results.md, session 13).
    face_min_span_deg: float | None = None
    # m. With a value w, the zone decision (turning distance, min_x2, min_x3) counts only the
    # L1-L3 hits within w of the flight direction (|y| <= w in the heading frame): the drone's
    # swept path. None: every hit of the fans (literal). A pillar in mid-corridor leaves 1.2 m
    # gaps, where L1's +-30 deg rays see the wall within 1.2 m, so under the literal reading a
    # gap is all turning zone and the pass that pays enters the Lidar collision zone
    # (recipes/pillar_reward.py, docs/results.md, session 14). The collision rule is unchanged.
    turning_path_half_width: float | None = None


class ProposedReward:
    """Lidar-zone reward, Eqs. 7-9 plus the collision reward of §IV-C4."""

    TERMS = ("high_speed", "turning", "up_down", "altitude", "collision")

    def __init__(self, cfg: ProposedRewardConfig | None = None):
        self.cfg = cfg or ProposedRewardConfig()
        if self.cfg.zone_gating not in ("clearance", "literal"):
            raise ValueError(f"zone_gating must be 'clearance' or 'literal', got {self.cfg.zone_gating!r}")
        if self.cfg.yaw_count_reset not in ("any", "forward"):
            raise ValueError(f"yaw_count_reset must be 'any' or 'forward', got {self.cfg.yaw_count_reset!r}")
        if self.cfg.vertical_penalty not in ("any", "away_from_cruise"):
            raise ValueError(f"vertical_penalty must be 'any' or 'away_from_cruise', got {self.cfg.vertical_penalty!r}")
        if self.cfg.off_level_face not in ("turn", "toward_cruise"):
            raise ValueError(f"off_level_face must be 'turn' or 'toward_cruise', got {self.cfg.off_level_face!r}")
        if self.cfg.off_level_face == "toward_cruise" and self.cfg.cruise_altitude is None:
            raise ValueError("off_level_face='toward_cruise' needs a cruise_altitude (got None)")
        if self.cfg.face_min_span_deg is not None and not 0 < self.cfg.face_min_span_deg <= 180:
            raise ValueError(f"face_min_span_deg must be in (0, 180] or None, got {self.cfg.face_min_span_deg!r}")
        if self.cfg.turning_path_half_width is not None and not self.cfg.turning_path_half_width > 0:
            raise ValueError(f"turning_path_half_width must be > 0 m or None, got {self.cfg.turning_path_half_width!r}")
        if not self.cfg.flight_level_band > 0:
            raise ValueError(f"flight_level_band must be > 0 m, got {self.cfg.flight_level_band!r}")

    def count_yaws(self, n_yaw: int, vx: float, wz: float) -> int:
        """Eq. 8's n_yaw after an action: +1 for a yaw; a reset per ``yaw_count_reset``."""
        if wz != 0.0:
            return n_yaw + 1
        if self.cfg.yaw_count_reset == "forward" and vx <= 0.0:
            return n_yaw
        return 0

    # -- the four equations -------------------------------------------------
    def high_speed(self, vx, wz, vz):
        """Eq. 7, high-speed reward: R = v_x - |omega| - lambda |v_z|."""
        return vx - abs(wz) - self.cfg.lam * abs(vz)

    def turning(self, vx, wz, vz, n_yaw, reversed_yaw: bool = False):
        """Eq. 8, turning reward: R = |omega| (1 - alpha (n_yaw - 1)) - v_x - lambda |v_z|.

        With ``reversal_penalty`` w set, a yaw that reverses the previous one earns
        ``-w |omega|`` in place of the first term (our addition: no pay for dithering).
        """
        if reversed_yaw and self.cfg.reversal_penalty is not None:
            yaw_term = -self.cfg.reversal_penalty * abs(wz)
        else:
            yaw_term = abs(wz) * (1.0 - self.cfg.alpha * (n_yaw - 1))
        return yaw_term - vx - self.cfg.lam * abs(vz)

    def up_down(self, vx, wz, vz, lower: bool):
        """Eq. 9, up/down reward: R = +-beta v_z - v_x - |omega|.

        The paper prints both cases with +beta v_z; read as the text says: climbing
        is rewarded for an obstacle in the lower zone (min_x3 < min_x2), descending
        for one in the upper zone (min_x3 > min_x2).
        """
        sign = 1.0 if lower else -1.0
        return sign * self.cfg.beta * vz - vx - abs(wz)

    def altitude(self, z: float) -> float:
        """Cruise-altitude term (our addition): -mu |z - z_cruise|, applied outside the up/down zones."""
        return -self.cfg.altitude_weight * abs(z - self.cfg.cruise_altitude)

    def charged_vz(self, vz: float, altitude: float | None) -> float:
        """The v_z that Eqs. 7-8's lambda |v_z| charges: all of it, or (``away_from_cruise``) none of a return."""
        if (self.cfg.vertical_penalty == "away_from_cruise" and altitude is not None
                and self.cfg.cruise_altitude is not None and vz * (altitude - self.cfg.cruise_altitude) < 0):
            return 0.0
        return vz

    # -- zones --------------------------------------------------------------
    def gated_points(self, lidar: LidarReading) -> tuple[np.ndarray, np.ndarray]:
        """L2 and L3 hit points (heading frame), nan where missed or outside the clearance band."""
        p2, p3 = lidar.points2, lidar.points3
        if self.cfg.zone_gating == "clearance":
            margin = self.cfg.vertical_clearance + self.cfg.hull_half_height
            p2 = np.where((np.abs(p2[:, 2]) < margin)[:, None], p2, np.nan)
            p3 = np.where((np.abs(p3[:, 2]) < margin)[:, None], p3, np.nan)
        if self.cfg.turning_path_half_width is not None:
            p2, p3 = self._in_path(p2), self._in_path(p3)
        return p2, p3

    def _in_path(self, points: np.ndarray) -> np.ndarray:
        """``points`` with nan where a hit lies outside the swept path (|y| > ``turning_path_half_width``)."""
        with np.errstate(invalid="ignore"):
            inside = np.abs(points[:, 1]) <= self.cfg.turning_path_half_width
        return np.where(inside[:, None], points, np.nan)

    def ahead_distance(self, lidar: LidarReading) -> float:
        """L1's nearest hit for the zone decision: any hit (literal), or one in the swept path."""
        if self.cfg.turning_path_half_width is None:
            return lidar.d1
        if lidar.points1 is None:
            raise ValueError("turning_path_half_width needs a LidarReading with points1 (the L1 hit points)")
        d = np.linalg.norm(self._in_path(lidar.points1), axis=1)
        return float(np.nanmin(d)) if not np.all(np.isnan(d)) else math.inf

    def face_span_deg(self, lidar: LidarReading) -> float:
        """Azimuth span (deg) of the gated L2/L3 hits: about 40 for a bar across the fans, less for a pillar."""
        pts = np.concatenate(self.gated_points(lidar))
        pts = pts[~np.isnan(pts[:, 0])]
        if len(pts) == 0:
            return 0.0
        azimuth = np.degrees(np.arctan2(pts[:, 1], pts[:, 0]))
        return float(azimuth.max() - azimuth.min())

    def zone_inputs(self, lidar: LidarReading) -> tuple[float, float, float]:
        """Nearest forward distance and the (possibly gated) min x of L2 and L3."""
        p2, p3 = self.gated_points(lidar)
        with np.errstate(invalid="ignore"):
            min_x2 = float(np.nanmin(p2[:, 0])) if not np.all(np.isnan(p2[:, 0])) else math.inf
            min_x3 = float(np.nanmin(p3[:, 0])) if not np.all(np.isnan(p3[:, 0])) else math.inf
            d23 = np.linalg.norm(np.concatenate([p2, p3]), axis=1)
        near = min(self.ahead_distance(lidar), float(np.nanmin(d23)) if not np.all(np.isnan(d23)) else math.inf)
        return near, min_x2, min_x3

    def zone(self, lidar: LidarReading, altitude: float | None = None) -> int:
        """§IV-C zones: high speed beyond 1.7 m; else turning (nothing in L2/L3, or Turning
        condition 2: min_x2 == min_x3); else up (min_x3 < min_x2) or down.

        With ``off_level_face="toward_cruise"`` and an ``altitude``, condition 2 off the
        flight level is the up/down zone that leads back to it.
        """
        near, min_x2, min_x3 = self.zone_inputs(lidar)
        if near >= self.cfg.turning_distance:
            return ZONE_HIGH_SPEED
        if math.isinf(min_x2) and math.isinf(min_x3):
            return ZONE_TURNING
        if abs(min_x2 - min_x3) <= self.cfg.equal_tolerance:
            if self.cfg.off_level_face == "toward_cruise" and altitude is not None:
                offset = altitude - self.cfg.cruise_altitude
                wide = self.cfg.face_min_span_deg is None or self.face_span_deg(lidar) >= self.cfg.face_min_span_deg
                if abs(offset) > self.cfg.flight_level_band and wide:
                    return ZONE_DOWN if offset > 0 else ZONE_UP
            return ZONE_TURNING
        return ZONE_UP if min_x3 < min_x2 else ZONE_DOWN

    def lidar_collision(self, lidar: LidarReading) -> bool:
        """§IV-C4: min distance < 0.8 m, or ground/ceiling clearance < 0.4 m."""
        c = self.cfg
        return lidar.d1 < c.collision_distance or lidar.up < c.vertical_clearance or lidar.down < c.vertical_clearance

    def __call__(self, vx, wz, vz, lidar: LidarReading, contact: bool, n_yaw: int, altitude: float | None = None,
                 reversed_yaw: bool = False):
        """Returns (reward, per-term dict, zone id).

        ``altitude`` (m) feeds the cruise-altitude term; without it (or with
        ``cruise_altitude=None``) the reward is the paper's Eqs. 7-9.
        ``reversed_yaw``: this step's yaw command has the opposite sign of the last one's.
        """
        terms = dict.fromkeys(self.TERMS, 0.0)
        if contact or self.lidar_collision(lidar):
            terms["collision"] = self.cfg.collision_reward
            return self.cfg.collision_reward, terms, ZONE_COLLISION
        zone = self.zone(lidar, altitude)
        if zone == ZONE_HIGH_SPEED:
            r = terms["high_speed"] = self.high_speed(vx, wz, self.charged_vz(vz, altitude))
        elif zone == ZONE_TURNING:
            r = terms["turning"] = self.turning(vx, wz, self.charged_vz(vz, altitude), n_yaw, reversed_yaw)
        else:
            r = terms["up_down"] = self.up_down(vx, wz, vz, lower=zone == ZONE_UP)
        if zone in (ZONE_HIGH_SPEED, ZONE_TURNING) and altitude is not None and self.cfg.cruise_altitude is not None:
            terms["altitude"] = self.altitude(altitude)
            r += terms["altitude"]
        return r, terms, zone


@dataclass
class BaselineRewardConfig:
    collision_reward: float = -10.0
    turn_scale: float = 1.2
    climb_scale: float = 1.25


class BaselineReward:
    """Eq. 10, baseline reward (no Lidar): v_x forward, 1.2 (|omega| + 1.25 |v_z|) otherwise, -10 on collision."""

    TERMS = ("forward", "maneuver", "collision")

    def __init__(self, cfg: BaselineRewardConfig | None = None):
        self.cfg = cfg or BaselineRewardConfig()

    def lidar_collision(self, lidar: LidarReading) -> bool:
        return False  # the baseline uses no Lidar (§IV-D)

    def count_yaws(self, n_yaw: int, vx: float, wz: float) -> int:
        """Consecutive yaws (unused by Eq. 10, kept for the env's reporting)."""
        return n_yaw + 1 if wz != 0.0 else 0

    def __call__(self, vx, wz, vz, lidar: LidarReading, contact: bool, n_yaw: int, altitude: float | None = None,
                 reversed_yaw: bool = False):
        terms = dict.fromkeys(self.TERMS, 0.0)
        if contact:
            terms["collision"] = self.cfg.collision_reward
            return self.cfg.collision_reward, terms, ZONE_COLLISION
        if vx > 0:
            r = terms["forward"] = vx
        else:
            r = terms["maneuver"] = self.cfg.turn_scale * (abs(wz) + self.cfg.climb_scale * abs(vz))
        return r, terms, -1


def make_reward(name: str, params: dict | None = None):
    params = dict(params or {})
    classes = {"proposed": (ProposedReward, ProposedRewardConfig), "baseline": (BaselineReward, BaselineRewardConfig)}
    if name not in classes:
        raise ValueError(f"unknown reward {name!r}; known: {sorted(classes)}")
    cls, cfg_cls = classes[name]
    known = set(cfg_cls.__dataclass_fields__)
    unknown = set(params) - known
    if unknown:
        raise ValueError(f"unknown {name} reward parameter(s) {sorted(unknown)}; known: {sorted(known)}")
    return cls(cfg_cls(**params))
