"""Procedural maps: a seed makes a new closed circuit with a chosen obstacle mix.

For testing on maps no agent has seen. The circuit is a random rectangle, or
an L or U shape, with obstacles spaced along the centre line away from corners.
"""

from __future__ import annotations

import numpy as np

# Bar templates shared with the shipped maps: a low bar stands on the floor
# (0-1.35 m, climb over), a high bar hangs from the 3.0 m ceiling (1.15-3.0 m,
# duck under), so each leaves exactly one passage (docs/interpretations.md).
LOW_BAR = {"z": 0.675, "thickness": 1.35}
HIGH_BAR = {"z": 2.075, "thickness": 1.85}

DEFAULT_MIX = {"pillar": 0.25, "low_bar": 0.2, "high_bar": 0.15, "human": 0.15, "panel": 0.1, "column": 0.1,
               "cylinder": 0.05}


def _loop(rng) -> list[list[float]]:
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
        pts = [[0, 0], [lx, 0], [lx, ly], [b, ly], [b, ly - depth], [a, ly - depth], [a, ly], [0, ly]]
    return [[round(x, 2), round(y, 2)] for x, y in pts]


def generate_map(seed: int, mix: dict[str, float] | None = None, spacing: float = 5.0, width: float = 3.0,
                 height: float = 3.0, n_starts: int = 4) -> dict:
    """A map dictionary (same schema as the YAML files) for ``seed``."""
    rng = np.random.default_rng(seed)
    mix = dict(mix or DEFAULT_MIX)
    kinds, probs = list(mix), np.array(list(mix.values()), dtype=float)
    probs /= probs.sum()
    loop = _loop(rng)
    pts = np.array(loop, dtype=float)
    seg = np.linalg.norm(np.roll(pts, -1, 0) - pts, axis=1)
    corners = np.concatenate([[0.0], np.cumsum(seg)])
    total = corners[-1]
    obstacles = []
    s = 4.0
    while s < total - 3.0:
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
