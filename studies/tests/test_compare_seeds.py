"""studies/compare_seeds.py: per-seed means of trials.csv files and the ratio of two groups' seed means."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

import compare_seeds

ROOT = Path(__file__).resolve().parents[2]


def test_seed_comparison_groups_runs_and_counts_wins(tmp_path):
    rows = []
    tds = {"proposed_s0": [10, 30], "proposed_s1": [4, 6], "baseline_s0": [5, 5], "baseline_s1": [8, 12], "random": [1, 1]}
    for method, values in tds.items():
        rows += [{"map": "map_a", "method": method, "trial": i, "travel_distance": v} for i, v in enumerate(values)]
    path = tmp_path / "trials.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    table = compare_seeds.seed_means(list(csv.DictReader(open(path))))
    assert table["map_a"]["proposed"] == {0: 20.0, 1: 5.0} and table["map_a"]["baseline"] == {0: 5.0, 1: 10.0}
    assert "random" not in table["map_a"]  # not a <group>_s<seed> name
    text = compare_seeds.main([str(path), "--out", str(tmp_path / "seeds.md")])
    assert "| map_a | 1.67 | 1/2 |" in text  # (20 + 5) / 2 over (5 + 10) / 2; s0 wins, s1 loses
    # two seeds resample to {s0, s0} (ratio 4), {s1, s1} (0.5) or both (1.67): each extreme a quarter of the time
    assert "| map_a | 1.67 | 1/2 | 0.50-4.00 |" in text
    assert (tmp_path / "seeds.md").read_text() == text
    # a seed only one group has stays out of the ratio and the win count
    unpaired = [{"map": "map_a", "method": "proposed_s2", "trial": 0, "travel_distance": "1000"}]
    assert "| map_a | 1.67 | 1/2 |" in compare_seeds.render(compare_seeds.seed_means(list(csv.DictReader(open(path))) + unpaired))
    # any two groups: baseline over proposed is the inverse ratio, and s1 is now the win
    assert "| map_a | 0.60 | 1/2 |" in compare_seeds.main([str(path), "--pair", "baseline", "proposed"])
    # merging: "random" renamed into a run of its own group, and only the first trial of each run kept
    merged = compare_seeds.main([str(path), "--alias", "random=random_s7", "--trials", "1"])
    assert "| map_a | random | s7 1.0 |" in merged
    assert "| map_a | proposed | s0 10.0, s1 4.0 |" in merged
    # the same trial twice (a file given twice, or two files of one run) is named, not averaged in
    with pytest.raises(SystemExit, match="compare_seeds: map_a: proposed_s0 has trial 0 twice"):
        compare_seeds.main([str(path), str(path)])
    with pytest.raises(SystemExit, match=f"compare_seeds: cannot read {tmp_path / 'none.csv'}"):
        compare_seeds.main([str(tmp_path / "none.csv")])
    with pytest.raises(SystemExit, match="_s<seed>"):
        compare_seeds.seed_means([{"map": "map_a", "method": "random", "travel_distance": "1"}])
    # another column: flight time, where s1 is the proposed win; a column that is not there is named
    rows_t = [{"map": "map_a", "method": m, "trial": 0, "travel_distance": "1", "flight_time": t}
              for m, t in {"proposed_s0": "100", "proposed_s1": "900", "baseline_s0": "200", "baseline_s1": "300"}.items()]
    text_t = compare_seeds.render(compare_seeds.seed_means(rows_t, "flight_time"), metric="flight_time")
    assert "T per seed (s)" in text_t and "| map_a | 2.00 | 1/2 |" in text_t  # (100 + 900) / (200 + 300)
    with pytest.raises(SystemExit, match="'flightime' is not a column.*flight_time"):
        compare_seeds.seed_means(rows_t, "flightime")
    # the absolute net progress: a shuttle that ends 8 m behind its start counts as 8 m, not -8 m
    rows_p = [{"map": "map_a", "method": m, "trial": i, "net_progress": p}
              for m, ps in {"proposed_s0": ("-8", "4"), "baseline_s0": ("3", "-1")}.items() for i, p in enumerate(ps)]
    text_p = compare_seeds.render(compare_seeds.seed_means(rows_p, "abs_net_progress"), metric="abs_net_progress")
    assert "abs net progress per seed (m)" in text_p and "| map_a | proposed | s0 6.0 |" in text_p
    assert "| map_a | 3.00 | 1/1 |" in text_p  # 6 / 2
    with pytest.raises(SystemExit, match="derived: abs_net_progress"):
        compare_seeds.seed_means([{"map": "map_a", "method": "proposed_s0", "flight_time": "1"}], "abs_net_progress")


def test_seed_means_file_adds_runs_and_refuses_clashes(tmp_path):
    path = tmp_path / "trials.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["map", "method", "trial", "travel_distance"])
        w.writeheader()
        w.writerows([{"map": "map_a", "method": m, "trial": 0, "travel_distance": v}
                     for m, v in (("proposed_s0", 20), ("baseline_s0", 5))])
    means = tmp_path / "means.json"
    means.write_text(json.dumps({"metric": "travel_distance", "trials": 1,
                                 "means": {"map_a": {"proposed": {"1": 5}, "baseline": {"1": 10}}}}))
    text = compare_seeds.main([str(path), "--trials", "1", "--seed-means", str(means)])
    assert "| map_a | proposed | s0 20.0, s1 5.0 |" in text and "| map_a | 1.67 | 1/2 |" in text
    # the kept five-seed means reproduce the greedy ratios of round 7 (studies/journal.md)
    five = compare_seeds.main([str(ROOT / "docs" / "results" / "trials.csv"), "--alias", "proposed=mu01_s0",
                               "--alias", "baseline=baseline_s0", "--trials", "12", "--pair", "mu01", "baseline",
                               "--seed-means", str(ROOT / "studies" / "data" / "seeds" / "greedy_td_s1-4.json")])
    assert "| map_a | 0.96 | 3/5 |" in five and "| map_b | 1.26 | 4/5 |" in five and "| map_c | 1.78 | 4/5 |" in five
    with pytest.raises(SystemExit, match="already given"):
        compare_seeds.main([str(path), "--seed-means", str(means), "--seed-means", str(means)])
    with pytest.raises(SystemExit, match="not travel_distance over 12 trials"):
        compare_seeds.main([str(path), "--trials", "12", "--seed-means", str(means)])
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(SystemExit, match="not a seed-means file"):
        compare_seeds.main([str(path), "--seed-means", str(broken)])


def test_two_recipes_over_all_maps_resample_each_group_on_its_own():
    """--all-maps: per run the mean over the maps; --unpaired: the groups' own seeds, no pairing by seed number."""
    rows = []
    values = {("map_a", "old_s0"): 10, ("map_b", "old_s0"): 30, ("map_a", "old_s1"): 20, ("map_b", "old_s1"): 20,
              ("map_a", "new_s5"): 40, ("map_b", "new_s5"): 40, ("map_a", "new_s6"): 60, ("map_b", "new_s6"): 80,
              ("map_a", "new_s7"): 50}  # s7 flew only map_a: not in the all-maps row
    for (m, method), v in values.items():
        rows.append({"map": m, "method": method, "trial": "0", "travel_distance": str(v)})
    td = compare_seeds.with_all_maps(compare_seeds.seed_means(rows))
    assert td["all maps"]["old"] == {0: 20.0, 1: 20.0} and td["all maps"]["new"] == {5: 40.0, 6: 70.0}
    text = compare_seeds.render(td, "new", "old", unpaired=True)
    # all maps: (40 + 70) / 2 over 20; old has one value, so the interval spans new's resamples 40/20 .. 70/20
    assert "| all maps | 2.75 | 2 and 2 seeds | 2.00-3.50 |" in text
    assert "each group resampled on its own" in text
    paired = compare_seeds.render(td, "new", "old")
    assert "ratio of seed means" not in paired  # no seed number in common: no pairs, no ratio
