"""The committed checkpoints fly the committed Table I trials again (docs/results/trials.csv).

``recipes/evaluate.py`` flies 35 trials per map to a 1000 s cap (about 20 min); these tests fly the
same trials through the same code (``evaluate_job``) to a shorter cap, and check every trial that the
committed table says ended before it: same end, same flight time, same travel distance. A flight
that diverged anywhere before its end (a changed simulator, controller, camera, network or seed
stream) fails here.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from vertinav.eval.protocol import evaluate_job
from vertinav.policy import load_q_network

ROOT = Path(__file__).resolve().parent.parent
TRIALS_CSV = ROOT / "docs" / "results" / "trials.csv"
CHECKPOINTS = {"proposed": ROOT / "checkpoints" / "d3qn_proposed.pt",
               "baseline": ROOT / "checkpoints" / "d3qn_baseline.pt", "random": None}
PROTOCOL = {"seed": 1234, "start_noise": {"xy": 0.3, "z": 0.15, "yaw_deg": 15.0}}  # recipes/config/evaluate.yaml


def committed(method, map_name):
    with open(TRIALS_CSV, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["method"] == method and r["map"] == map_name]
    return {int(r["trial"]): r for r in rows}


def fly(method, map_name, trials, cap_s):
    path = CHECKPOINTS[method]
    info = load_q_network(path)[1] if path is not None else load_q_network(CHECKPOINTS["proposed"])[1]
    cfg = {**PROTOCOL, "jobs": 1, "threads": 1, "flight_time_cap": cap_s, "methods": {method: path},
           "record": {"trials": 0}, "epsilon": 0.0, "depth_noise": None, "disturbance": None}
    _, _, results, _, _ = evaluate_job((map_name, method, trials, cfg, info["image"], info["frames"], info["camera"]))
    return results


@pytest.mark.parametrize("method,map_name,trials,cap_s", [
    ("baseline", "map_c", 35, 50.0),  # 11 of its 35 committed trials end in a collision before 50 s
    ("random", "map_a", 35, 50.0),
    ("proposed", "map_c", 6, 330.0),  # trial 5 is the proposed agent's first collision: 187 m, 327.2 s
])
def test_committed_checkpoints_fly_the_committed_trials(method, map_name, trials, cap_s):
    table = committed(method, map_name)
    assert len(table) == 35
    results = fly(method, map_name, trials, cap_s)
    ended_before_cap = 0
    for i, got in enumerate(results):
        want = table[i]
        if float(want["flight_time"]) < cap_s:
            ended_before_cap += 1
            assert got["end"] == want["end"], f"trial {i}"
            assert got["flight_time"] == pytest.approx(float(want["flight_time"]), abs=1e-3), f"trial {i}"
            assert got["travel_distance"] == pytest.approx(float(want["travel_distance"]), abs=1e-3), f"trial {i}"
        else:  # still flying at the shorter cap, as in the committed trial
            assert got["end"] != "collision" and got["flight_time"] == pytest.approx(cap_s, abs=0.21), f"trial {i}"
    assert ended_before_cap >= 1
