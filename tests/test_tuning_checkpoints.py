"""The committed tuning runs (checkpoints/tuning/<reward>_<candidate>_s<seed>.pt, docs/table1_protocol.md) and
their kept validation trials (studies/data/tuning/*.csv): each file is its reward's recipe under its candidate
at its seed, fully trained; every kept row names the file that flew it by its SHA-256; and the first trial of
every file, flown again for 60 s, is its kept row."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf
from script_loader import load_script

import vertinav.training.config  # noqa: F401  registers the schema the recipes compose on
from vertinav.eval.reflight import refly, reflight_mismatches
from vertinav.eval.seed_table import read_trials
from vertinav.eval.tuning import CANDIDATES, REWARDS, overrides
from vertinav.policy import file_sha256, load_checkpoint
from vertinav.training.config import training_differences

ROOT = Path(__file__).resolve().parents[1]
KEPT = ROOT / "checkpoints" / "tuning"
STUDIES = ROOT / "studies" / "config"
FILES = sorted(KEPT.glob("*.pt"))
TRIALS = sorted((ROOT / "studies" / "data" / "tuning").glob("*.csv"))


def parse(stem: str) -> tuple[str, str, int]:
    reward, cand, seed = stem.rsplit("_", 2)
    assert reward in REWARDS and cand in CANDIDATES and seed.startswith("s"), stem
    return reward, cand, int(seed[1:])


def recipe(reward: str, cand: str, seed: int) -> dict:
    """The reward's recipe under the candidate at ``seed``, composed as recipes/d3qn.py would."""
    name = REWARDS[reward][1]
    from vertinav.training.config import compose_recipe

    cfg = compose_recipe(name, [f"seed={seed}", *overrides(cand)], extra_dir=STUDIES)
    return OmegaConf.to_container(cfg, resolve=True)


def kept_rows() -> list[dict]:
    return read_trials(TRIALS) if TRIALS else []


def test_there_are_tuning_runs_and_each_name_is_the_protocols():
    assert len(FILES) >= 15
    for p in FILES:
        parse(p.stem)


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_a_tuning_run_is_its_rewards_recipe_under_its_candidate_fully_trained(path):
    reward, cand, seed = parse(path.stem)
    ckpt = load_checkpoint(path)  # checks the content hash
    saved = yaml.safe_load(ckpt["config"])
    now = recipe(reward, cand, seed)
    assert saved["seed"] == seed
    assert training_differences(saved, now) == []
    assert ckpt["counters"]["frames"] == now["collector"]["total_frames"] == 150000


def test_every_kept_row_names_the_committed_file_that_flew_it():
    rows = kept_rows()
    assert rows
    sha = {p.stem: file_sha256(p) for p in FILES}
    for r in rows:
        assert r["method"] in sha, f"{r['method']}: no committed checkpoint"
        assert r["policy_sha256"] == sha[r["method"]], r["method"]
    for name in sha:  # and every committed run flew the whole validation protocol: 3 maps x 12 trials
        assert sum(r["method"] == name for r in rows) == 36, name


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_the_first_trial_of_a_tuning_run_flies_again_as_kept(path):
    kept = {int(r["trial"]): r for r in kept_rows()
            if r["method"] == path.stem and r["map"] == "procedural:80001" and int(r["trial"]) == 0}
    assert kept, f"{path.stem}: no kept validation trials (a run is committed with its flights)"
    results = refly(path, path.stem, "procedural:80001", 1, 60.0)
    assert results[0]["policy_sha256"] == file_sha256(path)
    assert reflight_mismatches(results, kept, 60.0)[0] == []
