"""The kept trials in docs/results/seeds/ agree with the figures the report quotes.

Seed pairs 1-3 were trained again in later sessions; their greedy trials must give
the per-seed means of the session-7 table (kept in greedy_td_s1-4.json), which is
the claim "a 150k-frame run is a function of its seed" in docs/results.md.
"""

import csv
import json
from collections import defaultdict
from pathlib import Path

import pytest

SEEDS = Path(__file__).resolve().parents[1] / "docs" / "results" / "seeds"


def seed_means(path, trials=12):
    totals = defaultdict(list)
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            if int(row["trial"]) < trials:
                totals[(row["map"], row["method"])].append(float(row["travel_distance"]))
    return {key: sum(v) / len(v) for key, v in totals.items()}


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_retrained_seed_pairs_reproduce_the_session7_means(seed):
    quoted = json.loads((SEEDS / "greedy_td_s1-4.json").read_text())["means"]
    measured = seed_means(SEEDS / f"greedy_s{seed}.csv")
    for map_name, groups in quoted.items():
        for group, per_seed in groups.items():
            got = measured[(map_name, f"{group}_s{seed}")]
            assert round(got, 1) == per_seed[str(seed)], (map_name, group, got)
