"""studies/scripted.py: the reward options of the scripted-flight studies."""

from __future__ import annotations

import pytest

from scripted import parse_params, parse_readings


def test_readings_start_from_the_rewards_defaults_and_add_or_override():
    assert parse_readings([], "proposed") == {"clearance_gating": {}, "cruise_altitude": {}}
    assert parse_readings([], "baseline") == {}
    got = parse_readings(["cruise_altitude:weight=0.5", "swept_path", "face_toward_cruise:min_span_deg=null,band=0.3"],
                         "proposed")
    assert got == {"clearance_gating": {}, "cruise_altitude": {"weight": 0.5}, "swept_path": {},
                   "face_toward_cruise": {"min_span_deg": None, "band": 0.3}}
    # a later --reading of the same name sets its params over the earlier ones
    assert parse_readings(["swept_path:half_width=0.4", "swept_path:half_width=0.6"], "proposed")["swept_path"] == \
        {"half_width": 0.6}


def test_literal_starts_from_no_readings():
    assert parse_readings([], "proposed", literal=True) == {}
    assert parse_readings(["swept_path"], "proposed", literal=True) == {"swept_path": {}}


def test_params_are_numbers_or_words_and_malformed_options_are_refused():
    assert parse_params(["lam=1", "collision_reward=-20"]) == {"lam": 1.0, "collision_reward": -20.0}
    with pytest.raises(SystemExit, match="key=value"):
        parse_params(["lam"])
    with pytest.raises(SystemExit, match="NAME"):
        parse_readings([":half_width=0.5"], "proposed")
    with pytest.raises(SystemExit, match="key=value"):
        parse_readings(["swept_path:half_width"], "proposed")
