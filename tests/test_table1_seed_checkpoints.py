"""The committed slim checkpoints of the seed-level Table I's runs (checkpoints/table1_seeds/<row>_s<seed>.pt,
studies/table1_v1/protocol.md): each holds its row's recipe at its seed, fully trained, so the table is rebuilt from them."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf
from script_loader import load_script

import vertinav.training.config  # noqa: F401  registers the schema the recipes compose on
from vertinav.eval.reflight import kept_trials, refly, reflight_mismatches
from vertinav.eval.seed_table import split_method
from vertinav.policy import load_checkpoint
from vertinav.training.config import training_differences

ROOT = Path(__file__).resolve().parents[1]
KEPT = ROOT / "checkpoints" / "table1_seeds"
V1 = ROOT / "studies" / "table1_v1" / "results"  # the untuned seed-level table, kept as history
STUDIES = ROOT / "studies" / "config"
FILES = sorted(KEPT.glob("*.pt"))


# the protocol's sweep trains every row with the conv24 learner at UTD 0.5, the recipe's when the runs were made
# (studies/table1_v1/protocol.md)
PROTOCOL_OVERRIDES = ["learner=conv24", "optim.updates_per_batch=8"]


def row_recipe(row: str, seed: int) -> dict:
    """The row's training config at ``seed``, composed by the protocol's sweep (``recipe_dir=studies/config``)."""
    from vertinav.training.config import compose_recipe

    cfg = compose_recipe(row, [f"seed={seed}", *PROTOCOL_OVERRIDES], extra_dir=STUDIES)
    return OmegaConf.to_container(cfg, resolve=True)


def test_the_rows_that_have_seeds_are_the_protocols():
    rows = {split_method(p.stem)[0] for p in FILES}
    assert FILES and rows <= {"d3qn", "baseline", "literal"}


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_a_kept_seed_is_its_rows_recipe_at_its_seed_fully_trained(path):
    row, seed = split_method(path.stem)
    ckpt = load_checkpoint(path)  # checks the content hash
    saved = yaml.safe_load(ckpt["config"])
    now = row_recipe(row, seed)
    assert saved["seed"] == seed
    assert training_differences(saved, now) == []
    assert ckpt["counters"]["frames"] == now["collector"]["total_frames"] == 150000


def test_the_named_evaluation_flies_every_committed_seed_by_the_table1_protocol():
    """``python recipes/evaluate.py --config-dir studies/config --config-name table1_v1`` rebuilds the table from exactly these files, on
    Table I's trials (evaluate.yaml's protocol keys), with the generalisation maps of studies/table1_v1/protocol.md."""
    evaluate = load_script("recipes/evaluate.py")
    cfg = evaluate.load_config(STUDIES / "table1_v1.yaml", [])
    evaluate.check_config(cfg)
    table1 = evaluate.load_config(ROOT / "recipes" / "config" / "evaluate.yaml", [])
    assert cfg["methods"] == {"random": None, **{p.stem: f"checkpoints/table1_seeds/{p.name}" for p in FILES}}
    for key in ("role", "seed", "maps", "flight_time_cap", "start_noise", "epsilon", "depth_noise", "disturbance"):
        assert cfg[key] == table1[key], key
    assert set(cfg) == set(table1)
    assert cfg["trials"] == cfg["generalisation"]["trials"] == 12
    assert cfg["generalisation"]["seeds"] == [95001, 95002, 95003]
    assert cfg["seed_table"] == {"name": "table1_seeds", "out_dir": "studies/table1_v1/results",
                                 "groups": {"baseline": "baseline", "proposed": "d3qn", "literal": "literal"}}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_validation_stages_runs_are_seeds_0_to_2_of_their_rows(seed):
    """studies/table1_v1/protocol.md, "The final runs": the same agents, not retrained."""
    validation = ROOT / "checkpoints" / "validation"
    for row, reading in (("d3qn", "combined"), ("literal", "literal")):
        assert (KEPT / f"{row}_s{seed}.pt").read_bytes() == (validation / f"{reading}_s{seed}.pt").read_bytes()


def test_a_committed_seed_flies_its_kept_validation_trials_again():
    """The ten-seed check's flights of seed 3 (studies/data/validation/combined_s3-4.csv, docs/training.md) from
    the committed slim file: the first 4 trials on procedural:80001 to 60 s, two of which end in a collision
    before it (at 24.0 and 55.4 s), the same end, time and distance; the other two still fly at 60 s."""
    kept = kept_trials(ROOT / "studies" / "data" / "validation" / "combined_s3-4.csv", "combined_s3", "procedural:80001")
    assert len(kept) == 12
    results = refly(KEPT / "d3qn_s3.pt", "combined_s3", "procedural:80001", 4, 60.0)
    assert reflight_mismatches(results, kept, 60.0) == ([], 2)


def test_a_committed_seed_flies_its_table1_trials_again():
    """Table I's flights of the recipe's seed 1 (studies/table1_v1/results/table1_seeds_trials.csv, the rows the seed-level
    table was made from) from the committed slim file: the first 4 trials on map C to 80 s, two of which end in a
    collision before it (at 21.2 and 72.8 s), the same end, time and distance; the other two still fly at 80 s."""
    kept = kept_trials(V1 / "table1_seeds_trials.csv", "d3qn_s1", "map_c")
    assert len(kept) == 12
    results = refly(KEPT / "d3qn_s1.pt", "d3qn_s1", "map_c", 4, 80.0)
    assert reflight_mismatches(results, kept, 80.0) == ([], 2)


@pytest.mark.parametrize("name", ["table1_seeds", "table1_seeds_generalisation"])
def test_the_committed_seed_tables_are_rebuilt_from_their_kept_trials(name):
    """studies/table1_v1/results/<name>.json is what vertinav.eval.seed_table makes of the trial rows kept beside it: ten seeds
    of each reward per map, and each ratio the mean of one row's seed means over the baseline's."""
    import json
    import math

    from vertinav.eval.seed_table import read_trials, seed_table

    results = V1
    table = json.loads((results / f"{name}.json").read_text())
    proto = table["protocol"]
    again = seed_table(read_trials([results / f"{name}_trials.csv"]), proto["groups"],
                       samples=proto["bootstrap"]["samples"], boot_seed=proto["bootstrap"]["seed"])
    maps = [m for m in table if m != "protocol"]
    assert maps == ([m for m in again if m != "protocol"]) and len(maps) == 3
    for m in maps:
        for row in ("baseline", "proposed", "literal"):
            assert table[m][row]["seeds"] == list(range(10))
            assert table[m][row]["seed_td_means"] == pytest.approx(again[m][row]["seed_td_means"], rel=1e-9)
        for key in ("td_ratio", "t_ratio", "np_ratio", "literal_td_ratio"):
            assert table[m][key]["value"] == pytest.approx(again[m][key]["value"], rel=1e-9)
            assert table[m][key]["ci95"] == pytest.approx(again[m][key]["ci95"], rel=1e-9)
        p, b = table[m]["proposed"]["seed_td_means"], table[m]["baseline"]["seed_td_means"]
        assert table[m]["td_ratio"]["value"] == pytest.approx(math.fsum(p) / math.fsum(b), rel=1e-9)
        assert table[m]["random"]["td_mean"] > 0


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_every_committed_seed_flies_the_first_trial_of_its_kept_rows_again(path):
    """Provenance: each kept row of studies/table1_v1/results/table1_seeds_trials.csv names the policy file that flew it
    (``policy_sha256``, the SHA-256 of the file's bytes), and the file flies the row's map A trial 0 again to
    60 s as kept: it ends the same way at the same time and distance, or still flies at 60 s."""
    from vertinav.policy import file_sha256

    kept = {t: r for t, r in kept_trials(V1 / "table1_seeds_trials.csv", path.stem,
                                         "map_a").items() if t == 0}
    assert kept and kept[0]["policy_sha256"] == file_sha256(path)
    results = refly(path, path.stem, "map_a", 1, 60.0)
    assert reflight_mismatches(results, kept, 60.0)[0] == []
