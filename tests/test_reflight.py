"""vertinav.eval.reflight: the comparison of new flights with kept trial rows (no flight here; the flights
themselves are checked in tests/test_committed_table.py)."""

import pytest

from vertinav.eval.reflight import kept_trials, refly, reflight_mismatches

KEPT = {0: {"end": "collision", "flight_time": "12.400", "travel_distance": "8.100"},
        1: {"end": "time cap", "flight_time": "1000.0", "travel_distance": "140.0"}}


def _flown(changes=None):
    rows = [{"end": "collision", "flight_time": 12.4, "travel_distance": 8.1},
            {"end": "time cap", "flight_time": 30.0, "travel_distance": 21.0}]  # still flying at the 30 s cap
    for (i, key), value in (changes or {}).items():
        rows[i][key] = value
    return rows


def test_flights_that_match_the_kept_rows_give_no_mismatch():
    assert reflight_mismatches(_flown(), KEPT, 30.0) == ([], 1)
    assert reflight_mismatches(_flown({(0, "flight_time"): 12.4005}), KEPT, 30.0) == ([], 1)  # within 1e-3


@pytest.mark.parametrize("changes,message", [
    ({(0, "end"): "time cap"}, "trial 0: ends in 'time cap', kept 'collision'"),
    ({(0, "flight_time"): 12.5}, "trial 0: flight_time 12.500, kept 12.400"),
    ({(0, "travel_distance"): 8.0}, "trial 0: travel_distance 8.000, kept 8.100"),
    ({(1, "end"): "collision", (1, "flight_time"): 17.0}, "trial 1: ends in 'collision' at 17.00 s; kept, it flew past 30.0 s"),
    ({(1, "flight_time"): 25.0}, "trial 1: ends in 'time cap' at 25.00 s"),
])
def test_a_diverged_flight_is_named(changes, message):
    mismatches, ended = reflight_mismatches(_flown(changes), KEPT, 30.0)
    assert ended == 1 and len(mismatches) == 1 and mismatches[0].startswith(message)


def test_a_trial_missing_from_the_kept_table_is_a_mismatch():
    assert reflight_mismatches(_flown(), {0: KEPT[0]}, 30.0) == (["trial 1: not in the kept table"], 1)


def test_kept_trials_reads_one_method_on_one_map(tmp_path):
    path = tmp_path / "trials.csv"
    path.write_text("map,method,trial,end,flight_time,travel_distance\n"
                    "map_a,x,0,collision,1.0,2.0\nmap_a,y,0,collision,1.0,2.0\nmap_b,x,1,time cap,9.0,3.0\n")
    assert list(kept_trials(path, "x", "map_a")) == [0] and kept_trials(path, "x", "map_b")[1]["end"] == "time cap"


def test_the_random_policy_needs_a_camera_pipeline():
    with pytest.raises(ValueError, match="image_from"):
        refly(None, "random", "map_a", 1, 1.0)
