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


def turn_backs(corridor, xy: np.ndarray, min_back: float = 1.0) -> list[tuple[int, float]]:
    """Where a flight reverses its direction along the circuit: ``[(step, arc length), ...]``.

    A turn-back is the farthest point of a run in one direction, counted once the
    drone has come back ``min_back`` metres from it. The margin ignores the jitter
    of the nearest-segment projection where a drone cuts a corner, and hovering.
    """
    arc = np.array([corridor.project(p)[0] for p in xy])
    half = corridor.length / 2
    along = np.concatenate([[0.0], np.cumsum((np.diff(arc) + half) % corridor.length - half)])  # unwrapped
    flips, direction = [], 0
    hi = lo = along[0]
    hi_t = lo_t = 0
    for t, v in enumerate(along):
        if v > hi:
            hi, hi_t = v, t
        if v < lo:
            lo, lo_t = v, t
        if direction >= 0 and hi - v > min_back:
            if direction > 0:
                flips.append(hi_t)
            direction, lo, lo_t = -1, v, t
        elif direction <= 0 and v - lo > min_back:
            if direction < 0:
                flips.append(lo_t)
            direction, hi, hi_t = 1, v, t
    return [(int(t), float(arc[t])) for t in flips]
