"""studies/person_reward.py: a person 4 m behind a low bar on map C, the reward summed per zone."""

from __future__ import annotations

import pytest

import person_reward as study
from scripted import fly
from vertinav.envs import NavSimulator

# the combined reading of studies/config/combined.yaml
COMBO = ["--reading", "swept_path:half_width=0.5", "--reading", "face_toward_cruise:min_span_deg=36"]


@pytest.fixture(scope="module")
def quick():
    return study.main(["--quick", *COMBO])


def test_descending_right_after_the_bar_in_line_with_the_person_hits_it(quick):
    """The crash of the combined-reading agents on map C: down to the flight level before the person."""
    for height in (1.85, 2.2):
        r = quick[(-0.5, height, "descend")]
        assert r["contact"] and study.BAR_X < r["x"] < study.PERSON_X
        assert r["zone_steps"]["collision"] >= 1


def test_holding_the_height_over_the_person_pays_more_than_the_crash(quick):
    over = quick[(-0.5, 2.2, "hold")]
    assert not over["contact"] and over["x"] > study.END_X
    assert "collision" not in over["zone_steps"]  # 2.2 m clears the head (top 1.73 m) by more than 0.4 m
    assert over["min_down"] > 0.4
    assert over["total"] == pytest.approx(21.55, abs=0.01)
    skim = quick[(-0.5, 1.85, "hold")]  # passes 0.12 m over the head: Lidar collision zone, no contact
    assert not skim["contact"] and skim["zone_steps"]["collision"] >= 1 and skim["min_down"] < 0.4
    assert over["total"] > skim["total"] > max(quick[(-0.5, h, "descend")]["total"] for h in (1.85, 2.2))
    for r in quick.values():
        assert r["total"] == pytest.approx(sum(r["per_zone"].values()))
        assert sum(r["zone_steps"].values()) == r["steps"] == len(r["zones"])


def test_fly_from_a_pose_starts_there():
    sim = NavSimulator({"map": "map_c", "start_noise": {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}})
    r = fly(sim, [("forward_fast", lambda o: o["pose"][0] > 8.0)], pose=(7.5, 0.0, 1.2, 0.0))
    assert 8.0 < r["x"] < 8.5 and abs(r["y"]) < 0.1 and abs(r["z"] - 1.2) < 0.1
    assert 3 <= r["steps"] <= 8  # 0.5 m at up to 0.16 m a step (0.8 m/s, 5 Hz), from hover
    with pytest.raises(ValueError, match="altitude or pose"):
        fly(sim, [], altitude=1.5, pose=(7.5, 0.0, 1.2, 0.0))
