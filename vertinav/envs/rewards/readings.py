"""Named readings of the Lidar-zone reward: each fills one gap the paper leaves open.

A reading is a small piece that :class:`~vertinav.envs.rewards.paper.ProposedReward`
calls at one of the points its equations leave open:

- ``gate``: which L2/L3 hits decide the zone (§IV-C2-3 say "obstacles in L2/L3");
- ``ahead``: which L1 hits count for the 1.7 m turning distance (§IV-C1);
- ``face_zone``: what Turning condition 2 (min_x2 == min_x3, "a wall") means off the
  flight level;
- ``extra_terms``: a term added to the zone's reward, reported under its own name.

They are picked by name in the env config (``reward_readings: [clearance_gating, {swept_path:
{half_width: 0.5}}]``);
:data:`READINGS` is the registry. Why each exists, with the measurements, is in
``docs/interpretations.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np

from vertinav.envs.rewards.paper import ZONE_DOWN, ZONE_HIGH_SPEED, ZONE_TURNING, ZONE_UP


def _positive(reading: str, name: str, value, allow_none: bool = False, upper: float = math.inf):
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= upper \
            or not math.isfinite(value):
        bound = f"in (0, {upper:g}]" if math.isfinite(upper) else "> 0"
        raise ValueError(f"reading {reading}: {name} must be a number {bound}{' or null' if allow_none else ''}, "
                         f"got {value!r}")


class Reading:
    """One named reading: hooks that leave the paper's reward as it is unless overridden."""

    name: ClassVar[str] = ""
    terms: ClassVar[tuple[str, ...]] = ()

    def check(self, reward):
        """Raise if the reading cannot work with ``reward`` (e.g. a reading it needs is missing)."""

    def gate(self, reward, points: np.ndarray) -> np.ndarray:
        return points

    def ahead(self, reward, lidar, distance: float) -> float:
        return distance

    def face_zone(self, reward, lidar, altitude: float | None) -> int | None:
        return None

    def extra_terms(self, reward, zone: int, altitude: float | None) -> dict[str, float]:
        return {}


@dataclass
class ClearanceGating(Reading):
    """L2/L3 hits decide the zone only within the vertical collision margin of the flight level.

    Gap: §IV-C2-3 count every L2/L3 hit. L2 and L3 are tilted +-8 deg, so a drone that
    climbed over a low bar still sees it in L3 below the collision band and the literal
    zones pay it to keep climbing (a climb-and-bob loophole). With this reading a hit
    counts only when ``|z| < vertical_clearance + hull_half_height`` in the heading frame.
    """

    name: ClassVar[str] = "clearance_gating"
    hull_half_height: float = 0.05  # m, half the drone's hull height, added to §IV-C4's 0.4 m

    def __post_init__(self):
        if isinstance(self.hull_half_height, bool) or not isinstance(self.hull_half_height, (int, float)) \
                or not 0 <= self.hull_half_height < 1 or not math.isfinite(self.hull_half_height):
            raise ValueError(f"reading clearance_gating: hull_half_height must be in [0, 1) m, "
                             f"got {self.hull_half_height!r}")

    def gate(self, reward, points):
        margin = reward.cfg.vertical_clearance + self.hull_half_height
        with np.errstate(invalid="ignore"):
            inside = np.abs(points[:, 2]) < margin
        return np.where(inside[:, None], points, np.nan)


@dataclass
class CruiseAltitude(Reading):
    """Cruise-altitude term: ``-weight |z - altitude|`` per step in the high-speed and turning zones.

    Gap: the zones of Eq. 9 tell "lower" from "upper" bars only near the flight level
    the paper's drone keeps; nothing brings a drone back to it. Without the term an agent
    that climbed over one bar stays high and sees the next high bar as a wall.
    """

    name: ClassVar[str] = "cruise_altitude"
    terms: ClassVar[tuple[str, ...]] = ("altitude",)
    altitude: float = 1.2  # m, the maps' start altitude
    # per metre of error, per step. At 0.5 a clean crossing of a low bar netted about zero and
    # climbing then stopping paid most (studies/crossing_reward.py)
    weight: float = 0.1

    def __post_init__(self):
        _positive(self.name, "altitude", self.altitude)
        _positive(self.name, "weight", self.weight)

    def extra_terms(self, reward, zone, altitude):
        if zone in (ZONE_HIGH_SPEED, ZONE_TURNING) and altitude is not None:
            return {"altitude": -self.weight * abs(altitude - self.altitude)}
        return {"altitude": 0.0}


@dataclass
class SweptPath(Reading):
    """The zone decision counts only L1-L3 hits in the drone's swept path (``|y| <= half_width``).

    Gap: §IV-C1 counts any L1 hit within 1.7 m. A pillar in mid-corridor leaves 1.2 m gaps,
    where L1's +-30 deg rays see the wall within 1.2 m, so the literal reading makes a gap
    all turning zone and the pass that pays enters the Lidar collision zone
    (studies/pillar_reward.py). The collision rule (§IV-C4) is unchanged.
    """

    name: ClassVar[str] = "swept_path"
    half_width: float = 0.5  # m, lateral half-width of the path, heading frame

    def __post_init__(self):
        _positive(self.name, "half_width", self.half_width)

    def _in_path(self, points):
        with np.errstate(invalid="ignore"):
            inside = np.abs(points[:, 1]) <= self.half_width
        return np.where(inside[:, None], points, np.nan)

    def gate(self, reward, points):
        return self._in_path(points)

    def ahead(self, reward, lidar, distance):
        if lidar.points1 is None:
            raise ValueError("reading swept_path needs a LidarReading with points1 (the L1 hit points)")
        d = np.linalg.norm(self._in_path(lidar.points1), axis=1)
        return float(np.nanmin(d)) if not np.all(np.isnan(d)) else math.inf


@dataclass
class FaceTowardCruise(Reading):
    """A wall-like face (Turning condition 2) seen off the flight level is the way back to it.

    Gap: condition 2 (min_x2 == min_x3) is a wall only at the flight level. From 2.2 m a high
    bar (1.15-3.0 m) fills both L2 and L3, and agents turned back there. More than ``band``
    above the cruise altitude the face is Eq. 9's upper zone (descend), as far below it the
    lower zone (climb); within the band it stays a wall (turning). With ``min_span_deg`` only a
    face whose gated L2/L3 hits span that azimuth (a bar or wall across the corridor; the fans
    span 40 deg) counts: agents trained with any face descended to the floor before a pillar.
    Needs the ``cruise_altitude`` reading (its altitude).
    """

    name: ClassVar[str] = "face_toward_cruise"
    # m. Wider than the altitude the velocity controller holds, narrower than the 0.45 m
    # clearance band: below 1.4 m the -8 deg L3 ray passes under a high bar 1.5 m ahead.
    band: float = 0.2
    min_span_deg: float | None = 36.0  # deg; null: any face

    def __post_init__(self):
        _positive(self.name, "band", self.band)
        _positive(self.name, "min_span_deg", self.min_span_deg, allow_none=True, upper=180.0)

    def check(self, reward):
        if "cruise_altitude" not in reward.reading:
            raise ValueError("reading face_toward_cruise needs the cruise_altitude reading (its altitude)")

    @staticmethod
    def face_span_deg(reward, lidar) -> float:
        """Azimuth span (deg) of the gated L2/L3 hits: about 40 for a bar across the fans, less for a pillar."""
        pts = np.concatenate(reward.gated_points(lidar))
        pts = pts[~np.isnan(pts[:, 0])]
        if len(pts) == 0:
            return 0.0
        azimuth = np.degrees(np.arctan2(pts[:, 1], pts[:, 0]))
        return float(azimuth.max() - azimuth.min())

    def face_zone(self, reward, lidar, altitude):
        if altitude is None:
            return None
        offset = altitude - reward.reading["cruise_altitude"].altitude
        if abs(offset) <= self.band:
            return None
        if self.min_span_deg is not None and self.face_span_deg(reward, lidar) < self.min_span_deg:
            return None
        return ZONE_DOWN if offset > 0 else ZONE_UP


READINGS: dict[str, type[Reading]] = {cls.name: cls for cls in (ClearanceGating, CruiseAltitude, SweptPath,
                                                                  FaceTowardCruise)}


def make_readings(spec) -> list[Reading]:
    """Readings from a config value: a list whose entries are a name or ``{name: {params}}``
    (``[clearance_gating, {cruise_altitude: {weight: 0.1}}]``), or a mapping name -> params.

    The readings are applied in :data:`READINGS` order, whatever order ``spec`` gives.
    """
    if spec is None:
        return []
    chosen: dict[str, dict] = {}
    if isinstance(spec, dict):
        entries = [{k: v} for k, v in spec.items()]
    elif isinstance(spec, (list, tuple)):
        entries = list(spec)
    else:
        raise ValueError(f"reward_readings must be a list of reading names / {{name: params}} entries, got {spec!r}")
    for entry in entries:
        if isinstance(entry, str):
            name, params = entry, {}
        elif isinstance(entry, dict) and len(entry) == 1:
            (name, params), = entry.items()
        else:
            raise ValueError(f"reward_readings: an entry is a reading name or {{name: params}}, got {entry!r}")
        if name not in READINGS:
            raise ValueError(f"unknown reward reading {name!r}; known: {sorted(READINGS)}")
        if name in chosen:
            raise ValueError(f"reward_readings: reading {name!r} is given twice")
        params = {} if params is None else params
        if not isinstance(params, dict):
            raise ValueError(f"reading {name}: params must be a mapping, got {params!r}")
        known = {f.name for f in fields(READINGS[name])}
        bad = sorted(set(params) - known)
        if bad:
            raise ValueError(f"reading {name}: unknown parameter(s) {bad}; known: {sorted(known)}")
        chosen[name] = params
    return [cls(**chosen[name]) for name, cls in READINGS.items() if name in chosen]
