"""The validation table and its choice rule (vertinav/eval/validation_table.py, recipes/tables.py mode=validation)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from vertinav.eval.seed_table import read_trials
from vertinav.eval.validation_table import render_validation_table, validation_table

ROOT = Path(__file__).resolve().parent.parent
MAPS = ("procedural:80001", "procedural:80002")


def rows_of(values: dict) -> list[dict]:
    """{method: [(td, net progress, end), ...] per map} -> trial rows (the same trials on every map)."""
    return [{"map": m, "method": method, "trial": str(i), "travel_distance": str(td), "flight_time": "100.0",
             "net_progress": str(n), "end": end}
            for method, trials in values.items() for m in MAPS for i, (td, n, end) in enumerate(trials)]


VALUES = {
    "lit_s0": [(40.0, 30.0, "time cap"), (20.0, -10.0, "collision")],  # net progress 20 (either direction), TD 30
    "lit_s1": [(60.0, 40.0, "time cap"), (60.0, 40.0, "time cap")],    # 40, TD 60
    "comb_s0": [(80.0, 10.0, "time cap"), (80.0, 10.0, "time cap")],   # 10: shuttles, TD 80
    "comb_s1": [(70.0, 20.0, "time cap"), (70.0, 20.0, "time cap")],   # 20
    "other_s0": [(999.0, 999.0, "time cap")],                          # a group the table does not name
}


def test_the_best_net_progress_is_chosen_not_the_best_td():
    t = validation_table(rows_of(VALUES), {"literal": "lit", "combined": "comb"})
    lit, comb = t["candidates"]["literal"], t["candidates"]["combined"]
    assert lit["seeds"] == [0, 1] and lit["per_seed"][0]["score"] == 20.0 and lit["per_seed"][1]["td"] == 60.0
    assert (lit["score"], lit["td"], comb["score"], comb["td"]) == (30.0, 45.0, 15.0, 75.0)
    assert lit["per_seed"][0]["per_map"]["procedural:80001"] == {"trials": 2, "td": 30.0, "net_progress": 20.0,
                                                                 "flight_time": 100.0, "collisions": 1}
    assert (lit["collisions"], lit["trials"]) == (2, 8)
    assert t["ranking"] == ["literal", "combined"] and t["tied"] == ["literal"] and t["choice"] == "literal"
    md = render_validation_table(t)
    assert "| literal **(chosen)** | 2 | 45.0 | 30.0 | 2 of 8 |" in md
    assert "| combined | 0 | 80.0 / 10.0, 100, 0/2 | 80.0 / 10.0, 100, 0/2 | 80.0 | 10.0 |" in md


def test_a_score_within_the_tie_goes_to_the_larger_td():
    values = {**VALUES, "comb_s0": [(80.0, 29.0, "time cap")] * 2, "comb_s1": [(70.0, 29.0, "time cap")] * 2}
    t = validation_table(rows_of(values), {"literal": "lit", "combined": "comb"})  # 29 is within 5 % of 30
    assert t["ranking"] == ["literal", "combined"] and t["tied"] == ["literal", "combined"]
    assert t["choice"] == "combined" and "Tied: literal, combined. Chosen: combined." in render_validation_table(t)
    assert validation_table(rows_of(values), {"literal": "lit", "combined": "comb"}, tie=0.01)["choice"] == "literal"


def test_the_compared_seeds_are_those_named():
    t = validation_table(rows_of(VALUES), {"literal": "lit", "combined": "comb"}, seeds=[1])
    assert t["candidates"]["literal"]["seeds"] == [1] and t["candidates"]["literal"]["score"] == 40.0
    with pytest.raises(ValueError, match=r"candidate 'literal': has seeds \[0, 1\], the table compares \[0, 1, 2\]"):
        validation_table(rows_of(VALUES), {"literal": "lit"}, seeds=[0, 1, 2])


@pytest.mark.parametrize("rows,candidates,message", [
    (rows_of(VALUES), {"literal": "lit", "x": "missing"}, "candidate 'x': no seeds"),
    (rows_of(VALUES)[1:], {"literal": "lit"}, "seed 0: flew different trial counts"),
    ([r for r in rows_of(VALUES) if not (r["method"] == "lit_s1" and r["map"] == MAPS[1])], {"literal": "lit"},
     r"seed 1: did not fly \['procedural:80002'\]"),
    (rows_of(VALUES) + rows_of(VALUES)[:1], {"literal": "lit"}, "lit_s0 has trial 0 twice"),
    ([{**r, "map": "map_a" if r["map"] == MAPS[1] else r["map"]} for r in rows_of(VALUES)], {"literal": "lit"},
     r"\['map_a'\] are test maps"),
    (rows_of(VALUES), {"a": "lit", "b": "lit"}, "name the same group"),
])
def test_bad_tables_are_refused(rows, candidates, message):
    with pytest.raises(ValueError, match=message):
        validation_table(rows, candidates)


def test_the_recipe_writes_the_table_and_refuses_an_unreadable_file(tmp_path, write_trials_csv):
    rows = rows_of(VALUES)
    path = write_trials_csv(rows)
    assert len(read_trials([path, path])) == 2 * len(rows)
    cmd = [sys.executable, str(ROOT / "recipes" / "tables.py"), f"inputs=[{path}]",
           "candidates=[literal:lit,comb]", "seeds=[0,1]", f"out={tmp_path / 'out'}"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    table = json.loads((tmp_path / "out" / "validation.json").read_text())
    assert table["choice"] == "literal" and list(table["candidates"]) == ["literal", "comb"]
    assert (tmp_path / "out" / "validation.md").read_text() in out.stdout
    bad = subprocess.run([*cmd[:2], f"inputs=[{tmp_path / 'none.csv'}]", *cmd[3:]], capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and bad.stderr.strip().splitlines() == [
        f"tables: cannot read {tmp_path / 'none.csv'}: No such file or directory"]
    twice = subprocess.run([*cmd[:3], "candidates=[lit,lit]", *cmd[4:]], capture_output=True, text=True, timeout=60)
    assert twice.returncode != 0 and "given twice" in twice.stderr
