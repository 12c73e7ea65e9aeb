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


def test_the_committed_table_is_rebuilt_from_the_kept_trials():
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
