"""The final Table I's agents (checkpoints/table1_tuned/<reward>_s<seed>.pt, docs/table1_protocol.md "The final
runs"): each file is its reward's recipe under that reward's winning candidate at its seed, fully trained; the
winner is the one the kept tuning trials (studies/data/tuning/*.csv) give by the protocol's rule; seeds 0-2 are
the winner's tuning runs themselves, byte for byte."""

from __future__ import annotations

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


INTERIM = ROOT / "docs" / "results" / "table1_tuned_interim"


def test_the_interim_tuned_table_is_rebuilt_from_its_kept_trials_of_the_final_agents():
    """docs/results/table1_tuned_interim.json (maps A, B, C with the final agents flown so far) is what
    vertinav.eval.seed_table makes of the rows kept beside it; every row was flown by the final agent of its
    name (``policy_sha256``), baseline and literal at seeds 0-9, proposed at least at the tuning seeds."""
    import json
    import math

    from vertinav.eval.seed_table import seed_table

    table = json.loads(INTERIM.with_suffix(".json").read_text())
    proto = table["protocol"]
    rows = read_trials([INTERIM.parent / f"{INTERIM.name}_trials.csv"])
    again = seed_table(rows, proto["groups"], samples=proto["bootstrap"]["samples"],
                       boot_seed=proto["bootstrap"]["seed"])
    maps = [m for m in table if m != "protocol"]
    assert maps == ["A", "B", "C"] == [m for m in again if m != "protocol"]
    for m in maps:
        assert table[m]["baseline"]["seeds"] == table[m]["literal"]["seeds"] == list(range(10))
        assert set(SEEDS) <= set(table[m]["proposed"]["seeds"])
        for row in ("baseline", "proposed", "literal"):
            assert table[m][row]["seed_td_means"] == pytest.approx(again[m][row]["seed_td_means"], rel=1e-9)
        for key in ("td_ratio", "t_ratio", "np_ratio", "literal_td_ratio"):
            assert table[m][key]["value"] == pytest.approx(again[m][key]["value"], rel=1e-9)
            assert table[m][key]["ci95"] == pytest.approx(again[m][key]["ci95"], rel=1e-9)
        p, b = table[m]["proposed"]["seed_td_means"], table[m]["baseline"]["seed_td_means"]
        assert table[m]["td_ratio"]["value"] == pytest.approx((math.fsum(p) / len(p)) / (math.fsum(b) / len(b)),
                                                              rel=1e-9)
    sha = {p.stem: file_sha256(p) for p in FILES}
    agents = [r for r in rows if r["method"] != "random"]
    assert agents and all(r["policy_sha256"] == sha[r["method"]] for r in agents)


def test_a_final_proposed_agent_flies_its_interim_table_trial_again():
    """proposed_s0's map A trial 0 of the interim table, flown again from checkpoints/table1_tuned to 60 s: the
    same end, time and distance, or still flying at 60 s as kept."""
    from vertinav.eval.reflight import kept_trials, refly, reflight_mismatches

    kept = {t: r for t, r in kept_trials(INTERIM.parent / f"{INTERIM.name}_trials.csv", "proposed_s0",
                                         "map_a").items() if t == 0}
    assert kept and kept[0]["policy_sha256"] == file_sha256(FINAL / "proposed_s0.pt")
    results = refly(FINAL / "proposed_s0.pt", "proposed_s0", "map_a", 1, 60.0)
    assert reflight_mismatches(results, kept, 60.0)[0] == []
