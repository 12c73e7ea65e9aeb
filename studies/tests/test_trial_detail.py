"""studies/trial_detail.py: per-run means of a trials.csv."""

import csv
from pathlib import Path

import pytest

import trial_detail as DETAIL

ROOT = Path(__file__).resolve().parents[2]

HEADER = ["map", "method", "trial", "travel_distance", "flight_time", "end", "n_forward", "n_turn", "n_climb",
          "n_descend", "net_progress", "bars_crossed"]


def write(path, rows):
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(HEADER)
        w.writerows(rows)
    return path


def test_means_collisions_and_trial_filter(tmp_path, capsys):
    p = write(tmp_path / "trials.csv", [
        ["map_a", "proposed", 0, 10.0, 100.0, "collision", 1, 1, 1, 1, -4.0, 1],
        ["map_a", "proposed", 1, 30.0, 300.0, "time cap", 1, 1, 1, 1, 2.0, 3],
        ["map_a", "proposed", 2, 500.0, 900.0, "time cap", 1, 1, 1, 1, 9.0, 9],
        ["map_b", "baseline", 0, 7.0, 70.0, "collision", 1, 1, 1, 1, 7.0, 0],
    ])
    lines = DETAIL.detail(DETAIL.read_trials([p], trials=2))
    a, b = lines
    assert (a["map"], a["method"], a["trials"]) == ("map_a", "proposed", 2)
    assert a["td"] == pytest.approx(20.0) and a["t"] == pytest.approx(200.0)
    assert a["net"] == pytest.approx(3.0)  # |net progress|: a shuttle backwards is no progress either
    assert a["bars"] == pytest.approx(2.0) and a["collisions"] == 1
    assert (b["map"], b["collisions"], b["trials"]) == ("map_b", 1, 1)
    DETAIL.main([str(p), "--maps", "map_b"])
    out = capsys.readouterr().out
    assert "| map_b | baseline | 7.0 | 70 | 7.0 | 0.0 | 1/1 |" in out and "map_a" not in out
    # two files with the same method names stay apart, each named
    q = write(tmp_path / "other.csv", [["map_b", "baseline", 0, 99.0, 70.0, "time cap", 1, 1, 1, 1, 7.0, 0]])
    DETAIL.main([str(p), str(q), "--maps", "map_b"])
    out = capsys.readouterr().out
    assert f"| {p} | map_b | baseline | 7.0 |" in out and f"| {q} | map_b | baseline | 99.0 |" in out


def test_committed_table_matches_its_summary():
    import json

    lines = DETAIL.detail(DETAIL.read_trials([ROOT / "docs" / "results" / "trials.csv"], maps=["map_a"]))
    table = json.loads((ROOT / "docs" / "results" / "table1.json").read_text())
    for d in lines:
        assert d["td"] == pytest.approx(table["A"][d["method"]]["td_mean"], rel=1e-6)


def test_foreign_csv_and_empty_selection_are_clear_errors(tmp_path):
    bad = tmp_path / "other.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(SystemExit, match="not a trials.csv"):
        DETAIL.main([str(bad)])
    good = write(tmp_path / "trials.csv", [["map_a", "proposed", 0, 1.0, 1.0, "time cap", 1, 1, 1, 1, 0.0, 0]])
    with pytest.raises(SystemExit, match="no trials left"):
        DETAIL.main([str(good), "--maps", "map_z"])


def test_seed_behaviour_names_what_each_run_does(tmp_path, capsys):
    import seed_behaviour as BEHAVIOUR

    # forward, turn, climb, descend counts per trial
    p = write(tmp_path / "trials.csv", [
        ["map_a", "baseline_s0", 0, 12.0, 1000.0, "time cap", 2, 0, 49, 49, 1.0, 0],   # bobs in place
        ["map_a", "baseline_s0", 1, 14.0, 1000.0, "time cap", 2, 0, 49, 49, -1.0, 0],
        ["map_a", "baseline_s1", 0, 300.0, 500.0, "collision", 80, 10, 5, 5, 250.0, 4],  # fast, then hits
        ["map_a", "baseline_s1", 1, 200.0, 300.0, "time cap", 80, 10, 5, 5, 150.0, 3],
        ["map_a", "d3qn_s0", 0, 400.0, 1000.0, "time cap", 70, 20, 5, 5, -390.0, 12],   # laps the other way
        ["map_a", "d3qn_s0", 1, 380.0, 1000.0, "time cap", 70, 20, 5, 5, 300.0, 10],
        ["map_a", "d3qn_s1", 0, 300.0, 1000.0, "time cap", 60, 40, 0, 0, 20.0, 8],      # back and forth
        ["map_a", "d3qn_s1", 1, 100.0, 1000.0, "time cap", 60, 40, 0, 0, 10.0, 2],
        ["map_b", "d3qn_s1", 0, 5.0, 10.0, "collision", 1, 0, 0, 0, 5.0, 0],           # another map: left out
        ["map_a", "random", 0, 4.0, 30.0, "collision", 25, 25, 25, 25, 4.0, 0],
    ])
    lines = BEHAVIOUR.per_run(read := DETAIL.read_trials([p], maps=["map_a"]))
    assert len(read) == 9
    got = {d["run"]: d for d in lines}
    assert {k: d["behaviour"] for k, d in got.items() if k != "random"} == {
        "baseline_s0": "stays", "baseline_s1": "crashes", "d3qn_s0": "advances", "d3qn_s1": "shuttles"}
    assert got["baseline_s0"]["vertical"] == pytest.approx(0.98) and got["baseline_s0"]["forward"] == pytest.approx(0.02)
    assert got["d3qn_s0"]["net"] == pytest.approx(345.0) and got["d3qn_s1"]["trials"] == 2
    assert BEHAVIOUR.counts(lines)["d3qn"] == {"advances": 1, "shuttles": 1}
    BEHAVIOUR.main([str(p), "--maps", "map_a", "--counts"])
    out = capsys.readouterr().out
    assert "| baseline_s0 | 2 | 13.0 | 1000 | 1.0 | 0.0 | 0/2 | 2% | 98% | stays |" in out
    assert "random" not in out  # the random policy has no seed to diagnose
    assert "baseline: 1 crashes, 1 stays, 0 advances, 0 shuttles (of 2 seeds)" in out
    with pytest.raises(SystemExit, match="no trials of a trained run"):
        BEHAVIOUR.main([str(p), "--maps", "map_z"])
