"""The final Table I's agents (checkpoints/table1_tuned/<reward>_s<seed>.pt, docs/table1_protocol.md "The final
runs"): each file is its reward's recipe under that reward's winning candidate at its seed, fully trained; the
winner is the one the kept tuning trials (studies/data/tuning/*.csv) give by the protocol's rule; seeds 0-2 are
the winner's tuning runs themselves, byte for byte."""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf
from script_loader import load_script

import vertinav.training.config  # noqa: F401  registers the schema the recipes compose on
from vertinav.eval.report import partial_tables
from vertinav.eval.seed_table import read_trials
from vertinav.eval.tuning import CANDIDATES, REWARDS, SEEDS, overrides, run_name, tuning_block, tuning_tables
from vertinav.policy import file_sha256, load_checkpoint
from vertinav.training.config import training_differences

ROOT = Path(__file__).resolve().parents[1]
FINAL = ROOT / "checkpoints" / "table1_tuned"
TUNING = ROOT / "checkpoints" / "tuning"
STUDIES = ROOT / "studies" / "config"
FILES = sorted(FINAL.glob("*.pt"))
TRIALS = sorted((ROOT / "studies" / "data" / "tuning").glob("*.csv"))


def parse(stem: str) -> tuple[str, int]:
    reward, seed = stem.rsplit("_", 1)
    assert reward in REWARDS and seed.startswith("s") and seed[1:].isdigit(), stem
    return reward, int(seed[1:])


@lru_cache(maxsize=None)
def recipe(reward: str, cand: str, seed: int) -> dict:
    """The reward's recipe under the candidate at ``seed``, composed as recipes/d3qn.py would."""
    from vertinav.training.config import compose_recipe

    cfg = compose_recipe(REWARDS[reward][1], [f"seed={seed}", *overrides(cand)], extra_dir=STUDIES)
    return OmegaConf.to_container(cfg, resolve=True)


@lru_cache(maxsize=1)
def winners() -> tuple[dict[str, str], bool]:
    """Each reward's winner by the protocol's rule from the kept trials, and whether the tuning is complete
    (every candidate flown at every seed); while it is not, the candidate leading among those flown so far."""
    rows = read_trials(TRIALS)
    try:
        return tuning_block(tuning_tables(rows))["winner"], True
    except ValueError:
        return {reward: table["choice"] for reward, table in partial_tables(rows).items()}, False


def test_final_files_are_named_by_reward_and_seed():
    assert FILES, "no final agents committed"
    seen = {}
    for p in FILES:
        reward, seed = parse(p.stem)
        assert 0 <= seed <= 9, p.name  # the protocol's ten seeds
        seen.setdefault(reward, set()).add(seed)
    for reward, seeds in seen.items():
        assert set(SEEDS) <= seeds, f"{reward}: the tuning seeds {SEEDS} come first"


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_a_final_agent_is_its_rewards_winner_at_its_seed(path):
    reward, seed = parse(path.stem)
    won, complete = winners()
    assert reward in won, f"{reward}: no candidate flown at every tuning seed"
    ckpt = load_checkpoint(path)  # checks the content hash
    saved = yaml.safe_load(ckpt["config"])
    assert saved["seed"] == seed
    assert training_differences(saved, recipe(reward, won[reward], seed)) == [], (
        f"{path.name} is not {reward}'s {'winner' if complete else 'leading candidate'} {won[reward]!r}")
    assert ckpt["counters"]["frames"] == saved["collector"]["total_frames"] == 150000  # fully trained
    if seed in SEEDS:  # the tuning run itself, not a retrained copy
        assert file_sha256(path) == file_sha256(TUNING / f"{run_name(reward, won[reward], seed)}.pt")


def test_the_winner_rule_names_one_candidate_of_the_grid_for_every_reward():
    won, _ = winners()
    assert set(won) == set(REWARDS) and set(won.values()) <= set(CANDIDATES)


RESULTS = ROOT / "docs" / "results"
TABLE = RESULTS / "table1_seeds"  # the final table, docs/table1_protocol.md "The table"
TEST_MAPS = ["A", "B", "C", "procedural:95001", "procedural:95002", "procedural:95003"]


@lru_cache(maxsize=1)
def final() -> tuple[dict, list[dict]]:
    import json

    return json.loads(TABLE.with_suffix(".json").read_text()), read_trials([RESULTS / f"{TABLE.name}_trials.csv"])


def test_the_final_table_is_rebuilt_from_its_kept_trials_and_the_tuning_block():
    """docs/results/table1_seeds.json is what ``final_table`` makes of the rows kept beside it and of
    docs/results/tuning.json's blocks: ten seeds of every reward on A, B, C, the generalisation maps and the
    fresh test maps, every ratio with its unpaired seed-bootstrap interval, each reward's winner the one the
    kept tuning trials give."""
    import json
    import math

    from vertinav.eval.seed_table import final_table
    from vertinav.eval.splits import FRESH_TEST_MAPS, fresh_test_seeds

    table, rows = final()
    proto = table["protocol"]
    tuning = json.loads((RESULTS / "tuning.json").read_text())
    again = final_table(rows, proto["groups"], {k: tuning[k] for k in ("tuning", "winner")}, FRESH_TEST_MAPS,
                        samples=proto["bootstrap"]["samples"], boot_seed=proto["bootstrap"]["seed"])
    assert list(FRESH_TEST_MAPS) == [f"procedural:{s}" for s in fresh_test_seeds()]
    won, complete = winners()
    assert complete and table["winner"] == again["winner"] == won
    for reward in REWARDS:  # the same candidates for every reward, each at the tuning seeds
        assert set(table["tuning"][reward]) == set(CANDIDATES)
        for cand, entry in table["tuning"][reward].items():
            assert len(entry["seeds"]) == len(entry["score"]) >= 3, (reward, cand)
    for part, maps in ((table, TEST_MAPS), (table["fresh"], list(FRESH_TEST_MAPS))):
        redo = again if part is table else again["fresh"]
        assert sorted(m for m in part if m not in ("protocol", "fresh", "tuning", "winner")) == sorted(maps)
        for m in maps:
            e = part[m]
            for row in ("baseline", "proposed", "literal"):
                assert e[row]["seeds"] == list(range(10)) and e[row]["trials"] == [12] * 10, (m, row)
                assert e[row]["seed_td_means"] == pytest.approx(redo[m][row]["seed_td_means"], rel=1e-9)
            assert e["random"]["trials"] == 12
            for key in ("td_ratio", "t_ratio", "np_ratio", "literal_td_ratio"):
                assert e[key]["value"] == pytest.approx(redo[m][key]["value"], rel=1e-9)
                lo, hi = e[key]["ci95"]
                assert e[key]["ci95"] == pytest.approx(redo[m][key]["ci95"], rel=1e-9) and lo <= hi
            p, b = e["proposed"]["seed_td_means"], e["baseline"]["seed_td_means"]
            assert e["td_ratio"]["value"] == pytest.approx((math.fsum(p) / len(p)) / (math.fsum(b) / len(b)),
                                                           rel=1e-9)


def test_every_final_trial_row_names_the_final_agent_that_flew_it():
    _, rows = final()
    sha = {p.stem: file_sha256(p) for p in FILES}
    agents = [r for r in rows if r["method"] != "random"]
    assert {r["method"] for r in agents} == set(sha)
    assert all(r["policy_sha256"] == sha[r["method"]] for r in agents)
    assert all(r["policy_sha256"] == "" for r in rows if r["method"] == "random")


# baseline and literal's final agents are the files of checkpoints/table1_seeds (the same bytes), which
# tests/test_table1_seed_checkpoints.py flies again; the proposed agents are flown again here
PROPOSED = [p for p in FILES if p.stem.startswith("proposed_")]


@pytest.mark.parametrize("path", PROPOSED, ids=[p.stem for p in PROPOSED])
def test_a_final_proposed_agent_flies_its_first_table_trial_again(path):
    """The agent's map A trial 0 of the final table, flown again from checkpoints/table1_tuned to 60 s: the
    same end, time and distance, or still flying at 60 s as kept."""
    from vertinav.eval.reflight import kept_trials, refly, reflight_mismatches

    kept = {t: r for t, r in kept_trials(RESULTS / f"{TABLE.name}_trials.csv", path.stem, "map_a").items()
            if t == 0}
    assert kept and kept[0]["policy_sha256"] == file_sha256(path)
    results = refly(path, path.stem, "map_a", 1, 60.0)
    assert reflight_mismatches(results, kept, 60.0)[0] == []


def test_the_same_bytes_fly_baseline_and_literal_in_both_tables():
    seeds = ROOT / "checkpoints" / "table1_seeds"
    for p in FILES:
        if not p.stem.startswith("proposed_"):
            assert file_sha256(p) == file_sha256(seeds / p.name), p.name


def test_the_named_evaluation_flies_every_final_agent_and_writes_the_committed_table(tmp_path):
    """``python recipes/evaluate.py --config-name table1_seeds`` flies exactly the final agents and the random
    policy by evaluate.yaml's protocol on A, B, C, the fresh test maps and the generalisation maps, and its table
    step makes the committed table of the kept rows (the flights themselves are the rows' own: tested above)."""
    import json

    from vertinav.eval.report import write_seed_tables
    from vertinav.eval.splits import FRESH_TEST_MAPS, TEST_MAPS

    evaluate = load_script("recipes/evaluate.py")
    cfg = evaluate.load_config(ROOT / "recipes" / "config" / "table1_seeds.yaml", [])
    evaluate.check_config(cfg)
    protocol = evaluate.load_config(ROOT / "recipes" / "config" / "evaluate.yaml", [])
    assert cfg["methods"] == {"random": None, **{p.stem: f"checkpoints/table1_tuned/{p.name}" for p in FILES}}
    for key in ("role", "seed", "flight_time_cap", "start_noise", "epsilon", "depth_noise", "disturbance"):
        assert cfg[key] == protocol[key], key
    assert set(cfg) == set(protocol)
    assert cfg["maps"] == [*TEST_MAPS, *FRESH_TEST_MAPS] and cfg["trials"] == cfg["generalisation"]["trials"] == 12
    assert cfg["generalisation"]["seeds"] == [95001, 95002, 95003]
    table, rows = final()
    write_seed_tables(tmp_path, {**cfg, "seed_table": {**cfg["seed_table"], "out_dir": str(tmp_path)}}, rows)
    again = json.loads((tmp_path / "table1_seeds.json").read_text())
    committed = {k: v for k, v in table.items() if k != "protocol"}
    assert {k: v for k, v in again.items() if k != "protocol"} == committed


@pytest.mark.parametrize("change, message", [
    (lambda cfg, tuning: tuning["winner"].pop("proposed"), r"rows \['proposed'\] have no winner"),
    (lambda cfg, tuning: cfg["maps"].remove("procedural:700002"), r"fresh maps not flown: \['procedural:700002'\]"),
    (lambda cfg, tuning: tuning.pop("tuning"), "holds no 'tuning' and 'winner' blocks")])
def test_a_tuned_table_that_final_table_would_refuse_is_refused_before_the_flights(tmp_path, change, message):
    """recipes/evaluate.py's check_config applies final_table's rules (seed_table.check_tuning_block) to the
    config's maps before anything flies."""
    evaluate = load_script("recipes/evaluate.py")
    cfg = evaluate.load_config(ROOT / "recipes" / "config" / "table1_seeds.yaml", [])
    tuning = json.loads((ROOT / "docs" / "results" / "tuning.json").read_text())
    change(cfg, tuning)
    (tmp_path / "tuning.json").write_text(json.dumps(tuning))
    cfg["seed_table"] = {**cfg["seed_table"], "tuning": str(tmp_path / "tuning.json")}
    with pytest.raises(SystemExit, match=message):
        evaluate.check_config(cfg)
