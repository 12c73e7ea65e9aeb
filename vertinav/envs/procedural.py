"""Procedural maps: a seed makes a new closed circuit with a chosen obstacle mix.

For testing on maps no agent has seen. The circuit is a random rectangle, or
an L or U shape, with obstacles spaced along the centre line away from corners.
A U's notch is at least the corridor's width plus a wall wide, so its two arms
never overlap (the draws of every seed whose notch was wide enough are unchanged).
"""

from __future__ import annotations

import math

import numpy as np

from vertinav.checks import short
from vertinav.envs.map_limits import MAX_OBSTACLES, MAX_SIZE, MAX_STARTS, SEED_LIMIT, WALL_THICKNESS, MapError

# Bar templates shared with the shipped maps: a low bar stands on the floor
# (0-1.35 m, climb over), a high bar hangs from the 3.0 m ceiling (1.15-3.0 m,
# duck under), so each leaves exactly one passage (docs/interpretations.md).
LOW_BAR = {"z": 0.675, "thickness": 1.35}
HIGH_BAR = {"z": 2.075, "thickness": 1.85}

DEFAULT_MIX = {"pillar": 0.25, "low_bar": 0.2, "high_bar": 0.15, "human": 0.15, "panel": 0.1, "column": 0.1,
               "cylinder": 0.05}


def _loop(rng, min_notch: float = 3.0 + WALL_THICKNESS) -> list[list[float]]:
    lx, ly = float(rng.uniform(22, 36)), float(rng.uniform(12, 22))
    shape = rng.choice(["rect", "L", "U"])
    if shape == "rect":
        pts = [[0, 0], [lx, 0], [lx, ly], [0, ly]]
    elif shape == "L":
        cx, cy = float(rng.uniform(0.45, 0.65)) * lx, float(rng.uniform(0.45, 0.6)) * ly
        pts = [[0, 0], [lx, 0], [lx, cy], [cx, cy], [cx, ly], [0, ly]]
    else:
        a, b = float(rng.uniform(0.35, 0.45)) * lx, float(rng.uniform(0.55, 0.65)) * lx
        depth = float(rng.uniform(0.4, 0.55)) * ly
        if b - a < min_notch:  # the arms of the U would overlap: widen the notch about its centre
            c = (a + b) / 2
            a, b = c - min_notch / 2 - 0.01, c + min_notch / 2 + 0.01
        pts = [[0, 0], [lx, 0], [lx, ly], [b, ly], [b, ly - depth], [a, ly - depth], [a, ly], [0, ly]]
    return [[round(x, 2), round(y, 2)] for x, y in pts]


def generate_map(seed: int, mix: dict[str, float] | None = None, spacing: float = 5.0, width: float = 3.0,
                 height: float = 3.0, n_starts: int = 4) -> dict:
    """A map dictionary (same schema as the YAML files) for ``seed`` (0 <= seed < 2**32).

    ``mix``: weights of the obstacle kinds (keys of ``DEFAULT_MIX``); ``spacing``: mean
    distance between obstacles along the centre line (m). Bad arguments raise ``MapError``.
    """
    where = f"procedural map {short(seed)}"
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < SEED_LIMIT:
        raise MapError(f"{where}: the seed must be an integer 0 <= seed < 2**32")
    mix = dict(DEFAULT_MIX if mix is None else mix)
    for kind, weight in mix.items():
        if kind not in DEFAULT_MIX:
            raise MapError(f"{where}: unknown obstacle kind {short(kind)} in mix (known: {sorted(DEFAULT_MIX)})")
        if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not math.isfinite(weight) \
                or weight < 0:
            raise MapError(f"{where}: mix[{kind}] must be a finite weight >= 0, got {short(weight)}")
    if not mix or sum(mix.values()) <= 0:
        raise MapError(f"{where}: mix needs at least one kind with a weight > 0")
    for name, value, lo, hi in (("spacing", spacing, 0.5, MAX_SIZE), ("width", width, 1.0, 20.0),
                                ("height", height, 1.0, MAX_SIZE)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= value <= hi:
            raise MapError(f"{where}: {name} must be a number in [{lo:g}, {hi:g}] m, got {short(value)}")
    if isinstance(n_starts, bool) or not isinstance(n_starts, int) or not 1 <= n_starts <= MAX_STARTS:
        raise MapError(f"{where}: n_starts must be an integer in [1, {MAX_STARTS}], got {short(n_starts)}")
    rng = np.random.default_rng(seed)
    kinds, probs = list(mix), np.array(list(mix.values()), dtype=float)
    probs /= probs.sum()
    loop = _loop(rng, width + WALL_THICKNESS)
    pts = np.array(loop, dtype=float)
    seg = np.linalg.norm(np.roll(pts, -1, 0) - pts, axis=1)
    corners = np.concatenate([[0.0], np.cumsum(seg)])
    total = corners[-1]
    obstacles = []
    s = 4.0
    while s < total - 3.0 and len(obstacles) <= MAX_OBSTACLES:
        if np.min(np.abs(corners - s)) > 2.5:
            kind = str(rng.choice(kinds, p=probs))
            d = round(float(rng.uniform(-0.8, 0.8)), 2)
            if kind == "low_bar":
                obstacles.append({"type": "bar", "s": round(s, 2), **LOW_BAR})
            elif kind == "high_bar":
                obstacles.append({"type": "bar", "s": round(s, 2), **HIGH_BAR})
            elif kind == "panel":
                obstacles.append({"type": "panel", "s": round(s, 2), "d": 0.8 if d > 0 else -0.8, "length": 1.4,
                                  "yaw": 90})
            else:
                obstacles.append({"type": kind, "s": round(s, 2), "d": d})
        s += spacing * float(rng.uniform(0.8, 1.3))
    # starts halfway between obstacles where possible, away from corners
    free = [t for t in np.linspace(1.0, total - 2.0, 60)
            if np.min(np.abs(corners - t)) > 2.0 and all(abs(t - o["s"]) > 2.0 for o in obstacles)]
    idx = np.linspace(0, len(free) - 1, n_starts).round().astype(int) if free else []
    starts = [{"s": round(float(free[i]), 2), "z": 1.2} for i in idx] or [{"s": 1.0, "z": 1.2}]
    return {"name": f"procedural_{seed}", "height": height, "corridor": {"loop": loop, "width": width},
            "obstacles": obstacles, "starts": starts}
