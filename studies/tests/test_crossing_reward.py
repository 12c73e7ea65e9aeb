"""studies/crossing_reward.py: scripted flights over a low bar, their reward summed per zone."""

from __future__ import annotations

import pytest

import crossing_reward as study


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
    descent cost what the climb earned, and the cruise-altitude term charges every step spent high, so the
    1.85 m crossing nets about zero and stopping after the climb pays most."""
    old = study.main(["--param", "altitude_weight=0.5"])
    totals = [old[f"cross at {h} m and descend to 1.2 m"]["total"] for h in (1.85, 2.0, 2.2)]
    assert totals[0] > totals[1] > totals[2]
    assert abs(totals[0]) < 1.0
    assert old["climb to 1.7 m and stop"]["total"] > totals[0] + 2.0


def test_params_reach_the_reward():
    # without the cruise-altitude term, flying high costs nothing: the 2.2 m crossing nets more
    flat = study.main(["--param", "altitude_weight=0", "--param", "yaw_count_reset=forward"])
    assert flat["cross at 2.2 m and descend to 1.2 m"]["total"] > -5.0
    with pytest.raises(SystemExit, match="key=value"):
        study.main(["--param", "altitude_weight"])


def test_a_free_return_to_cruise_pays_every_crossing(results):
    """vertical_penalty=away_from_cruise: the descent after the bar is no longer charged, so
    every crossing nets more than under the literal reading and more than stopping; the
    stop (no return) pays the same."""
    free = study.main(["--param", "vertical_penalty=away_from_cruise"])
    stop = "climb to 1.7 m and stop"
    assert free[stop]["total"] == pytest.approx(results[stop]["total"])
    for h in (1.85, 2.0, 2.2):
        key = f"cross at {h} m and descend to 1.2 m"
        assert free[key]["total"] > results[key]["total"]
        assert free[key]["total"] > free[stop]["total"] + 5.0
        assert free[key]["per_zone"]["up"] == pytest.approx(results[key]["per_zone"]["up"])  # Eq. 9 unchanged


HIGH_TURN = "at 2.2 m before a high bar: turn back"
HIGH_UNDER = "at 2.2 m before a high bar: descend, pass under, climb to 1.2 m"


def test_high_bar_flights_end_where_planned(results):
    turn, under = results[HIGH_TURN], results[HIGH_UNDER]
    assert not turn["contact"] and turn["x"] < 15.5 and turn["z"] > 2.1  # back the way it came, still high
    assert not under["contact"] and under["x"] > 20.5 and 1.1 < under["z"] < 1.3  # past the bar (x = 19)


def test_literal_reading_pays_turning_back_at_a_high_bar_from_above(results):
    """Round 7's mechanism (studies/journal.md), scripted: from 2.2 m a high bar fills L2 and
    L3 alike, Eq. 8 reads it as a wall, and turning back nets more than going under it."""
    assert results[HIGH_TURN]["total"] > results[HIGH_UNDER]["total"]
    assert results[HIGH_UNDER]["per_zone"]["turning"] < -5.0  # the descent is charged as lambda |v_z|


def test_toward_cruise_pays_going_under_and_leaves_low_bars_alone(results):
    gated = study.main(["--param", "off_level_face=toward_cruise"])
    assert gated[HIGH_UNDER]["total"] > gated[HIGH_TURN]["total"] + 10.0
    assert gated[HIGH_UNDER]["per_zone"]["down"] > 5.0  # Eq. 9 pays the descent
    for key, r in results.items():
        if not key.startswith("at 2.2 m"):
            assert gated[key]["total"] == pytest.approx(r["total"])  # low-bar flights: same reward
