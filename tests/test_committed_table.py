"""The committed checkpoints fly the committed Table I trials again (docs/results/trials.csv).

``recipes/evaluate.py`` flies 35 trials per map to a 1000 s cap (about 20 min); these tests fly the
same trials through the same code (``vertinav.eval.reflight``) to a shorter cap, and check every trial that the
committed table says ended before it: same end, same flight time, same travel distance. A flight
that diverged anywhere before its end (a changed simulator, controller, camera, network or seed
stream) fails here.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from vertinav.eval.reflight import kept_trials, refly, reflight_mismatches

ROOT = Path(__file__).resolve().parent.parent
TRIALS_CSV = ROOT / "docs" / "results" / "trials.csv"
CHECKPOINTS = {"proposed": ROOT / "checkpoints" / "d3qn_proposed.pt",
               "baseline": ROOT / "checkpoints" / "d3qn_baseline.pt", "random": None}


@pytest.mark.parametrize("method,map_name,trials,cap_s,ended", [
    ("baseline", "map_c", 35, 50.0, 13),  # 13 of its 35 committed trials end in a collision before 50 s
    ("random", "map_a", 35, 50.0, 32),
    ("proposed", "map_c", 6, 330.0, 1),  # trial 5 is the proposed agent's first collision: 187 m, 327.2 s
])
def test_committed_checkpoints_fly_the_committed_trials(method, map_name, trials, cap_s, ended):
    table = kept_trials(TRIALS_CSV, method, map_name)
    assert len(table) == 35
    results = refly(CHECKPOINTS[method], method, map_name, trials, cap_s, image_from=CHECKPOINTS["proposed"])
    assert len(results) == trials
    assert reflight_mismatches(results, table, cap_s) == ([], ended)
