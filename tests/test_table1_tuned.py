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
    cfg = load_script("recipes/sweep.py").compose(STUDIES, REWARDS[reward][1], [f"seed={seed}", *overrides(cand)],
                                                  str(STUDIES))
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
