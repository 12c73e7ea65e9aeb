"""Table I over seeds (vertinav/eval/seed_table.py, recipes/tables.py mode=seeds, evaluate.py's seed_table)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vertinav.eval.seed_table import (TRIAL_COLUMNS, bootstrap_ratio_ci, bootstrap_ratio_ci_unpaired, plot_seed_spread,
                                      read_trials,
                                      render_seed_table, seed_table, split_method, spread_figure,
                                      write_trials)

ROOT = Path(__file__).resolve().parent.parent


def rows_of(values: dict) -> list[dict]:
    """{(map, method): [(td, t, net progress), ...]} -> trial rows as a trials.csv holds them (strings)."""
    return [{"map": m, "method": method, "trial": str(i), "travel_distance": str(td), "flight_time": str(t),
             "net_progress": str(n), "end": "collision"}
            for (m, method), trials in values.items() for i, (td, t, n) in enumerate(trials)]


VALUES = {
    ("map_a", "random"): [(5.0, 60.0, 1.0), (7.0, 80.0, -3.0)],
    ("map_a", "base_s0"): [(10.0, 100.0, 5.0), (30.0, 300.0, 15.0)],     # seed mean 20
    ("map_a", "base_s1"): [(40.0, 400.0, -20.0), (40.0, 400.0, 20.0)],   # 40
    ("map_a", "prop_s0"): [(50.0, 500.0, 25.0), (70.0, 700.0, 35.0)],    # 60
    ("map_a", "prop_s1"): [(100.0, 900.0, 50.0), (80.0, 800.0, 40.0)],   # 90
    ("map_a", "other_s0"): [(999.0, 1.0, 1.0)],                          # a group the table does not name
}


def test_the_table_has_the_paper_layout_seed_means_and_the_ratio_of_means():
    t = seed_table(rows_of(VALUES), {"baseline": "base", "proposed": "prop"}, samples=2000, boot_seed=3)
    a = t["A"]
    assert set(a) == {"random", "baseline", "proposed", "td_ratio", "t_ratio", "np_ratio", "paper"}
    assert a["random"]["td_mean"] == 6.0 and a["random"]["np_mean"] == 2.0  # net progress: either direction
    assert a["baseline"]["seeds"] == [0, 1] and a["baseline"]["seed_td_means"] == [20.0, 40.0]
    assert a["proposed"]["seed_td_means"] == [60.0, 90.0] and a["proposed"]["td_mean"] == 75.0
    assert a["baseline"]["seed_np_means"] == [10.0, 20.0]
    assert a["td_ratio"]["value"] == pytest.approx(75.0 / 30.0)
    assert a["t_ratio"]["value"] == pytest.approx(np.mean([600, 850]) / np.mean([200, 400]))
    lo, hi = a["td_ratio"]["ci95"]
    assert (lo, hi) == bootstrap_ratio_ci_unpaired(np.array([60.0, 90.0]), np.array([20.0, 40.0]), 2000, 3)
    # unpaired, two seeds a side: each side resamples to 60/75/90 and 20/30/40 on its own, so the interval
    # reaches the extremes 60/40 .. 90/20 (each drawn with probability 1/16, above the 2.5 % tails)
    assert lo == pytest.approx(60 / 40) and hi == pytest.approx(90 / 20)
    assert a["td_ratio"]["seeds_higher"] == 2 and a["td_ratio"]["pairs_higher"] == 1.0
    assert a["td_ratio"]["baseline_seeds"] == [0, 1]
    assert a["paper"]["td_ratio"] == pytest.approx(178.21 / 102.02)
    assert t["protocol"]["bootstrap"] == {"samples": 2000, "seed": 3, "resampled": "each row's seeds on their own, with replacement (unpaired)"}
    md = render_seed_table(t)
    assert "| A | proposed | 2 | 75.0 | 60.0-90.0 |" in md and "| A | 2.50 [1.50, 4.50] | 1.75 |" in md


def test_a_further_row_is_a_row_of_the_same_table_with_its_own_ratios_to_the_baseline(tmp_path):
    lit = {("map_a", "lit_s0"): [(20.0, 200.0, 5.0), (20.0, 200.0, 5.0)],    # seed mean 20
           ("map_a", "lit_s1"): [(60.0, 400.0, 30.0), (60.0, 400.0, 10.0)]}   # 60
    groups = {"baseline": "base", "proposed": "prop", "literal": "lit"}
    t = seed_table(rows_of({**VALUES, **lit}), groups, samples=2000, boot_seed=3)
    a = t["A"]
    assert a["literal"]["seed_td_means"] == [20.0, 60.0] and a["literal"]["np_mean"] == 12.5
    assert a["literal_td_ratio"]["value"] == pytest.approx(40.0 / 30.0)
    assert a["literal_td_ratio"]["ci95"] == list(bootstrap_ratio_ci_unpaired(np.array([20.0, 60.0]),
                                                                             np.array([20.0, 40.0]), 2000, 3))
    assert a["literal_td_ratio"]["seeds_higher"] == 1  # 60 is above the baseline's mean 30; 20 is not
    assert a["literal_td_ratio"]["pairs_higher"] == 0.5  # 60 beats 20 and 40; 20 beats neither
    # the proposed row's keys are those of a two-row table
    two = seed_table(rows_of(VALUES), {"baseline": "base", "proposed": "prop"}, samples=2000, boot_seed=3)["A"]
    assert {k: a[k] for k in two} == two and set(a) - set(two) == {"literal", "literal_td_ratio", "literal_t_ratio",
                                                                    "literal_np_ratio"}
    md = render_seed_table(t)
    assert "| A | literal | 2 | 40.0 | 20.0-60.0 |" in md
    assert "| Map | literal / baseline TD [95 % seed-bootstrap] |" in md and "| A | 1.33 [" in md
    fig = spread_figure(t)
    (ax,) = fig.axes  # one map, one panel
    assert [x.get_text() for x in ax.get_xticklabels()] == ["baseline", "proposed", "literal"]
    dots = {round(float(np.mean(line.get_xdata()))): list(line.get_ydata()) for line in ax.lines
            if line.get_marker() == "o"}
    assert dots == {0: [20.0, 40.0], 1: [60.0, 90.0], 2: [20.0, 60.0]}  # one dot per seed, at its row
    bars = sorted(float(c.get_segments()[0][0][1]) for c in ax.collections)
    assert bars == [30.0, 40.0, 75.0]  # each row's mean of seed means
    dashed = [line for line in ax.lines if line.get_linestyle() == "--"]
    assert len(dashed) == 1 and list(dashed[0].get_ydata()) == [6.0, 6.0]  # the random policy's mean
    crosses = [(float(line.get_xdata()[0]), float(line.get_ydata()[0])) for line in ax.lines
               if line.get_marker() == "x"]
    assert crosses == [(0.38, 102.02), (1.38, 178.21)]  # the paper's map A, baseline and proposed
    assert "proposed / baseline TD 2.50 [1.50, 4.50]" in ax.get_title()
    assert "literal / baseline TD 1.33 [" in ax.get_title()
    plot_seed_spread(t, tmp_path / "spread.png")
    assert (tmp_path / "spread.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("groups, match", [
    ({"baseline": "base"}, "must include baseline and proposed"),
    ({"baseline": "base", "proposed": "prop", "random": "rnd"}, "row name 'random'"),
    ({"baseline": "base", "proposed": "prop", "paper": "pp"}, "row name 'paper'"),
    ({"baseline": "base", "proposed": "prop", "protocol": "pp"}, "row name 'protocol'"),
    ({"baseline": "base", "proposed": "prop", "x_ratio": "lit"}, "not ending in _ratio"),
    ({"baseline": "base", "proposed": "prop", "lit": "base"}, "two rows read the same group"),
    ({"baseline": "base", "proposed": ""}, "row proposed: its group must be a method-name prefix"),
])
def test_rows_that_would_clash_in_the_table_are_refused(groups, match):
    with pytest.raises(ValueError, match=match):
        seed_table(rows_of(VALUES), groups)


def test_a_ratio_is_taken_over_each_rows_own_seeds_and_the_table_shows_their_means():
    """Proposed seeds 0-2 against baseline seeds 0-1: seed k of one reward shares nothing with seed k of
    another, so the ratio divides the proposed row's mean over its three seeds by the baseline's over its two,
    and the table prints both means and seed counts."""
    extra = {("map_a", "prop_s2"): [(300.0, 100.0, 1.0)]}
    t = seed_table(rows_of({**VALUES, **extra}), {"baseline": "base", "proposed": "prop"}, samples=200)
    a = t["A"]
    assert a["proposed"]["td_mean"] == pytest.approx(150.0)  # (60 + 90 + 300) / 3
    r = a["td_ratio"]
    assert r["seeds"] == [0, 1, 2] and r["baseline_seeds"] == [0, 1]
    assert r["row_mean"] == 150.0 and r["baseline_mean"] == 30.0 and r["value"] == pytest.approx(5.0)
    assert "| 3/3 | 100 % | 150.0 / 30.0 (3 / 2 seeds) |" in render_seed_table(t)


def test_a_row_with_other_seeds_than_the_baseline_still_has_its_ratio():
    only_s5 = {("map_a", "lit_s5"): [(20.0, 200.0, 5.0)]}
    t = seed_table(rows_of({**VALUES, **only_s5}), {"baseline": "base", "proposed": "prop", "literal": "lit"},
                   samples=100)
    r = t["A"]["literal_td_ratio"]
    assert r["seeds"] == [5] and r["value"] == pytest.approx(20.0 / 30.0)
    assert r["ci95"] == pytest.approx([0.5, 1.0])  # one literal seed against 20 / 30 / 40 resampled
    assert t["A"]["td_ratio"]["value"] == pytest.approx(2.5)


def test_equal_rewards_give_a_ratio_of_one_with_an_interval_of_one():
    same = {("map_b", "baseline_s0"): [(10.0, 1.0, 1.0)], ("map_b", "baseline_s1"): [(30.0, 1.0, 1.0)],
            ("map_b", "proposed_s0"): [(10.0, 1.0, 1.0)], ("map_b", "proposed_s1"): [(30.0, 1.0, 1.0)]}
    r = seed_table(rows_of(same), samples=500)["B"]["td_ratio"]
    assert r["value"] == 1.0 and r["ci95"][0] < 1.0 < r["ci95"][1] and r["seeds_higher"] == 1
    assert r["pairs_higher"] == 0.25  # of the four pairs only (30, 10) has the proposed seed ahead


def test_the_interval_is_scipys_percentile_bootstrap_and_takes_one_seed_or_an_undefined_ratio():
    from scipy import stats

    a, b = np.array([60.0, 90.0, 75.0, 20.0]), np.array([20.0, 40.0, 50.0, 30.0])
    ci = stats.bootstrap((a, b), lambda x, y, axis: x.mean(axis) / y.mean(axis), paired=True, vectorized=True,
                         n_resamples=3000, method="percentile",
                         random_state=np.random.default_rng(7)).confidence_interval
    assert bootstrap_ratio_ci(a, b, 3000, 7) == pytest.approx((ci.low, ci.high), rel=1e-12)
    assert bootstrap_ratio_ci(np.array([6.0]), np.array([3.0])) == (2.0, 2.0)  # one seed: its ratio
    lo, hi = bootstrap_ratio_ci_unpaired(np.array([6.0]), np.array([2.0, 4.0]), 2000, 0)
    assert lo == pytest.approx(1.5) and hi == pytest.approx(3.0)  # 6/4 .. 6/2: only the baseline's seeds vary
    assert np.isnan(bootstrap_ratio_ci(np.zeros(3), np.zeros(3), 200)).all()  # 0 / 0 everywhere: no interval
    with pytest.raises(ValueError, match="as many seeds a side"):
        bootstrap_ratio_ci(a, b[:3])


def test_bad_trials_are_refused_naming_what():
    rows = rows_of(VALUES)
    with pytest.raises(ValueError, match="map_a: prop_s1 has trial 0 twice"):
        seed_table(rows + [dict(rows[-3])], {"baseline": "base", "proposed": "prop"})
    with pytest.raises(ValueError, match=r"map_a: no seeds of 'baseline' \(methods named baseline_s<seed>\)"):
        seed_table(rows)


@pytest.mark.parametrize("name, parts", [("baseline_s3", ("baseline", 3)), ("d3qn_s10", ("d3qn", 10)),
                                         ("random", ("random", None)), ("norm-layer_s0", ("norm-layer", 0)),
                                         ("proposed", ("proposed", None))])
def test_method_names_carry_the_group_and_seed(name, parts):
    assert split_method(name) == parts


def test_the_command_writes_json_markdown_picture_and_the_trials_it_used(tmp_path, write_trials_csv):
    rows = rows_of(VALUES)
    path = write_trials_csv(rows)
    out = subprocess.run([sys.executable, str(ROOT / "recipes" / "tables.py"), "mode=seeds", f"inputs=[{path}]", "proposed=prop",
                          "baseline=base", f"out={tmp_path / 'out'}", "bootstrap_samples=2000",
                          "bootstrap_seed=3"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    table = json.loads((tmp_path / "out" / "table1_seeds.json").read_text())
    assert table["A"]["td_ratio"]["ci95"] == [pytest.approx(60 / 40), pytest.approx(90 / 20)]  # unpaired
    assert (tmp_path / "out" / "table1_seeds.md").read_text() in out.stdout
    assert (tmp_path / "out" / "table1_seeds.png").stat().st_size > 10_000
    kept = read_trials([tmp_path / "out" / "table1_seeds_trials.csv"])  # the rows the table was made of
    assert kept == [r for r in rows if r["method"] != "other_s0"] and len(kept) == len(rows) - 1
    lit = rows_of({("map_a", "lit_s0"): [(20.0, 200.0, 5.0)], ("map_a", "lit_s1"): [(60.0, 400.0, 30.0)]})
    with_row = subprocess.run([sys.executable, str(ROOT / "recipes" / "tables.py"), "mode=seeds",
                               f"inputs=[{path},{write_trials_csv(lit, 'lit.csv')}]", "proposed=prop", "baseline=base",
                               "rows=[literal:lit]", f"out={tmp_path / 'rows'}", "bootstrap_samples=100"],
                              capture_output=True, text=True, timeout=120)
    assert with_row.returncode == 0, with_row.stderr
    table = json.loads((tmp_path / "rows" / "table1_seeds.json").read_text())
    assert table["A"]["literal_td_ratio"]["value"] == pytest.approx(40.0 / 30.0)
    assert table["protocol"]["groups"] == {"baseline": "base", "proposed": "prop", "literal": "lit"}
    clash = subprocess.run([sys.executable, str(ROOT / "recipes" / "tables.py"), "mode=seeds", f"inputs=[{path}]", "rows=[proposed:x]",
                            f"out={tmp_path}"], capture_output=True, text=True, timeout=60)
    assert clash.returncode != 0 and "rows 'proposed:x': LABEL:GROUP or GROUP, a row other than baseline and proposed" in clash.stderr
    bad = subprocess.run([sys.executable, str(ROOT / "recipes" / "tables.py"), "mode=seeds", f"inputs=[{tmp_path / 'none.csv'}]",
                          f"out={tmp_path}"], capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and bad.stderr.strip().splitlines() == [
        f"tables: cannot read {tmp_path / 'none.csv'}: No such file or directory"]
    typo = subprocess.run([sys.executable, str(ROOT / "recipes" / "tables.py"), "mode=seeds", f"inputs=[{path}]", "proposed=prop",
                           "baseline=base", "maps=[map_a,mapb]", f"out={tmp_path / 'typo'}"],
                          capture_output=True, text=True, timeout=60)
    assert typo.returncode != 0 and typo.stderr.strip().splitlines() == [
        "tables: maps mapb: no trials on this map in the files (their maps: map_a)"]
    assert not (tmp_path / "typo").exists()  # nothing written


def test_evaluate_labels_each_seed_table_with_its_own_maps_and_trials(tmp_path):
    """Table I's maps and the generalisation maps are two tables; each names the maps and trials it holds."""
    from script_loader import load_script

    evaluate = load_script("recipes/evaluate.py")
    gen = {("procedural:95001", m): [(v, 1.0, 1.0)] * 3 for m, v in
           (("base_s0", 10.0), ("base_s1", 20.0), ("prop_s0", 30.0), ("prop_s1", 40.0))}
    cfg = {"maps": ["map_a"], "trials": 2, "flight_time_cap": 1000.0, "seed": 1234, "start_noise": {},
           "epsilon": 0.0, "generalisation": {"seeds": [95001], "trials": 3},
           "seed_table": {"name": "t", "groups": {"baseline": "base", "proposed": "prop"}}}
    evaluate.write_seed_tables(tmp_path, cfg, rows_of({**VALUES, **gen}))
    test = json.loads((tmp_path / "t.json").read_text())["protocol"]
    other = json.loads((tmp_path / "t_generalisation.json").read_text())
    assert (test["maps"], test["trials"]) == (["map_a"], 2)
    assert (other["protocol"]["maps"], other["protocol"]["trials"]) == (["procedural:95001"], 3)
    assert other["procedural:95001"]["td_ratio"]["value"] == pytest.approx(35.0 / 15.0)
    # the paper has no figures for a procedural map: its column reads "-", not nan
    ratio_line = [x for x in (tmp_path / "t_generalisation.md").read_text().splitlines()
                  if x.startswith("| procedural:95001 | 2.33 [")]
    assert len(ratio_line) == 1 and ratio_line[0].split(" | ")[2] == "-" and "nan" not in ratio_line[0]
    assert " | 1.75 | " in (tmp_path / "t.md").read_text()  # map A keeps the paper's ratio beside ours


def test_evaluate_writes_the_seed_table_from_checkpoints_named_by_seed(tmp_path):
    """Two seeds per reward (committed agents standing in for seeds), the random policy, one map, short trials."""
    cmd = [sys.executable, str(ROOT / "recipes" / "evaluate.py"), "maps=[map_a]", "generalisation=null",
           "trials=2", "flight_time_cap=5.0", "record.trials=0", "jobs=1", "threads=1", f"out_dir={tmp_path}",
           "~methods", "+methods={random: null, baseline_s0: checkpoints/d3qn_baseline.pt, "
           "baseline_s1: checkpoints/d3qn_baseline.pt, proposed_s0: checkpoints/d3qn_proposed.pt, "
           "proposed_s1: checkpoints/d3qn_proposed.pt, literal_s0: checkpoints/d3qn_proposed.pt}",
           f"seed_table={{name: seeds, out_dir: {tmp_path / 'tables'}, "
           "groups: {baseline: baseline, proposed: proposed, literal: literal}}"]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert not (tmp_path / "seeds.json").exists()  # the seed table goes to seed_table.out_dir, the trials stay
    table = json.loads((tmp_path / "tables" / "seeds.json").read_text())
    with open(tmp_path / "trials.csv", newline="") as f:
        trials = list(csv.DictReader(f))
    td = {m: np.mean([float(r["travel_distance"]) for r in trials if r["method"] == m])
          for m in ("random", "baseline_s0", "proposed_s1")}
    assert table["A"]["random"]["td_mean"] == pytest.approx(td["random"])
    assert table["A"]["baseline"]["seed_td_means"][0] == pytest.approx(td["baseline_s0"])
    assert table["A"]["proposed"]["seed_td_means"][1] == pytest.approx(td["proposed_s1"])
    assert table["A"]["proposed"]["seeds"] == [0, 1] and table["protocol"]["trials"] == 2
    assert table["A"]["literal"]["seed_td_means"] == table["A"]["proposed"]["seed_td_means"][:1]  # the same agent
    assert table["A"]["literal_td_ratio"]["seeds"] == [0]
    assert (tmp_path / "tables" / "seeds.md").exists() and (tmp_path / "tables" / "seeds.png").exists()
    assert read_trials([tmp_path / "tables" / "seeds_trials.csv"]) == trials  # every method is a row or random


def test_write_trials_round_trips_appends_under_one_header_and_refuses_rows_it_could_not_read(tmp_path):
    rows = rows_of(VALUES)
    path = tmp_path / "trials.csv"
    write_trials(path, rows[:3])
    write_trials(path, rows[3:], append=True)
    assert read_trials([path]) == rows
    assert path.read_text().count("travel_distance") == 1
    write_trials(path, rows[:2])                         # without append: a new table
    assert read_trials([path]) == rows[:2]
    fresh = tmp_path / "fresh.csv"
    write_trials(fresh, rows[:1], append=True)           # appending to no file writes the header
    assert read_trials([fresh]) == rows[:1]
    for column in TRIAL_COLUMNS:
        with pytest.raises(ValueError, match=f"lack the column '{column}'"):
            write_trials(tmp_path / "bad.csv", [{k: v for k, v in rows[0].items() if k != column}])
    with pytest.raises(ValueError, match="no trial rows"):
        write_trials(tmp_path / "empty.csv", [])
    assert not (tmp_path / "bad.csv").exists() and not (tmp_path / "empty.csv").exists()


def _tuning_block():
    from vertinav.eval.tuning import CANDIDATES
    per = {c: {"config": dict(v), "seeds": [0, 1, 2], "score": [1.0, 2.0, 3.0], "td": [2.0, 2.0, 2.0],
               "mean_score": 2.0 + i} for i, (c, v) in enumerate(CANDIDATES.items())}
    return {"tuning": {"baseline": per, "proposed": per}, "winner": {"baseline": "utd05", "proposed": "fast"}}


def test_the_final_table_keeps_the_fresh_maps_apart_and_carries_the_tuning_block():
    from vertinav.eval.seed_table import final_table, table_maps
    values = dict(VALUES)
    values.update({("procedural:700001", k[1]): v for k, v in VALUES.items() if k[1] != "other_s0"})
    values[("procedural:700001", "prop_s1")] = [(10.0, 100.0, 5.0)]  # the fresh map's own figures
    groups = {"baseline": "base", "proposed": "prop"}
    t = final_table(rows_of(values), groups, _tuning_block(), ["procedural:700001"], samples=500)
    assert table_maps(t) == ["A"] and set(t) == {"A", "protocol", "fresh", "tuning", "winner"}
    assert t["A"]["proposed"]["seed_td_means"] == [60.0, 90.0]  # no fresh trial mixed into map A
    assert table_maps(t["fresh"]) == ["procedural:700001"]
    assert t["fresh"]["procedural:700001"]["proposed"]["seed_td_means"] == [60.0, 10.0]
    assert t["winner"] == {"baseline": "utd05", "proposed": "fast"} and t["tuning"]["proposed"]["fast"]["mean_score"] == 4.0
    md = render_seed_table(t)
    assert "| proposed | fast | default 2.0, utd05 3.0, fast 4.0, in36x48 5.0 |" in md
    assert "Fresh test maps" in md and "| procedural:700001 | proposed | 2 | 35.0 |" in md
    spread_figure(t)  # the blocks are not drawn as maps


@pytest.mark.parametrize("change, message", [
    (lambda rows, tb, fresh: (rows, tb, ["procedural:700002"]), "fresh maps not flown: \\['procedural:700002'\\]"),
    (lambda rows, tb, fresh: (rows, {"winner": tb["winner"]}, fresh), "the tuning block has the keys"),
    (lambda rows, tb, fresh: (rows, {**tb, "winner": {"baseline": "utd05"}}, fresh), "rows \\['proposed'\\] have no winner"),
    (lambda rows, tb, fresh: ([r for r in rows if r["map"] != "map_a"], tb, fresh), "no trials on maps other than"),
])
def test_the_final_table_refuses_a_missing_block_or_map(change, message):
    from vertinav.eval.seed_table import final_table
    values = dict(VALUES)
    values.update({("procedural:700001", k[1]): v for k, v in VALUES.items()})
    rows, tb, fresh = change(rows_of(values), _tuning_block(), ["procedural:700001"])
    with pytest.raises(ValueError, match=message):
        final_table(rows, {"baseline": "base", "proposed": "prop"}, tb, fresh, samples=100)
