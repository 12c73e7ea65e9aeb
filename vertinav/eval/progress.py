"""Progress along a closed circuit: what travel distance alone does not show.

TD (the paper's metric) counts every metre flown, so a drone that shuttles
between two bars, turning back in front of each, travels as far as one that
crosses them. Net progress along the corridor's centre line and the number of
bar crossings tell the two apart.
"""

from __future__ import annotations

import numpy as np


def circuit_progress(corridor, xy: np.ndarray, bar_s: list[float]) -> tuple[float, int]:
    """Net signed arc length flown along the centre line, and the number of bar crossings."""
    arc = np.array([corridor.project(p)[0] for p in xy])
    half = corridor.length / 2
    steps = (np.diff(arc) + half) % corridor.length - half  # shortest signed step across the wrap
    crossings = 0
    for a, d in zip(arc[:-1], steps):
        for b in bar_s:
            rel = (b - a + half) % corridor.length - half  # where the bar lies relative to the drone
            crossings += bool((0 < rel <= d) or (d <= rel < 0))
    return float(steps.sum()), crossings
