"""Snapshot selection on validation maps (vertinav.eval.selection, recipes/select_checkpoint.py)."""

from __future__ import annotations

import importlib.util
import csv
import json
import shutil
from pathlib import Path

import pytest
import torch

from vertinav.eval.selection import run_snapshots, select_snapshot, validate_policy
from vertinav.training.checkpoint import CheckpointError, load_checkpoint

ROOT = Path(__file__).resolve().parent.parent
PROPOSED, BASELINE = ROOT / "checkpoints" / "d3qn_proposed.pt", ROOT / "checkpoints" / "d3qn_baseline.pt"
FAST = {"maps": ("train",), "trials": 2, "cap_s": 6.0}


@pytest.fixture
def run_dir(tmp_path):
    snaps = tmp_path / "run" / "snapshots"
    snaps.mkdir(parents=True)
    shutil.copy(BASELINE, snaps / "frames_0000100.pt")
    shutil.copy(PROPOSED, snaps / "frames_0000200.pt")
    shutil.copy(PROPOSED, snaps / "frames_0000300.pt")  # the same weights as 200: a tie
    (snaps / "notes.txt").write_text("not a snapshot")
    return tmp_path / "run"


def test_snapshots_are_listed_in_frame_order_and_filtered(run_dir):
    assert [f for f, _ in run_snapshots(run_dir)] == [100, 200, 300]
    assert [f for f, _ in run_snapshots(run_dir, min_frames=200)] == [200, 300]
    with pytest.raises(CheckpointError, match="no frames_"):
        run_snapshots(run_dir.parent)


def test_best_mean_td_wins_and_ties_go_to_the_later_snapshot(run_dir):
    result = select_snapshot(run_dir, **FAST)
    scores = {s["frames"]: s for s in result["scores"]}
    assert scores[200]["td_mean"] == scores[300]["td_mean"]  # same weights, same seeded trials
    best = max(s["td_mean"] for s in result["scores"])
    assert result["scores"][[s["path"] for s in result["scores"]].index(result["best"])]["td_mean"] == best
    tied = select_snapshot(run_dir, min_frames=200, **FAST)  # only the two identical snapshots
    assert tied["best_frames"] == 300
    for s in result["scores"]:
        assert s["maps"]["train"]["collisions"] <= 2
        assert s["net_progress_mean"] <= 1.5 * s["td_mean"] + 0.5  # centre-line arc vs path: see test_evaluation


def test_validation_is_deterministic_and_refuses_test_maps():
    a = validate_policy(PROPOSED, **FAST)
    b = validate_policy(PROPOSED, **FAST)
    assert a == b and a["td_mean"] > 0
    with pytest.raises(ValueError, match="map_a"):
        validate_policy(PROPOSED, maps=("train", "map_a"))
    with pytest.raises(ValueError, match="procedural:90002"):
        validate_policy(PROPOSED, maps=("procedural:90002",))


def test_recipe_writes_selection_and_exports_the_winner(run_dir, tmp_path):
    spec = importlib.util.spec_from_file_location("select_recipe", ROOT / "recipes" / "select_checkpoint.py")
    recipe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(recipe)
    dst = tmp_path / "selected.pt"
    result = recipe.main([str(run_dir), "--maps", "train", "--trials", "2", "--cap", "6", "--min-frames", "200",
                          "--export", str(dst)])
    saved = json.loads((run_dir / "selection.json").read_text())
    assert saved["best"] == result["best"] and saved["settings"]["min_frames"] == 200
    assert {s["frames"] for s in saved["scores"]} == {200, 300}
    exported, winner = load_checkpoint(dst), load_checkpoint(result["best"])
    assert "selected from" in exported["note"]
    for k, v in winner["model"].items():
        torch.testing.assert_close(exported["model"][k], v)


def test_seed_comparison_groups_runs_and_counts_wins(tmp_path):
    spec = importlib.util.spec_from_file_location("compare_seeds", ROOT / "recipes" / "compare_seeds.py")
    recipe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(recipe)
    rows = []
    tds = {"proposed_s0": [10, 30], "proposed_s1": [4, 6], "baseline_s0": [5, 5], "baseline_s1": [8, 12], "random": [1, 1]}
    for method, values in tds.items():
        rows += [{"map": "map_a", "method": method, "trial": i, "travel_distance": v} for i, v in enumerate(values)]
    path = tmp_path / "trials.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    table = recipe.seed_table(list(csv.DictReader(open(path))))
    assert table["map_a"]["proposed"] == {0: 20.0, 1: 5.0} and table["map_a"]["baseline"] == {0: 5.0, 1: 10.0}
    assert "random" not in table["map_a"]  # not a <group>_s<seed> name
    text = recipe.main([str(path), "--out", str(tmp_path / "seeds.md")])
    assert "| map_a | 1.67 | 1/2 |" in text  # (20 + 5) / 2 over (5 + 10) / 2; s0 wins, s1 loses
    # two seeds resample to {s0, s0} (ratio 4), {s1, s1} (0.5) or both (1.67): each extreme a quarter of the time
    assert "| map_a | 1.67 | 1/2 | 0.50-4.00 |" in text
    assert (tmp_path / "seeds.md").read_text() == text
    # a seed only one group has stays out of the ratio and the win count
    unpaired = [{"map": "map_a", "method": "proposed_s2", "trial": 0, "travel_distance": "1000"}]
    assert "| map_a | 1.67 | 1/2 |" in recipe.render(recipe.seed_table(list(csv.DictReader(open(path))) + unpaired))
    # any two groups: baseline over proposed is the inverse ratio, and s1 is now the win
    assert "| map_a | 0.60 | 1/2 |" in recipe.main([str(path), "--pair", "baseline", "proposed"])
    # merging: "random" renamed into a run of its own group, and only the first trial of each run kept
    merged = recipe.main([str(path), str(path), "--alias", "random=random_s7", "--trials", "1"])
    assert "| map_a | random | s7 1.0 |" in merged
    assert "| map_a | proposed | s0 10.0, s1 4.0 |" in merged
    with pytest.raises(SystemExit, match="_s<seed>"):
        recipe.seed_table([{"map": "map_a", "method": "random", "travel_distance": "1"}])
    # another column: flight time, where s1 is the proposed win; a column that is not there is named
    rows_t = [{"map": "map_a", "method": m, "trial": 0, "travel_distance": "1", "flight_time": t}
              for m, t in {"proposed_s0": "100", "proposed_s1": "900", "baseline_s0": "200", "baseline_s1": "300"}.items()]
    text_t = recipe.render(recipe.seed_table(rows_t, "flight_time"), metric="flight_time")
    assert "T per seed (s)" in text_t and "| map_a | 2.00 | 1/2 |" in text_t  # (100 + 900) / (200 + 300)
    with pytest.raises(SystemExit, match="'flightime' is not a column.*flight_time"):
        recipe.seed_table(rows_t, "flightime")
    # the absolute net progress: a shuttle that ends 8 m behind its start counts as 8 m, not -8 m
    rows_p = [{"map": "map_a", "method": m, "trial": i, "net_progress": p}
              for m, ps in {"proposed_s0": ("-8", "4"), "baseline_s0": ("3", "-1")}.items() for i, p in enumerate(ps)]
    text_p = recipe.render(recipe.seed_table(rows_p, "abs_net_progress"), metric="abs_net_progress")
    assert "abs net progress per seed (m)" in text_p and "| map_a | proposed | s0 6.0 |" in text_p
    assert "| map_a | 3.00 | 1/1 |" in text_p  # 6 / 2
    with pytest.raises(SystemExit, match="derived: abs_net_progress"):
        recipe.seed_table([{"map": "map_a", "method": "proposed_s0", "flight_time": "1"}], "abs_net_progress")


def test_seed_means_file_adds_runs_and_refuses_clashes(tmp_path):
    spec = importlib.util.spec_from_file_location("compare_seeds", ROOT / "recipes" / "compare_seeds.py")
    recipe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(recipe)
    path = tmp_path / "trials.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["map", "method", "trial", "travel_distance"])
        w.writeheader()
        w.writerows([{"map": "map_a", "method": m, "trial": 0, "travel_distance": v}
                     for m, v in (("proposed_s0", 20), ("baseline_s0", 5))])
    means = tmp_path / "means.json"
    means.write_text(json.dumps({"metric": "travel_distance", "trials": 1,
                                 "means": {"map_a": {"proposed": {"1": 5}, "baseline": {"1": 10}}}}))
    text = recipe.main([str(path), "--trials", "1", "--seed-means", str(means)])
    assert "| map_a | proposed | s0 20.0, s1 5.0 |" in text and "| map_a | 1.67 | 1/2 |" in text
    # the committed five-seed means reproduce the session-7 greedy ratios
    five = recipe.main([str(ROOT / "docs" / "results" / "trials.csv"), "--alias", "proposed=mu01_s0",
                        "--alias", "baseline=baseline_s0", "--trials", "12", "--pair", "mu01", "baseline",
                        "--seed-means", str(ROOT / "docs" / "results" / "seeds" / "greedy_td_s1-4.json")])
    assert "| map_a | 0.96 | 3/5 |" in five and "| map_b | 1.26 | 4/5 |" in five and "| map_c | 1.78 | 4/5 |" in five
    with pytest.raises(SystemExit, match="already given"):
        recipe.main([str(path), "--seed-means", str(means), "--seed-means", str(means)])
    with pytest.raises(SystemExit, match="not travel_distance over 12 trials"):
        recipe.main([str(path), "--trials", "12", "--seed-means", str(means)])
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(SystemExit, match="not a seed-means file"):
        recipe.main([str(path), "--seed-means", str(broken)])
