"""recipes/diagnose.py: per-trial summaries, calm and with the in-flight disturbance."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("diagnose_recipe", ROOT / "recipes" / "diagnose.py")
DIAGNOSE = importlib.util.module_from_spec(spec)
spec.loader.exec_module(DIAGNOSE)
PROPOSED = str(ROOT / "checkpoints" / "d3qn_proposed.pt")


def test_diagnose_is_seeded_and_the_disturbance_changes_the_flight():
    calm = DIAGNOSE.diagnose(PROPOSED, "map_a", 2, 15, 10, seed=1)
    assert calm == DIAGNOSE.diagnose(PROPOSED, "map_a", 2, 15, 10, seed=1)
    push = {"force_std": 0.1, "time_constant": 1.0}
    pushed = DIAGNOSE.diagnose(PROPOSED, "map_a", 2, 15, 10, seed=1, disturbance=push)
    assert [r["pose"] for r in pushed] != [r["pose"] for r in calm]
    for r in calm + pushed:
        assert r["steps"] == 15 and not r["collided"]
        assert sum(r["zones"].values()) == 10  # the window's zones, one per step
        assert len(r["actions_before_end"]) == 5



def test_q_values_are_those_the_greedy_actions_were_chosen_by():
    """Greedy flight: each of the last actions is the argmax of the Q reported for its step."""
    from vertinav.envs.config import DEFAULT_ACTIONS

    rows = DIAGNOSE.diagnose(PROPOSED, "map_a", 2, 15, 10, seed=1)
    for r in rows:
        assert set(r["greedy_q_by_zone"]) <= set(DIAGNOSE.ZONE_NAMES) and r["greedy_q_by_zone"]
        assert len(r["q_before_end"]) == 3
        for q, taken in zip(r["q_before_end"], r["actions_before_end"][-3:]):
            assert list(q) == [a["name"] for a in DEFAULT_ACTIONS]
            assert max(q, key=q.get) == taken
