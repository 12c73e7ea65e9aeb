"""studies/diagnose.py: per-trial summaries, calm and with the in-flight disturbance."""

import re
from pathlib import Path

import diagnose as DIAGNOSE

ROOT = Path(__file__).resolve().parents[2]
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


def test_the_command_prints_one_summary_per_trial_and_the_totals(capsys):
    DIAGNOSE.main([PROPOSED, "--map", "map_a", "--trials", "2", "--steps", "15", "--window", "10",
                   "--q-values", "--turn-backs"])
    out = capsys.readouterr().out
    rows = DIAGNOSE.diagnose(PROPOSED, "map_a", 2, 15, 10, seed=1)
    for r in rows:
        assert f"trial {r['trial']}: flew all steps, TD {r['travel_distance']} m" in out
        assert f"zones {r['zones']}" in out and f"mean greedy Q per zone (zone of the step's outcome) {r['greedy_q_by_zone']}" in out
    assert re.search(r"stalled \(< 1 m in the last 10 steps, no collision\): \d/2", out)
    assert re.search(r"turn-backs: \d+ in 2 trials", out)
    assert re.search(r"mean TD \d+\.\d m, mean \|net progress\| \d+\.\d m", out)
