"""studies/crossing_reward.py: scripted flights over a low bar, their reward summed per zone."""

from __future__ import annotations

import pytest

import crossing_reward as study

HIGH_TURN = "at 2.2 m before a high bar: turn back"
HIGH_UNDER = "at 2.2 m before a high bar: descend, pass under, climb to 1.2 m"


@pytest.fixture(scope="module")
def results():
    return study.main([])


def test_every_crossing_clears_the_bar_and_returns_to_cruise(results):
    crossings = {k: v for k, v in results.items() if k.startswith("cross")}
    assert len(crossings) == 3
    for r in crossings.values():
        assert not r["contact"] and r["x"] > 11.0 and r["z"] < 1.3  # past the bar (x = 9.5), back down
        assert r["total"] == pytest.approx(sum(r["per_zone"].values()))
        assert r["per_zone"]["up"] > 0.0  # Eq. 9 pays the climb in front of the bar


def test_with_the_default_weight_a_clean_crossing_pays_more_than_stopping(results):
    """mu = 0.1: the low crossing nets clearly more than climbing and stopping, and each
    extra metre of height still costs (higher crossings pay less)."""
    totals = [results[f"cross at {h} m and descend to 1.2 m"]["total"] for h in (1.85, 2.0, 2.2)]
    assert totals[0] > totals[1] > totals[2]
    assert totals[0] > results["climb to 1.7 m and stop"]["total"] + 2.0


def test_with_the_old_weight_stopping_after_the_climb_pays_most():
    """mu = 0.5 (the default until round 6 of studies/journal.md): lambda = beta makes the
    descent cost what the climb earned, and the cruise-altitude term charges every step spent
    high, so the 1.85 m crossing nets about zero and stopping after the climb pays most."""
    old = study.main(["--reading", "cruise_altitude:weight=0.5"])
    totals = [old[f"cross at {h} m and descend to 1.2 m"]["total"] for h in (1.85, 2.0, 2.2)]
    assert totals[0] > totals[1] > totals[2]
    assert abs(totals[0]) < 1.0
    assert old["climb to 1.7 m and stop"]["total"] > totals[0] + 2.0


def test_the_literal_paper_pays_every_extra_metre_of_climb(results):
    """--literal (no readings): Eq. 9 pays the climb for as long as the bar is anywhere in
    L2/L3 and nothing charges flying high, so the highest crossing pays most. With the default
    readings the climb pays the same at every height (clearance gating: the up zone ends once
    the bar is out of the 0.45 m clearance band) and the cruise-altitude term charges the height."""
    literal = study.main(["--literal"])
    heights = (1.85, 2.0, 2.2)
    crossings = [f"cross at {h} m and descend to 1.2 m" for h in heights]
    up = [literal[k]["per_zone"]["up"] for k in crossings]
    assert up[0] < up[1] < up[2]
    default_up = [results[k]["per_zone"]["up"] for k in crossings]
    assert default_up == pytest.approx([default_up[0]] * 3) and default_up[0] < up[2]
    totals = [literal[k]["total"] for k in crossings]
    assert totals[0] < totals[1] < totals[2]
    assert all(literal[k]["steps"] == results[k]["steps"] for k in results)  # the same flights


def test_paper_params_reach_the_reward(results):
    """lambda = 1 (default 2): the vertical speed costs half in the high-speed and turning
    zones, so going under the high bar nets more; turning back, at level, pays the same."""
    half = study.main(["--param", "lam=1"])
    assert half[HIGH_UNDER]["total"] > results[HIGH_UNDER]["total"] + 5.0
    assert half[HIGH_TURN]["total"] == pytest.approx(results[HIGH_TURN]["total"])


def test_unknown_params_and_readings_are_refused_with_the_reason():
    with pytest.raises(SystemExit, match="(?s)unknown proposed reward parameter.*altitude_weight.*--reading"):
        study.main(["--param", "altitude_weight=0.5"])  # a reading's parameter, not the paper's
    with pytest.raises(SystemExit, match="unknown reward reading 'vertical_penalty'"):
        study.main(["--reading", "vertical_penalty"])  # removed: no kept result used it
    with pytest.raises(SystemExit, match="key=value"):
        study.main(["--param", "lam"])
    with pytest.raises(SystemExit, match="key=value"):
        study.main(["--reading", "cruise_altitude:weight"])
    with pytest.raises(SystemExit, match="takes no readings"):
        study.main(["--reward", "baseline", "--reading", "swept_path"])


def test_high_bar_flights_end_where_planned(results):
    turn, under = results[HIGH_TURN], results[HIGH_UNDER]
    assert not turn["contact"] and turn["x"] < 15.5 and turn["z"] > 2.1  # back the way it came, still high
    assert not under["contact"] and under["x"] > 20.5 and 1.1 < under["z"] < 1.3  # past the bar (x = 19)


def test_without_face_toward_cruise_turning_back_at_a_high_bar_from_above_pays_more(results):
    """Round 7's mechanism (studies/journal.md), scripted: from 2.2 m a high bar fills L2 and
    L3 alike, Eq. 8 reads it as a wall, and turning back nets more than going under it."""
    assert results[HIGH_TURN]["total"] > results[HIGH_UNDER]["total"]
    assert results[HIGH_UNDER]["per_zone"]["turning"] < -5.0  # the descent is charged as lambda |v_z|


def test_toward_cruise_pays_going_under_and_leaves_low_bars_alone(results):
    """face_toward_cruise: from above the flight level the high bar's face is the way back
    down (Eq. 9's down zone), not a wall to turn at."""
    gated = study.main(["--reading", "face_toward_cruise"])
    assert gated[HIGH_UNDER]["total"] > gated[HIGH_TURN]["total"] + 10.0
    assert gated[HIGH_UNDER]["per_zone"]["down"] > 5.0  # Eq. 9 pays the descent
    for key, r in results.items():
        if not key.startswith("at 2.2 m"):
            assert gated[key]["total"] == pytest.approx(r["total"])  # low-bar flights: same reward
