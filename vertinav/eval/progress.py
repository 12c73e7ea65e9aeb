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


def turn_backs(corridor, xy: np.ndarray, min_step: float = 0.05) -> list[tuple[int, float]]:
    """Where a flight reverses its direction along the circuit: ``[(step, arc length), ...]``.

    Steps shorter than ``min_step`` (m) along the centre line (hovering, yawing in
    place) carry no direction and are skipped, so a turn on the spot counts once.
    """
    arc = np.array([corridor.project(p)[0] for p in xy])
    half = corridor.length / 2
    steps = (np.diff(arc) + half) % corridor.length - half
    moving = np.flatnonzero(np.abs(steps) > min_step)
    flips = moving[1:][np.diff(np.sign(steps[moving])) != 0]
    return [(int(i), float(arc[i])) for i in flips]
