"""Map files: closed-circuit corridors with named obstacle parts (paper §V-A, Figs. 3-4).

A map is a YAML file::

    name: map_a
    height: 3.0                  # ceiling height (m)
    corridor:
      loop: [[0, 0], [24, 0], [24, 12], [0, 12]]   # centre line of a closed circuit (m)
      width: 3.0
    obstacles:
      - {type: pillar, s: 6.0, d: 0.8, radius: 0.25}   # s: arc length on the loop, d: lateral offset (left +)
      - {type: bar, s: 12.0, z: 0.7, thickness: 0.6}   # horizontal bar across the corridor
      - {type: human, pos: [20.0, 0.5]}                  # or world coordinates
    starts:
      - {s: 1.0, d: 0.0, z: 1.2}                         # yaw defaults to the loop direction

Obstacles are placed either with ``pos: [x, y]`` (world) or with ``s``/``d``
(corridor coordinates), so maps stay valid when a corridor is edited. Every
malformed field raises :class:`MapError` naming the file and the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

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


class MapError(ValueError):
    """A map file or map dictionary is malformed."""


@dataclass
class Obstacle:
    kind: str
    xy: np.ndarray  # world position of the obstacle's footprint centre
    heading: float  # corridor direction at the obstacle (rad), used by bars
    params: dict[str, Any]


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


def _fail(source: str, where: str, why: str):
    raise MapError(f"{source}: field '{where}': {why}")


def _number(source, where, value, positive=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _fail(source, where, f"expected a finite number, got {value!r}")
    if positive and value <= 0:
        _fail(source, where, f"must be > 0, got {value!r}")
    return float(value)


def _point2(source, where, value):
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        _fail(source, where, f"expected [x, y], got {value!r}")
    return np.array([_number(source, f"{where}[{i}]", v) for i, v in enumerate(value)])


def parse_map(data: Any, source: str = "<dict>") -> MapSpec:
    """Validate a map dictionary (as loaded from YAML) into a :class:`MapSpec`."""
    if not isinstance(data, dict):
        raise MapError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    known = {"name", "height", "corridor", "obstacles", "starts", "description"}
    for key in data:
        if key not in known:
            _fail(source, key, f"unknown field (known: {sorted(known)})")
    for key in ("name", "corridor", "starts"):
        if key not in data:
            _fail(source, key, "missing")
    height = _number(source, "height", data.get("height", 3.0), positive=True)

    cor = data["corridor"]
    if not isinstance(cor, dict):
        _fail(source, "corridor", "expected a mapping with 'loop' and 'width'")
    for key in cor:
        if key not in ("loop", "width"):
            _fail(source, f"corridor.{key}", "unknown field (known: ['loop', 'width'])")
    loop = cor.get("loop")
    if not isinstance(loop, list) or len(loop) < 3:
        _fail(source, "corridor.loop", "expected a list of at least 3 [x, y] points")
    loop = np.stack([_point2(source, f"corridor.loop[{i}]", p) for i, p in enumerate(loop)])
    if np.any(np.linalg.norm(np.roll(loop, -1, 0) - loop, axis=1) < 1e-6):
        _fail(source, "corridor.loop", "repeated consecutive points")
    width = _number(source, "corridor.width", cor.get("width", 3.0), positive=True)
    corridor = Corridor(loop, width)

    obstacles = []
    for i, ob in enumerate(data.get("obstacles") or []):
        where = f"obstacles[{i}]"
        if not isinstance(ob, dict) or "type" not in ob:
            _fail(source, where, "expected a mapping with a 'type'")
        kind = ob["type"]
        if kind not in OBSTACLE_FIELDS:
            _fail(source, f"{where}.type", f"unknown obstacle type {kind!r} (known: {sorted(OBSTACLE_FIELDS)})")
        required, optional = OBSTACLE_FIELDS[kind]
        for key in ob:
            if key != "type" and key not in required and key not in optional and key not in PLACEMENT_FIELDS:
                _fail(source, f"{where}.{key}", f"unknown field for a {kind}")
        for key in required:
            if key not in ob:
                _fail(source, f"{where}.{key}", f"missing (required for a {kind})")
        params = dict(optional)
        for key in (*required, *optional):
            if key in ob:
                params[key] = _number(source, f"{where}.{key}", ob[key], positive=key not in ("z", "yaw"))
        if "pos" in ob:
            xy = _point2(source, f"{where}.pos", ob["pos"])
            s, _ = corridor.project(xy)
            _, heading = corridor.point(s)
        elif "s" in ob:
            s = _number(source, f"{where}.s", ob["s"])
            d = _number(source, f"{where}.d", ob.get("d", 0.0))
            xy, heading = corridor.point(s, d)
        else:
            _fail(source, where, "needs 'pos: [x, y]' or 's' (and optional 'd')")
        obstacles.append(Obstacle(kind, xy, heading, params))

    starts = []
    if not isinstance(data["starts"], list) or not data["starts"]:
        _fail(source, "starts", "expected a non-empty list")
    for i, st in enumerate(data["starts"]):
        where = f"starts[{i}]"
        if not isinstance(st, dict):
            _fail(source, where, "expected a mapping with 's' or 'pos'")
        for key in st:
            if key not in ("s", "d", "pos", "z", "yaw"):
                _fail(source, f"{where}.{key}", "unknown field (known: s, d, pos, z, yaw)")
        if "pos" in st:
            xy = _point2(source, f"{where}.pos", st["pos"])
            _, heading = corridor.point(corridor.project(xy)[0])
        elif "s" in st:
            xy, heading = corridor.point(_number(source, f"{where}.s", st["s"]),
                                         _number(source, f"{where}.d", st.get("d", 0.0)))
        else:
            _fail(source, where, "needs 'pos' or 's'")
        z = _number(source, f"{where}.z", st.get("z", 1.2), positive=True)
        if not 0.1 <= z <= height - 0.1:
            _fail(source, f"{where}.z", f"start height {z} must leave the hull clear of floor and ceiling "
                                        f"(0.1 <= z <= {height - 0.1:g})")
        yaw = math.radians(_number(source, f"{where}.yaw", st["yaw"])) if "yaw" in st else heading
        starts.append(np.array([xy[0], xy[1], z, yaw]))
    name = data["name"]
    if not isinstance(name, str):
        _fail(source, "name", "expected a string")
    return MapSpec(name, height, corridor, obstacles, starts, source)


def available_maps() -> list[str]:
    return sorted(p.stem for p in MAPS_DIR.glob("*.yaml"))


def load_map(name_or_path: str | Path | dict) -> MapSpec:
    """Load a map by name (``train``, ``map_a`` ...), by file path, or from a dict."""
    if isinstance(name_or_path, MapSpec):
        return name_or_path
    if isinstance(name_or_path, dict):
        return parse_map(name_or_path)
    text = str(name_or_path)
    if text.startswith("procedural:"):
        from vertinav.envs.procedural import generate_map

        seed = text.split(":", 1)[1]
        if not seed.lstrip("-").isdigit():
            raise MapError(f"procedural map {text!r}: the seed must be an integer, e.g. 'procedural:7'")
        return parse_map(generate_map(int(seed)), source=text)
    path = Path(text)
    if not path.suffix:
        path = MAPS_DIR / f"{text}.yaml"
        if not path.exists():
            raise MapError(
                f"unknown map {text!r}; known maps: {available_maps()} "
                "(or a path to a .yaml file, or 'procedural:<seed>')"
            )
    if not path.exists():
        raise MapError(f"map file {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise MapError(f"{path}: not valid YAML: {err}") from err
    return parse_map(data, source=str(path))
