"""Net progress along a circuit and bar crossings (vertinav.eval.progress)."""

from __future__ import annotations

import numpy as np
import pytest

from vertinav.envs.maps import load_map
from vertinav.eval.progress import circuit_progress


@pytest.fixture(scope="module")
def corridor():
    return load_map("map_a").corridor  # 112 m rectangle (0,0)-(36,0)-(36,20)-(0,20)


def _along(corridor, arcs):
    return np.array([corridor.point(s)[0] for s in arcs])


def test_one_lap_forward_crosses_every_bar(corridor):
    arcs = np.linspace(1.0, 1.0 + corridor.length, 600)
    progress, crossings = circuit_progress(corridor, _along(corridor, arcs), [12.0, 25.0, 47.0])
    assert progress == pytest.approx(corridor.length, rel=1e-3)
    assert crossings == 3


def test_shuttling_between_bars_makes_no_progress(corridor):
    there = np.linspace(13.0, 24.0, 100)
    arcs = np.concatenate([there, there[::-1], there, there[::-1]])  # 44 m flown, back where it started
    xy = _along(corridor, arcs)
    progress, crossings = circuit_progress(corridor, xy, [12.0, 25.0])
    assert abs(progress) < 1e-6
    assert crossings == 0
    assert np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)) > 40.0  # yet TD would be ~44 m


def test_backwards_across_the_wrap(corridor):
    arcs = np.linspace(3.0, -3.0, 50) % corridor.length  # flies backwards through s = 0
    progress, crossings = circuit_progress(corridor, _along(corridor, arcs), [1.0])
    assert progress == pytest.approx(-6.0, abs=1e-6)
    assert crossings == 1


def test_turn_backs_are_found_where_the_direction_flips(corridor):
    from vertinav.eval.progress import turn_backs

    there = np.linspace(13.0, 24.0, 100)
    hover = np.full(20, 24.0)  # yawing on the spot
    jitter = 24.0 - 0.3 * (np.arange(10) % 2)  # back and forth by 0.3 m: under the 1 m margin
    arcs = np.concatenate([there, hover, jitter, there[::-1], there])
    flips = turn_backs(corridor, _along(corridor, arcs))
    assert [s for _, s in flips] == pytest.approx([24.0, 13.0], abs=1e-6)
    assert [t for t, _ in flips] == [99, 229]  # the farthest points: end of the first run, end of the way back
    assert turn_backs(corridor, _along(corridor, np.linspace(1.0, 1.0 + corridor.length, 600))) == []
    # across the wrap: 108 -> 4 (through s = 0) and back to 108 turns once, at s = 4
    wrap = np.concatenate([np.linspace(108.0, 116.0, 40), np.linspace(116.0, 108.0, 40)]) % corridor.length
    assert [s for _, s in turn_backs(corridor, _along(corridor, wrap))] == pytest.approx([4.0], abs=1e-6)
