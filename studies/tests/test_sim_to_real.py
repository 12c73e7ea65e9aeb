"""The sim-to-real table (docs/results/sim_to_real.json, docs/deploy.md §8) and what it rests on: it is what
studies/sim_to_real.py makes of the kept trials, and SITL with exact depth flies the protocol's trial."""

import json
from pathlib import Path

import pytest
import sim_to_real as s2r

from vertinav.eval.seed_table import read_trials
from vertinav.policy import file_sha256

ROOT = Path(__file__).resolve().parents[2]
TABLE = ROOT / "docs" / "results" / "sim_to_real.json"
TRIALS = ROOT / "studies" / "data" / "sim_to_real" / "trials.csv"
# the agents trained with DepthNoise (recipes/config/fast_depth_noise.yaml) and their retention against TABLE's
RANDOMISED = ROOT / "docs" / "results" / "sim_to_real_randomised.json"
RANDOMISED_TRIALS = ROOT / "studies" / "data" / "sim_to_real_randomised" / "trials.csv"
RETENTION = ROOT / "docs" / "results" / "retention.json"


@pytest.mark.parametrize("table_file, trials_file", [(TABLE, TRIALS), (RANDOMISED, RANDOMISED_TRIALS)],
                         ids=["clean", "randomised"])
def test_the_committed_table_is_rebuilt_from_the_kept_trials(table_file, trials_file):
    TABLE, TRIALS = table_file, trials_file
    committed = json.loads(TABLE.read_text())
    proto = committed.pop("protocol")
    rows = read_trials([TRIALS])
    agents = [Path(p).stem for p in proto["agents"]]
    assert len(agents) >= 3 and proto["maps"] == ["map_a", "map_b", "map_c"]
    assert set(proto["conditions"]) == set(s2r.CONDITIONS) == {"protocol", "sitl", "sitl_noise", "sitl_lag"}
    assert committed == s2r.table(rows, agents, proto["maps"])
    sha = {Path(p).stem: file_sha256(ROOT / p) for p in proto["agents"]}
    owner = {f"{a}_{c}": a for a in agents for c in s2r.CONDITIONS}
    for r in rows:  # every row flown by the file it names, every (agent, map, condition) complete
        assert r["policy_sha256"] == sha[owner[r["method"]]]
    for a in agents:
        for m in proto["maps"]:
            for c in s2r.CONDITIONS:
                assert sum(r["map"] == m and r["method"] == f"{a}_{c}" for r in rows) == proto["trials"]
    for m in proto["maps"]:
        for c in ("sitl", "sitl_noise", "sitl_lag"):
            lo, hi = committed[m][c]["td_ratio"]["ci95"]
            assert lo <= committed[m][c]["td_ratio"]["value"] <= hi


def test_sitl_with_exact_depth_flies_the_protocols_trial():
    """The node's flight logic on the simulated Bebop (30 Hz asynchronous frames, thinned to the training rate,
    the normalised Twist) flies trial 0 as the evaluation protocol does: the same end, TD within 0.1 m."""
    agent = ROOT / "checkpoints" / "table1_tuned" / "proposed_s0.pt"
    (proto,), (sitl,) = (s2r.fly(agent, "map_a", c, 1, 20.0) for c in ("protocol", "sitl"))
    assert proto["end"] == sitl["end"] == "time cap" and proto["travel_distance"] > 5.0
    assert sitl["travel_distance"] == pytest.approx(proto["travel_distance"], abs=0.1)
    assert sitl["policy_sha256"] == proto["policy_sha256"] == file_sha256(agent)


def test_the_randomised_agents_trained_with_depth_noise_on_the_fast_recipe():
    """Each randomised agent's stored config is the fast recipe with DepthNoise on (a null there, as a mapping
    merged into null on the command line once gave, would be a clean-trained agent)."""
    import yaml

    from vertinav.policy import load_checkpoint
    from vertinav.training.config import compose_recipe

    from omegaconf import OmegaConf

    recipe = OmegaConf.to_container(compose_recipe("fast_depth_noise"),
                                    resolve=True)
    agents = json.loads(RANDOMISED.read_text())["protocol"]["agents"]
    assert len(agents) >= 3
    for i, path in enumerate(agents):
        cfg = load_checkpoint(ROOT / path)["config"]
        cfg = yaml.safe_load(cfg) if isinstance(cfg, str) else cfg
        assert cfg["env"]["depth_noise"] == {"scale_error": 0.15}, path
        for key in ("env", "network", "loss", "optim", "collector", "buffer"):
            got, want = dict(cfg[key]), dict(recipe[key])
            for k in ("backend", "num_collectors") if key == "collector" else ():
                got.pop(k, None), want.pop(k, None)  # one Ray collector or one local process: the same weights
            assert got == want, (path, key)
        assert cfg["seed"] == i


def test_the_retention_table_is_rebuilt_from_the_two_sim_to_real_tables():
    import retention

    committed = json.loads(RETENTION.read_text())
    proto = committed.pop("protocol")
    assert (proto["clean"], proto["randomised"]) == ("docs/results/sim_to_real.json",
                                                   "docs/results/sim_to_real_randomised.json")
    again = retention.compare(json.loads(TABLE.read_text()), json.loads(RANDOMISED.read_text()))
    assert again == committed
    for where in ("map_a", "map_b", "map_c", "all"):
        for cond in retention.CONDITIONS:
            e = committed[where][cond]["td"]
            assert e["ci95"][0] <= e["ratio"] <= e["ci95"][1]
