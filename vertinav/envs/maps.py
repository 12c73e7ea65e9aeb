"""Map files: closed-circuit corridors with named obstacle parts (paper §V-A, Figs. 3-4).

A map is a YAML file::

    name: map_a
    height: 3.0                  # ceiling height (m)
    corridor:
      loop: [[0, 0], [24, 0], [24, 12], [0, 12]]   # centre line of a closed circuit (m)
      width: 3.0
    obstacles:
      - {type: pillar, s: 6.0, d: 0.8, radius: 0.25}   # s: arc length on the loop, d: lateral offset (left +)
      - {type: bar, s: 12.0, z: 0.675, thickness: 1.35}  # horizontal bar across the corridor
      - {type: human, pos: [20.0, 0.5]}                  # or world coordinates
    starts:
      - {s: 1.0, d: 0.0, z: 1.2}                         # yaw defaults to the loop direction

Obstacles are placed either with ``pos: [x, y]`` (world) or with ``s``/``d``
(corridor coordinates), so maps stay valid when a corridor is edited.

Everything is checked before a world is built, and every violation raises
:class:`MapError` (a ``ValueError``) naming the file, the field and the rule:

- the file: a regular file ending in ``.yaml``/``.yml``, at most ``MAX_FILE_BYTES``,
  UTF-8, YAML without anchors/aliases (no alias bombs), merge keys or duplicate keys;
- every field: its type, finiteness and range, with size limits (``MAX_LOOP_POINTS``,
  ``MAX_OBSTACLES``, ``MAX_STARTS``, ``MAX_COORD``, ``MAX_SIZE``);
- the geometry (:func:`check_geometry`): a closed corridor whose walls do not fold
  back and whose parts do not overlap (a loop that turns back on itself or crosses
  itself is refused); obstacles and start poses inside the corridor, clear of the
  walls and of each other; every bar leaves a passage of at least ``MIN_PASSAGE``
  (the hull's height plus the collision clearance above and below) over or under it.

Maps by name are files of ``vertinav/maps`` (a name is letters, digits, ``_`` and
``-``: it cannot leave that folder); anything else is a path ending in ``.yaml``.
``procedural:<seed>`` (``0 <= seed < 2**32``) generates one (:mod:`.procedural`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vertinav.checks import short
from vertinav.envs.map_limits import (  # noqa: F401 - the limits are part of this module's names
    BAR_CLEARANCE,
    DRONE_HALF_HEIGHT,
    DRONE_RADIUS,
    MAX_COORD,
    MAX_FILE_BYTES,
    MAX_LOOP_POINTS,
    MAX_NAME,
    MAX_OBSTACLES,
    MAX_SIZE,
    MAX_STARTS,
    MIN_PASSAGE,
    MIN_SEGMENT,
    NAME_RE,
    SEED_LIMIT,
    TOUCH,
    WALL_THICKNESS,
    MapError,
)
from vertinav.envs.procedural import generate_map

MAPS_DIR = Path(__file__).resolve().parent.parent / "maps"

# Obstacle kinds and their fields: name -> (required, optional-with-default).
OBSTACLE_FIELDS: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {
    # vertical cylinder from floor to ceiling
    "pillar": ((), {"radius": 0.25}),
    # free-standing cylinder (drum, post) of a given height
    "cylinder": ((), {"radius": 0.4, "height": 1.2}),
    # columnar pillar with a square section, floor to ceiling
    "column": ((), {"size": 0.5}),
    # planar wall panel standing on the floor: length along its yaw, thickness, height
    "panel": ((), {"length": 1.2, "thickness": 0.1, "height": 2.0, "yaw": 0.0}),
    # standing person (legs, torso, head), height in m
    "human": ((), {"height": 1.75, "yaw": 0.0}),
    # horizontal bar spanning the corridor at centre height z (m); low bars are
    # climbed over, high bars ducked under
    "bar": (("z",), {"thickness": 0.3, "depth": 0.2}),
}
PLACEMENT_FIELDS = ("pos", "s", "d")
SIGNED_FIELDS = ("z", "yaw")  # any finite value; every other obstacle field is a size > 0


@dataclass
class Obstacle:
    kind: str
    xy: np.ndarray  # world position of the obstacle's footprint centre
    heading: float  # corridor direction at the obstacle (rad), used by bars
    params: dict[str, Any]


@dataclass
class WallBox:
    """One box of the corridor walls, as the world builder makes it (plan view + height)."""

    name: str
    centre: np.ndarray  # [x, y]
    half_length: float
    half_thickness: float
    yaw: float

    def corners(self) -> np.ndarray:
        return _rectangle(self.centre, self.half_length, self.half_thickness, self.yaw)


@dataclass
class Corridor:
    """A closed-circuit corridor given by its centre-line polygon and width."""

    loop: np.ndarray  # [N, 2] vertices, closed implicitly
    width: float

    def __post_init__(self):
        seg = np.roll(self.loop, -1, axis=0) - self.loop
        self.seg_len = np.linalg.norm(seg, axis=1)
        self.seg_dir = seg / self.seg_len[:, None]
        self.cum_len = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.length = float(self.cum_len[-1])

    def point(self, s: float, d: float = 0.0) -> tuple[np.ndarray, float]:
        """World (x, y) and heading at arc length ``s``, offset ``d`` to the left."""
        s = s % self.length
        i = int(np.searchsorted(self.cum_len, s, side="right") - 1)
        i = min(i, len(self.seg_len) - 1)
        direction = self.seg_dir[i]
        normal = np.array([-direction[1], direction[0]])
        xy = self.loop[i] + direction * (s - self.cum_len[i]) + normal * d
        return xy, math.atan2(direction[1], direction[0])

    def turn_cosines(self) -> np.ndarray:
        """Cosine of the turn at each vertex (1: straight on, -1: straight back)."""
        return np.einsum("ij,ij->i", np.roll(self.seg_dir, 1, axis=0), self.seg_dir)

    def side_polygons(self) -> tuple[np.ndarray, np.ndarray]:
        """Wall lines left and right of the centre line (mitred offsets)."""
        n = len(self.loop)
        normals = np.stack([-self.seg_dir[:, 1], self.seg_dir[:, 0]], axis=1)
        sides = []
        for sign in (+1.0, -1.0):
            verts = []
            for i in range(n):
                n_prev, n_next = normals[i - 1], normals[i]
                miter = (n_prev + n_next) / (1.0 + float(n_prev @ n_next))
                verts.append(self.loop[i] + sign * 0.5 * self.width * miter)
            sides.append(np.array(verts))
        return sides[0], sides[1]

    def wall_boxes(self, thickness: float = WALL_THICKNESS) -> list[WallBox]:
        """The wall boxes of the world: one per segment and side, inner face on the side line,
        and a square post at every vertex, outside both adjacent walls, closing outer corners."""
        left, right = self.side_polygons()
        boxes = []
        for side_name, poly, sign in (("left", left, +1.0), ("right", right, -1.0)):
            n = len(poly)
            outward = []
            for i in range(n):
                a, b = poly[i], poly[(i + 1) % n]
                seg = b - a
                length = float(np.linalg.norm(seg))
                direction = seg / length
                out = sign * np.array([-direction[1], direction[0]])
                outward.append(out)
                boxes.append(WallBox(f"wall_{side_name}_{i}", (a + b) / 2 + out * thickness / 2, length / 2,
                                     thickness / 2, math.atan2(direction[1], direction[0])))
            for i in range(n):
                post = poly[i] + (outward[i - 1] + outward[i]) * thickness / 2
                boxes.append(WallBox(f"wall_{side_name}_post_{i}", post, thickness / 2, thickness / 2,
                                     math.atan2(outward[i][1], outward[i][0])))
        return boxes

    def quads(self) -> list[np.ndarray]:
        """The corridor's floor area, one convex quadrilateral per segment (between the mitre lines)."""
        left, right = self.side_polygons()
        n = len(self.loop)
        return [np.array([right[i], right[(i + 1) % n], left[(i + 1) % n], left[i]]) for i in range(n)]

    def project(self, xy: np.ndarray) -> tuple[float, float]:
        """Arc length and lateral offset of a world point (nearest segment)."""
        best = (math.inf, 0.0, 0.0)
        for i in range(len(self.seg_len)):
            rel = xy - self.loop[i]
            t = float(np.clip(rel @ self.seg_dir[i], 0.0, self.seg_len[i]))
            foot = self.loop[i] + self.seg_dir[i] * t
            dist = float(np.linalg.norm(xy - foot))
            if dist < best[0]:
                normal = np.array([-self.seg_dir[i][1], self.seg_dir[i][0]])
                best = (dist, self.cum_len[i] + t, float(rel @ normal))
        return best[1], best[2]


@dataclass
class MapSpec:
    name: str
    height: float
    corridor: Corridor
    obstacles: list[Obstacle] = field(default_factory=list)
    starts: list[np.ndarray] = field(default_factory=list)  # [x, y, z, yaw]
    source: str = "<dict>"

    def bar_gaps(self, bar: Obstacle) -> tuple[float, float]:
        """Free height (m) below and above a bar: between the floor and its bottom, its top and the ceiling.

        A gap lower than the drone's hull is closed; a bar meant to be ducked
        under or climbed over should leave exactly one gap open.
        """
        if bar.kind != "bar":
            raise ValueError(f"bar_gaps needs a bar, got a {bar.kind}")
        half = bar.params["thickness"] / 2
        z = min(max(bar.params["z"], half), self.height - half)  # as the world builder clamps it
        return z - half, self.height - (z + half)


# ------------------------------------------------------------------ plane geometry


def _rectangle(centre, half_length, half_width, yaw) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[-half_length, -half_width], [half_length, -half_width], [half_length, half_width],
                      [-half_length, half_width]])
    return np.asarray(centre, float) + local @ np.array([[c, s], [-s, c]])


@dataclass
class Shape:
    """A plan-view footprint: a disc (``poly`` None) or a convex polygon, with its bounding box."""

    centre: np.ndarray
    radius: float = 0.0
    poly: np.ndarray | None = None

    def __post_init__(self):
        if self.poly is None:
            self.lo, self.hi = self.centre - self.radius, self.centre + self.radius
        else:
            self.lo, self.hi = self.poly.min(0), self.poly.max(0)


def _disc(centre, radius) -> Shape:
    return Shape(np.asarray(centre, float), float(radius))


def _polygon(poly) -> Shape:
    poly = np.asarray(poly, float)
    return Shape(poly.mean(0), 0.0, poly)


def _signed_distance(point: np.ndarray, poly: np.ndarray) -> float:
    """Distance from a point to a convex polygon's boundary, negative inside."""
    edges = np.roll(poly, -1, axis=0) - poly
    rel = point - poly
    lengths = np.maximum(np.einsum("ij,ij->i", edges, edges), 1e-24)
    t = np.clip(np.einsum("ij,ij->i", rel, edges) / lengths, 0.0, 1.0)
    dist = float(np.min(np.linalg.norm(rel - t[:, None] * edges, axis=1)))
    cross = edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]
    return -dist if (np.all(cross >= 0) or np.all(cross <= 0)) else dist


def _sat_depth(p: np.ndarray, q: np.ndarray) -> float:
    best = math.inf
    for poly in (p, q):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
        lengths = np.linalg.norm(normals, axis=1)
        normals = normals[lengths > 1e-12] / lengths[lengths > 1e-12, None]
        pp, qq = p @ normals.T, q @ normals.T
        depth = np.minimum(pp.max(0), qq.max(0)) - np.maximum(pp.min(0), qq.min(0))
        best = min(best, float(depth.min()))
    return best


def overlap_depth(a: Shape | np.ndarray, b: Shape | np.ndarray) -> float:
    """How far two footprints (discs or convex polygons) overlap, in m; <= 0: apart."""
    a = a if isinstance(a, Shape) else _polygon(a)
    b = b if isinstance(b, Shape) else _polygon(b)
    if a.poly is None and b.poly is None:
        return a.radius + b.radius - float(np.linalg.norm(a.centre - b.centre))
    if a.poly is None or b.poly is None:
        disc, poly = (a, b) if a.poly is None else (b, a)
        return disc.radius - _signed_distance(disc.centre, poly.poly)
    return _sat_depth(a.poly, b.poly)


def _boxes_overlap(lo_a, hi_a, lo_b, hi_b) -> np.ndarray:
    """Pairs of axis-aligned boxes (rows of a against rows of b) that overlap by more than TOUCH."""
    return np.all((np.minimum(hi_a[:, None], hi_b[None]) - np.maximum(lo_a[:, None], lo_b[None])) > TOUCH, axis=-1)


# ------------------------------------------------------------------ field checks


def _fail(source: str, where: str, why: str):
    raise MapError(f"{source}: field '{where}': {why}")


def _key(key) -> str:
    """A field name for a message: itself when it is a short string, else a short repr."""
    return key if isinstance(key, str) and len(key) <= 40 else short(key)


def _is_list(value) -> bool:
    return isinstance(value, Sequence) and not isinstance(value, (str, bytes))


def _number(source, where, value, positive=False, maximum=None):
    """A finite number (not a bool); ``positive``: > 0; ``maximum``: |value| <= maximum."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(source, where, f"expected a finite number, got {short(value)}")
    try:
        out = float(value)
    except OverflowError:
        out = math.inf
    if not math.isfinite(out):
        _fail(source, where, f"expected a finite number, got {short(value)}")
    if positive and out <= 0:
        _fail(source, where, f"must be > 0, got {short(value)}")
    if maximum is not None and abs(out) > maximum:
        _fail(source, where, f"must be at most {maximum:g} in magnitude, got {short(value)}")
    return out


def _point2(source, where, value):
    if not _is_list(value) or len(value) != 2:
        _fail(source, where, f"expected [x, y], got {short(value)}")
    return np.array([_number(source, f"{where}[{i}]", v, maximum=MAX_COORD) for i, v in enumerate(value)])


def _mapping(source, where, value, what):
    if not isinstance(value, Mapping):
        _fail(source, where, f"expected {what}, got {short(value)}")
    for key in value:
        if not isinstance(key, str):
            _fail(source, where, f"field names are strings, got the key {short(key)}")
    return value


def _list(source, where, value, what, limit, allow_empty=True):
    if not _is_list(value):
        _fail(source, where, f"expected {what}, got {short(value)}")
    if not allow_empty and not value:
        _fail(source, where, f"expected {what}, got an empty list")
    if len(value) > limit:
        _fail(source, where, f"at most {limit} entries, got {len(value)}")
    return list(value)


def parse_map(data: Any, source: str = "<dict>") -> MapSpec:
    """Validate a map dictionary (as loaded from YAML) into a :class:`MapSpec`, geometry included."""
    if not isinstance(data, Mapping):
        raise MapError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    known = {"name", "height", "corridor", "obstacles", "starts", "description"}
    for key in data:
        if not isinstance(key, str) or key not in known:
            _fail(source, _key(key), f"unknown field (known: {sorted(known)})")
    for key in ("name", "corridor", "starts"):
        if key not in data:
            _fail(source, key, "missing")
    name = data["name"]
    if not isinstance(name, str) or not name.strip():
        _fail(source, "name", f"expected a non-empty string, got {short(name)}")
    if len(name) > MAX_NAME:
        _fail(source, "name", f"at most {MAX_NAME} characters, got {len(name)}")
    if "description" in data and not isinstance(data["description"], (str, type(None))):
        _fail(source, "description", f"expected a string, got {short(data['description'])}")
    height = _number(source, "height", data.get("height", 3.0), positive=True, maximum=MAX_SIZE)

    cor = _mapping(source, "corridor", data["corridor"], "a mapping with 'loop' and 'width'")
    for key in cor:
        if key not in ("loop", "width"):
            _fail(source, f"corridor.{_key(key)}", "unknown field (known: ['loop', 'width'])")
    loop = cor.get("loop")
    if not _is_list(loop) or len(loop) < 3:
        _fail(source, "corridor.loop", f"expected a list of at least 3 [x, y] points, got {short(loop)}")
    if len(loop) > MAX_LOOP_POINTS:
        _fail(source, "corridor.loop", f"at most {MAX_LOOP_POINTS} points, got {len(loop)}")
    loop = np.stack([_point2(source, f"corridor.loop[{i}]", p) for i, p in enumerate(loop)])
    seg_len = np.linalg.norm(np.roll(loop, -1, 0) - loop, axis=1)
    if np.any(seg_len < MIN_SEGMENT):
        i = int(np.argmin(seg_len))
        _fail(source, "corridor.loop", f"repeated consecutive points: loop[{i}] and loop[{(i + 1) % len(loop)}] "
                                       f"are {seg_len[i]:.3g} m apart (at least {MIN_SEGMENT} m)")
    width = _number(source, "corridor.width", cor.get("width", 3.0), positive=True, maximum=MAX_SIZE)
    corridor = Corridor(loop, width)
    _check_corridor(source, corridor)

    obstacles = []
    raw_obstacles = data.get("obstacles")
    raw_obstacles = [] if raw_obstacles is None else _list(
        source, "obstacles", raw_obstacles, "a list of obstacles ({type: pillar, s: 5.0, ...})", MAX_OBSTACLES)
    for i, ob in enumerate(raw_obstacles):
        where = f"obstacles[{i}]"
        if not isinstance(ob, Mapping) or "type" not in ob:
            _fail(source, where, f"expected a mapping with a 'type', got {short(ob)}")
        _mapping(source, where, ob, "a mapping")
        kind = ob["type"]
        if not isinstance(kind, str) or kind not in OBSTACLE_FIELDS:
            _fail(source, f"{where}.type", f"unknown obstacle type {short(kind)} (known: {sorted(OBSTACLE_FIELDS)})")
        required, optional = OBSTACLE_FIELDS[kind]
        for key in ob:
            if key != "type" and key not in required and key not in optional and key not in PLACEMENT_FIELDS:
                _fail(source, f"{where}.{_key(key)}", f"unknown field for a {kind} (known: "
                                                f"{sorted({*required, *optional, *PLACEMENT_FIELDS})})")
        for key in required:
            if key not in ob:
                _fail(source, f"{where}.{key}", f"missing (required for a {kind})")
        params = dict(optional)
        for key in (*required, *optional):
            if key in ob:
                signed = key in SIGNED_FIELDS
                params[key] = _number(source, f"{where}.{key}", ob[key], positive=not signed,
                                      maximum=MAX_COORD if signed else MAX_SIZE)
        if "pos" in ob:
            if "s" in ob or "d" in ob:
                _fail(source, where, "give 'pos: [x, y]' or 's' (and 'd'), not both")
            xy = _point2(source, f"{where}.pos", ob["pos"])
            s, _ = corridor.project(xy)
            _, heading = corridor.point(s)
        elif "s" in ob:
            s = _number(source, f"{where}.s", ob["s"], maximum=MAX_COORD)
            d = _number(source, f"{where}.d", ob.get("d", 0.0), maximum=MAX_SIZE)
            xy, heading = corridor.point(s, d)
        else:
            _fail(source, where, "needs 'pos: [x, y]' or 's' (and optional 'd')")
        obstacles.append(Obstacle(kind, xy, heading, params))

    starts = []
    raw_starts = _list(source, "starts", data["starts"], "a non-empty list of start poses ({s: 1.0, z: 1.2})",
                       MAX_STARTS, allow_empty=False)
    for i, st in enumerate(raw_starts):
        where = f"starts[{i}]"
        if not isinstance(st, Mapping):
            _fail(source, where, f"expected a mapping with 's' or 'pos', got {short(st)}")
        _mapping(source, where, st, "a mapping")
        for key in st:
            if key not in ("s", "d", "pos", "z", "yaw"):
                _fail(source, f"{where}.{_key(key)}", "unknown field (known: s, d, pos, z, yaw)")
        if "pos" in st:
            if "s" in st or "d" in st:
                _fail(source, where, "give 'pos: [x, y]' or 's' (and 'd'), not both")
            xy = _point2(source, f"{where}.pos", st["pos"])
            _, heading = corridor.point(corridor.project(xy)[0])
        elif "s" in st:
            xy, heading = corridor.point(_number(source, f"{where}.s", st["s"], maximum=MAX_COORD),
                                         _number(source, f"{where}.d", st.get("d", 0.0), maximum=MAX_SIZE))
        else:
            _fail(source, where, "needs 'pos' or 's'")
        z = _number(source, f"{where}.z", st.get("z", 1.2), positive=True, maximum=MAX_SIZE)
        if not 0.1 <= z <= height - 0.1:
            _fail(source, f"{where}.z", f"start height {z} must leave the hull clear of floor and ceiling "
                                        f"(0.1 <= z <= {height - 0.1:g})")
        yaw = math.radians(_number(source, f"{where}.yaw", st["yaw"], maximum=MAX_COORD)) if "yaw" in st else heading
        starts.append(np.array([xy[0], xy[1], z, yaw]))
    spec = MapSpec(name, height, corridor, obstacles, starts, source)
    check_geometry(spec)
    return spec


# ------------------------------------------------------------------ geometry checks


def _check_corridor(source: str, corridor: Corridor):
    """The loop is a corridor: no turn back, walls that keep their direction, no part overlapping another."""
    loop, n = corridor.loop, len(corridor.loop)
    cos_turn = corridor.turn_cosines()
    for i in range(n):
        if cos_turn[i] < -1 + 1e-9:
            _fail(source, "corridor.loop", f"the loop turns back on itself at loop[{i}] = {loop[i].tolist()} "
                                           "(a 180-degree turn)")
    left, right = corridor.side_polygons()
    for side, poly in (("left", left), ("right", right)):
        for i in range(n):
            along = float((poly[(i + 1) % n] - poly[i]) @ corridor.seg_dir[i])
            if along <= MIN_SEGMENT:
                _fail(source, "corridor.loop",
                      f"the segment loop[{i}] -> loop[{(i + 1) % n}] ({corridor.seg_len[i]:.2f} m) is too short "
                      f"for the turns at its ends in a {corridor.width:g} m wide corridor: its {side} wall would be "
                      f"{along:.2f} m long (the wall folds back); lengthen it (the arms of a U-turn must be at "
                      f"least the width plus a {WALL_THICKNESS:g} m wall apart), turn less sharply or narrow the "
                      "corridor")
    # no part of the corridor overlaps another part, or a wall of another part
    quads = corridor.quads()
    boxes = corridor.wall_boxes()
    q_lo = np.array([q.min(0) for q in quads])
    q_hi = np.array([q.max(0) for q in quads])
    touching = _boxes_overlap(q_lo, q_hi, q_lo, q_hi)
    for i, j in zip(*np.nonzero(np.triu(touching, 2))):
        if (j - i) % n in (1, n - 1):  # neighbours share a mitre line
            continue
        if _sat_depth(quads[i], quads[j]) > TOUCH:
            _fail(source, "corridor.loop", f"the corridor overlaps itself: the segments from loop[{i}] and from "
                                           f"loop[{j}] cross or run closer than the corridor's width (the loop "
                                           "must be a simple closed circuit)")
    b_poly = [b.corners() for b in boxes]
    b_lo = np.array([p.min(0) for p in b_poly])
    b_hi = np.array([p.max(0) for p in b_poly])
    seg_of_box = [_box_segments(b.name, n) for b in boxes]
    for k, j in zip(*np.nonzero(_boxes_overlap(b_lo, b_hi, q_lo, q_hi))):
        if j in seg_of_box[k]:
            continue
        if _sat_depth(b_poly[k], quads[j]) > TOUCH:
            _fail(source, "corridor.loop", f"the corridor's parts are too close: the wall {boxes[k].name} reaches "
                                           f"into the corridor along the segment from loop[{j}] (parts of the "
                                           f"corridor must be at least the width plus the {WALL_THICKNESS:g} m "
                                           "wall apart)")


def _box_segments(name: str, n: int) -> set[int]:
    """The corridor segments a wall box belongs to (and may touch): its own and its neighbours."""
    i = int(name.rsplit("_", 1)[1])
    if "_post_" in name:  # a post at vertex i joins segments i - 1 and i
        return {(i - 2) % n, (i - 1) % n, i, (i + 1) % n}
    return {(i - 1) % n, i, (i + 1) % n}


def obstacle_footprint(ob: Obstacle, height: float, corridor_width: float) -> tuple[Shape, float, float]:
    """Plan-view footprint and (bottom, top) of an obstacle, as the world builder makes it."""
    p = ob.params
    if ob.kind == "pillar":
        return _disc(ob.xy, p["radius"]), 0.0, height
    if ob.kind == "cylinder":
        return _disc(ob.xy, p["radius"]), 0.0, min(p["height"], height)
    if ob.kind == "column":
        return _polygon(_rectangle(ob.xy, p["size"] / 2, p["size"] / 2, ob.heading)), 0.0, height
    if ob.kind == "panel":
        yaw = ob.heading + math.radians(p["yaw"])
        return _polygon(_rectangle(ob.xy, p["length"] / 2, p["thickness"] / 2, yaw)), 0.0, min(p["height"], height)
    if ob.kind == "human":  # arms reach 0.28 m from the axis of a 1.75 m person; head top at 1.73 m
        k = p["height"] / 1.75
        return _disc(ob.xy, 0.28 * k), 0.0, 1.73 * k
    if ob.kind == "bar":
        half = p["thickness"] / 2
        z = min(max(p["z"], half), height - half)
        return (_polygon(_rectangle(ob.xy, p["depth"] / 2, corridor_width / 2 + WALL_THICKNESS, ob.heading)),
                z - half, z + half)
    raise ValueError(f"unknown obstacle kind {ob.kind!r}")


def check_geometry(spec: MapSpec):
    """Obstacles and starts inside the corridor, clear of the walls and of each other; bars leave a passage."""
    src, cor, height = spec.source, spec.corridor, spec.height
    quads = np.array(cor.quads())  # [n, 4, 2]
    q_edges = np.roll(quads, -1, axis=1) - quads
    tol = 1e-9 * max(1.0, cor.width)
    boxes = [_polygon(b.corners()) for b in cor.wall_boxes()]
    box_lo = np.array([b.lo for b in boxes])
    box_hi = np.array([b.hi for b in boxes])

    def inside(xy) -> bool:
        rel = xy - quads
        cross = q_edges[..., 0] * rel[..., 1] - q_edges[..., 1] * rel[..., 0]
        return bool(np.any(np.all(cross >= -tol, axis=1) | np.all(cross <= tol, axis=1)))

    def hits_wall(shape) -> bool:
        near = np.nonzero(_boxes_overlap(shape.lo[None], shape.hi[None], box_lo, box_hi)[0])[0]
        return any(overlap_depth(shape, boxes[k]) > TOUCH for k in near)

    shapes = []
    for i, ob in enumerate(spec.obstacles):
        where = f"obstacles[{i}]"
        poly, bottom, top = obstacle_footprint(ob, height, cor.width)
        shapes.append((poly, bottom, top))
        if not inside(ob.xy):
            _fail(src, where, f"the {ob.kind} at {np.round(ob.xy, 2).tolist()} is outside the corridor")
        if ob.kind == "bar":
            _check_bar(spec, ob, where)
        elif hits_wall(poly):
            _fail(src, where, f"the {ob.kind} at {np.round(ob.xy, 2).tolist()} reaches into the corridor's wall "
                              f"(it must stand inside the {cor.width:g} m wide corridor)")
        if ob.kind == "human" and top > height + TOUCH:
            _fail(src, f"{where}.height", f"a {ob.params['height']:g} m person does not fit under the "
                                          f"{height:g} m ceiling")
    if shapes:
        lo = np.array([s[0].lo for s in shapes])
        hi = np.array([s[0].hi for s in shapes])
        near = np.triu(_boxes_overlap(lo, hi, lo, hi), 1)
        for i, j in zip(*np.nonzero(near)):
            (pi, bi, ti), (pj, bj, tj) = shapes[i], shapes[j]
            if min(ti, tj) - max(bi, bj) > TOUCH and overlap_depth(pi, pj) > TOUCH:
                _fail(src, f"obstacles[{j}]", f"the {spec.obstacles[j].kind} overlaps obstacles[{i}] (a "
                                              f"{spec.obstacles[i].kind}); obstacles must stand clear of each other")
    for i, (x, y, z, _yaw) in enumerate(spec.starts):
        where = f"starts[{i}]"
        xy = np.array([x, y])
        if not inside(xy):
            _fail(src, where, f"the start pose at {np.round(xy, 2).tolist()} is outside the corridor")
        drone = _disc(xy, DRONE_RADIUS)
        if hits_wall(drone):
            _fail(src, where, f"the drone at {np.round(xy, 2).tolist()} touches the corridor's wall (its hull "
                              f"reaches {DRONE_RADIUS:.2f} m from its centre)")
        for j, (poly, bottom, top) in enumerate(shapes):
            if np.any(drone.hi < poly.lo) or np.any(poly.hi < drone.lo):
                continue
            if min(top, z + DRONE_HALF_HEIGHT) - max(bottom, z - DRONE_HALF_HEIGHT) > 0 and \
                    overlap_depth(drone, poly) > 0:
                _fail(src, where, f"the drone at {np.round(xy, 2).tolist()}, z {z:g} m starts inside obstacles[{j}] "
                                  f"(a {spec.obstacles[j].kind})")


def _check_bar(spec: MapSpec, bar: Obstacle, where: str):
    p = bar.params
    if p["thickness"] >= spec.height:
        _fail(spec.source, f"{where}.thickness", f"a {p['thickness']:g} m thick bar under a {spec.height:g} m "
                                                 "ceiling closes the corridor")
    below, above = spec.bar_gaps(bar)
    if max(below, above) < MIN_PASSAGE - 1e-9:
        _fail(spec.source, where, f"the bar (z {p['z']:g} m, thickness {p['thickness']:g} m) leaves "
                                  f"{max(below, 0.0):.2f} m below it and {max(above, 0.0):.2f} m above it: no passage "
                                  f"of at least {MIN_PASSAGE:.2f} m (the {2 * DRONE_HALF_HEIGHT:.2f} m hull plus the "
                                  f"{BAR_CLEARANCE:g} m collision clearance above and below)")


# ------------------------------------------------------------------ files


class _Refused(yaml.YAMLError):
    """A YAML construct map files may not use."""

    def __init__(self, what: str, mark):
        super().__init__(f"{what} (line {mark.line + 1}, column {mark.column + 1})" if mark else what)


class MapLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` without anchors, aliases or merge keys, refusing duplicate keys.

    An alias repeats a node without repeating its text: a few hundred bytes of nested
    aliases expand to gigabytes ("billion laughs"). A map never needs one.
    """

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            raise _Refused(f"aliases (*{short(event.anchor)[1:-1]}) are not allowed in a map file", event.start_mark)
        if getattr(event, "anchor", None) is not None:
            raise _Refused(f"anchors (&{short(event.anchor)[1:-1]}) are not allowed in a map file", event.start_mark)
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    raise _Refused("merge keys (<<) are not allowed in a map file", key_node.start_mark)
                key = self.construct_object(key_node, deep=deep)
                try:
                    first = seen.get(key)
                except TypeError:
                    continue  # an unhashable key: SafeLoader names it
                if first is not None:
                    raise _Refused(f"duplicate key {short(key)} (first at line {first.line + 1})",
                                   key_node.start_mark)
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)


def read_map_file(path: str | Path) -> Any:
    """The YAML data of a map file, with every file-level check (see the module docstring)."""
    path = Path(path)
    if path.suffix.lower() not in (".yaml", ".yml"):
        raise MapError(f"map file {short(str(path))}: a map path must end in .yaml (or .yml)")
    if not path.exists():
        raise MapError(f"map file {path} does not exist")
    if path.is_dir():
        raise MapError(f"map file {path} is a directory, not a file")
    if not path.is_file():
        raise MapError(f"map file {path} is not a regular file")
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise MapError(f"map file {path} is {size} bytes; a map file may have at most {MAX_FILE_BYTES}")
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise MapError(f"map file {path} cannot be read: {err.strerror or err}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise MapError(f"map file {path} has more than {MAX_FILE_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise MapError(f"map file {path} is not UTF-8 text (byte 0x{raw[err.start]:02x} at offset {err.start})") \
            from None
    try:
        return yaml.load(text, Loader=MapLoader)  # noqa: S506 (MapLoader is a SafeLoader)
    except _Refused as err:
        raise MapError(f"{path}: {err}") from None
    except yaml.YAMLError as err:
        raise MapError(f"{path}: not valid YAML: {short(str(err))[1:-1] if len(str(err)) > 300 else err}") from None
    except RecursionError:
        raise MapError(f"{path}: not valid YAML: nested too deeply") from None
    except ValueError as err:  # e.g. an integer of more than 4300 digits
        raise MapError(f"{path}: not valid YAML: {short(str(err))}") from None


def available_maps() -> list[str]:
    return sorted(p.stem for p in MAPS_DIR.glob("*.yaml"))


def parse_seed(text: str) -> int:
    """The seed of ``procedural:<seed>``: decimal digits, 0 <= seed < 2**32."""
    seed = text.split(":", 1)[1]
    if not re.fullmatch(r"[0-9]{1,10}", seed) or int(seed) >= SEED_LIMIT:
        raise MapError(f"procedural map {short(text)}: the seed must be an integer 0 <= seed < 2**32, "
                       "e.g. 'procedural:7'")
    return int(seed)


def load_map(name_or_path: str | Path | dict | MapSpec) -> MapSpec:
    """Load a map by name (``train``, ``map_a`` ...), by file path (``*.yaml``), ``procedural:<seed>``,
    or from a mapping."""
    if isinstance(name_or_path, MapSpec):
        return name_or_path
    if isinstance(name_or_path, Mapping):
        return parse_map(name_or_path)
    if isinstance(name_or_path, Path):
        return parse_map(read_map_file(name_or_path), source=str(name_or_path))
    if not isinstance(name_or_path, str):
        raise MapError(f"a map is a name ({available_maps()}), a path ending in .yaml, 'procedural:<seed>' or a "
                       f"mapping; got {short(name_or_path)}")
    text = name_or_path
    if text.startswith("procedural:"):
        return parse_map(generate_map(parse_seed(text)), source=text)
    if text.lower().endswith((".yaml", ".yml")):
        return parse_map(read_map_file(text), source=text)
    path = MAPS_DIR / f"{text}.yaml"
    if not NAME_RE.fullmatch(text) or not path.is_file():
        raise MapError(f"unknown map {short(text)}; known maps: {available_maps()} "
                       "(or a path to a .yaml file, or 'procedural:<seed>')")
    return parse_map(read_map_file(path), source=str(path))
