"""The tuning protocol of Table I (vertinav/eval/tuning.py, docs/table1_protocol.md) and its fresh test maps."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from vertinav.eval.splits import FRESH_TEST_MAPS, check_role, check_validation_maps, fresh_test_seeds
from vertinav.eval.tuning import (CANDIDATES, REWARDS, SEEDS, behaviour, overrides, render_behaviour, reward_recipe, run_name,
                                  tuning_block, tuning_tables)

ROOT = Path(__file__).resolve().parents[1]
MAPS = ("procedural:80001", "procedural:80002", "procedural:80003")


def rows_for(scores: dict, trials: int = 2) -> list[dict]:
    """Validation trial rows: (reward, candidate) -> per-seed (net progress, TD) of every trial on every map."""
    out = []
    for (reward, cand), per_seed in scores.items():
        for seed, (progress, td) in zip(SEEDS, per_seed):
            for m in MAPS:
                for t in range(trials):
                    out.append({"map": m, "method": run_name(reward, cand, seed), "trial": t,
                                "travel_distance": td, "flight_time": 200.0, "end": "time cap",
                                "net_progress": -progress if t % 2 else progress,  # either direction counts
                                "bars_crossed": 1, "n_forward": 3, "n_turn": 1, "n_climb": 0, "n_descend": 0})
    return out


def full_grid(special: dict | None = None) -> dict:
    scores = {(r, c): [(10.0, 20.0)] * len(SEEDS) for r in REWARDS for c in CANDIDATES}
    scores.update(special or {})
    return scores


def test_the_grid_is_the_same_for_every_reward_and_has_at_least_three_candidates():
    assert set(REWARDS) == {"baseline", "literal", "proposed"}
    assert len(CANDIDATES) >= 3 and len(SEEDS) >= 3
    assert overrides("utd05") == ["learner=conv24", "optim.updates_per_batch=8"]  # each names its learner
    assert all(overrides(c)[0].startswith("learner=") for c in CANDIDATES)
    assert "env.image.size=[12,16]" in overrides("fast") and "collector.prefetch=true" in overrides("fast")
    assert reward_recipe("literal") == ["--config-dir", "studies/config", "--config-name", "literal"]
    assert reward_recipe("baseline") == ["--config-name", "baseline"]
    assert run_name("baseline", "fast", 2) == "baseline_fast_s2"
    with pytest.raises(ValueError, match="unknown candidate 'slow'"):
        run_name("baseline", "slow", 0)
    with pytest.raises(ValueError, match="unknown reward 'other'"):
        overrides("default") and reward_recipe("other")


def test_each_reward_gets_its_own_winner_by_the_score_and_td_breaks_a_tie():
    scores = full_grid({("baseline", "in36x48"): [(30.0, 40.0)] * 3,          # baseline: 36 x 48 clearly best
                        ("literal", "fast"): [(20.0, 30.0)] * 3,             # literal: fast and default tie (5 %)...
                        ("literal", "default"): [(19.5, 50.0)] * 3,          # ... and default flies farther
                        ("proposed", "utd05"): [(5.0, 90.0), (60.0, 90.0), (25.0, 90.0)]})  # mean 30
    block = tuning_block(tuning_tables(rows_for(scores)))
    assert block["winner"] == {"baseline": "in36x48", "literal": "default", "proposed": "utd05"}
    entry = block["tuning"]["proposed"]["utd05"]
    assert entry["seeds"] == [0, 1, 2] and entry["score"] == [5.0, 60.0, 25.0]  # absolute net progress per seed
    assert entry["config"] == {"learner": "conv24", "optim.updates_per_batch": 8}
    assert set(block["tuning"]["baseline"]) == set(CANDIDATES)
    json.dumps(block)  # the block goes into table1_seeds.json as it is


def test_a_missing_run_or_a_test_map_is_refused():
    rows = [r for r in rows_for(full_grid()) if r["method"] != "literal_fast_s1"]
    with pytest.raises(ValueError, match="candidate 'fast': has seeds \\[0, 2\\]"):
        tuning_tables(rows)
    on_a = [{**r, "map": "map_a"} if r["map"] == MAPS[0] else r for r in rows_for(full_grid())]
    with pytest.raises(ValueError, match="test maps"):
        tuning_tables(on_a)


def test_the_command_writes_the_block_and_says_which_runs_are_missing(tmp_path):
    import csv

    def write(rows, path):
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)

    full = rows_for(full_grid({("baseline", "default"): [(15.0, 20.0)] * 3}))
    write(full, tmp_path / "all.csv")
    out = subprocess.run([sys.executable, "recipes/tables.py", "mode=tuning", f"inputs=[{tmp_path / 'all.csv'}]", f"out={tmp_path}"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    data = json.loads((tmp_path / "tuning.json").read_text())
    assert data["winner"]["baseline"] == "default" and set(data["tables"]) == set(REWARDS)
    assert "| baseline | **default** |" in (tmp_path / "tuning.md").read_text()
    assert data["behaviour"]["literal"]["fast"]["actions"]["forward"] == [0.75, 0.75, 0.75]
    write([r for r in full if not r["method"].startswith("literal_fast")], tmp_path / "part.csv")
    out = subprocess.run([sys.executable, "recipes/tables.py", "mode=tuning", f"inputs=[{tmp_path / 'part.csv'}]", f"out={tmp_path}"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode != 0 and "candidate 'fast': no seeds" in out.stderr
    out = subprocess.run([sys.executable, "recipes/tables.py", "mode=tuning", f"inputs=[{tmp_path / 'part.csv'}]",
                          f"out={tmp_path}", "partial=true"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    data = json.loads((tmp_path / "tuning.json").read_text())
    assert data["partial"] is True and "winner" not in data
    assert "fast" not in data["tables"]["literal"]["candidates"] and "fast" in data["tables"]["baseline"]["candidates"]
    assert "(chosen)" not in (tmp_path / "tuning.md").read_text()


def test_the_fresh_test_maps_follow_the_protocols_rule_and_no_validation_may_fly_them():
    assert [f"procedural:{s}" for s in fresh_test_seeds()] == list(FRESH_TEST_MAPS)
    with pytest.raises(ValueError, match="test maps"):
        check_validation_maps([MAPS[0], FRESH_TEST_MAPS[1]])
    with pytest.raises(ValueError, match="test maps"):
        check_role("validation", FRESH_TEST_MAPS)
    assert check_role("test", FRESH_TEST_MAPS) == FRESH_TEST_MAPS


def test_behaviour_says_where_trials_end_and_what_the_agent_does_per_seed():
    rows = rows_for(full_grid())
    mine = [r for r in rows if r["method"] == "baseline_fast_s1"]
    for i, r in enumerate(mine):  # seed 1: half its trials end at contact, at 10, 20 and 30 s; it climbs in them
        if i % 2 == 0:
            r.update({"end": "collision", "flight_time": 10.0 * (i // 2 + 1), "n_forward": 1, "n_turn": 0, "n_climb": 3,
                      "bars_crossed": 0})
    b = behaviour(rows)
    e = b["baseline"]["fast"]
    assert e["seeds"] == [0, 1, 2] and e["collided"] == [0.0, 0.5, 0.0]
    assert e["time_to_collision"][1] == 20.0 and all(v != v for v in e["time_to_collision"][::2])  # NaN: no contact
    assert e["bars_crossed"] == [1.0, 0.5, 1.0]
    # seed 1: 3 collided trials x (1 forward, 3 climb) + 3 others x (3 forward, 1 turn) = 12 forward of 24 steps
    assert e["actions"]["forward"][1] == 0.5 and e["actions"]["climb"][1] == 0.375
    assert b["proposed"]["default"]["collided"] == [0.0, 0.0, 0.0]
    md = render_behaviour(b)
    assert "| baseline | fast | 3 | 17% (0%-50%) | 20 (20-20) | 0.83 (0.50-1.00) | 67% (50%-75%) |" in md
    assert "| literal | utd05 | 3 | 0% (0%-0%) | - |" in md
    partial = behaviour([r for r in rows if r["method"] != "literal_fast_s2"])
    assert "fast" not in partial["literal"] and "fast" in partial["baseline"]
