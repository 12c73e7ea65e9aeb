"""studies/pillar_reward.py: getting past the pillar in mid-corridor, the reward summed per zone."""

from __future__ import annotations

import pytest

import pillar_reward as study
from scripted import fly
from vertinav.envs import NavSimulator


@pytest.fixture(scope="module")
def quick():
    return study.main(["--quick"])


def test_both_reference_passes_get_by_the_pillar(quick):
    assert len(quick["passes"]) == 2
    for r in quick["passes"]:
        assert not r["contact"] and r["x"] < study.PAST_X + 0.5
        assert r["total"] == pytest.approx(sum(r["per_zone"].values()))
        assert sum(r["zone_steps"].values()) == r["steps"]


def test_default_readings_only_a_pass_through_the_collision_zone_pays(quick):
    """Default readings (the turning zone from every L2/L3 hit): the clean pass rides the turning zone (Eq. 8 charges -v_x) and nets less
    than turning back; the pass that pays enters the 0.8 m Lidar collision zone, which ends a
    training episode under terminate_on_lidar (studies/journal.md, round 14)."""
    clean, touching = quick["best"]["clean"], quick["best"]["through the collision zone"]
    turn_back = quick["turn_back"]["total"]
    assert clean["total"] == pytest.approx(-8.95, abs=0.01)
    assert touching["total"] == pytest.approx(26.47, abs=0.01)
    assert turn_back == pytest.approx(19.30, abs=0.01)
    assert clean["total"] < 0 < turn_back < touching["total"]
    assert clean["zone_steps"]["turning"] > clean["zone_steps"]["high_speed"]
    assert touching["zone_steps"]["collision"] >= 1


def test_the_turn_back_ends_behind_the_start_facing_away(quick):
    r = quick["turn_back"]
    assert not r["contact"] and r["x"] > study.PILLAR_X + 3.5


def test_a_plan_with_an_unknown_action_is_refused():
    sim = NavSimulator({"map": "map_a", "start_noise": {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}})
    with pytest.raises(ValueError, match="unknown action"):
        fly(sim, [("hover", lambda o: True)], start=2)


def test_swept_path_zones_make_the_clean_pass_pay_most(quick):
    """swept_path (half-width 0.5 m): the walls beside the gap no longer make it a turning zone,
    so the pass that stays out of the collision zone nets more than turning back, and more than
    the same pass under the default readings."""
    path = study.main(["--quick", "--reading", "swept_path:half_width=0.5"])
    clean = path["best"]["clean"]["total"]
    assert clean == pytest.approx(29.20, abs=0.01)
    assert path["turn_back"]["total"] == pytest.approx(19.20, abs=0.01)
    assert clean > path["turn_back"]["total"] + 5.0
    assert clean > quick["best"]["clean"]["total"] + 30.0
