"""Learning curves over seeds (vertinav/eval/curves.py, recipes/plots.py mode=curves)."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from vertinav.eval.curves import learning_curves, seed_scores, snapshot_name, split_snapshot, training_seconds

ROOT = Path(__file__).resolve().parents[1]
MAPS = ("procedural:80001", "procedural:80002")


def rows(values: dict) -> list[dict]:
    """(method, map) -> net progress of its two trials (the second flown the other way round the circuit)."""
    return [{"map": m, "method": method, "trial": t, "travel_distance": 1.0, "flight_time": 1.0, "end": "time cap",
             "net_progress": -v if t else v} for (method, m), v in values.items() for t in range(2)]


def test_names_carry_the_frames_and_the_final_checkpoint_is_the_total():
    assert snapshot_name("baseline_default", 50000, 2) == "baseline_default_f50000_s2"
    assert split_snapshot("baseline_default_f50000_s2", 150000) == ("baseline_default", 50000, 2)
    assert split_snapshot("baseline_default_s2", 150000) == ("baseline_default", 150000, 2)
    assert split_snapshot("random", 150000) is None


def test_a_seeds_score_is_its_mean_absolute_net_progress_and_the_curve_averages_seeds(tmp_path):
    values = {}
    for seed, (early, late) in enumerate([(2.0, 10.0), (4.0, 20.0), (6.0, 30.0)]):
        for m in MAPS:
            values[(snapshot_name("g", 50000, seed), m)] = early
            values[(f"g_s{seed}", m)] = late
    scores = seed_scores(rows(values), ["g"], 150000)
    assert scores == {"g": {50000: {0: 2.0, 1: 4.0, 2: 6.0}, 150000: {0: 10.0, 1: 20.0, 2: 30.0}}}
    for seed in range(3):  # 100 frames/s at every logged step: 1500 s at 150k frames
        (tmp_path / f"g_s{seed}").mkdir()
        (tmp_path / f"g_s{seed}" / "frames_per_s.csv").write_text("2000,50.0\n50000,100.0\n150000,100.0\n")
    assert training_seconds(tmp_path / "g_s0", 50000) == pytest.approx(500.0)
    assert math.isnan(training_seconds(tmp_path / "g_s0", 1000))
    curves = learning_curves(scores, {f"g_s{s}": tmp_path / f"g_s{s}" for s in range(3)}, samples=2000)
    c = curves["g"]
    assert c["frames"] == [50000, 150000] and c["mean"] == [4.0, 20.0] and c["seeds"] == [[0, 1, 2]] * 2
    assert c["minutes"] == pytest.approx([500 / 60, 1500 / 60])
    lo, hi = c["ci95"][1]
    assert 10.0 <= lo < 20.0 < hi <= 30.0


def test_a_test_map_or_a_snapshot_that_missed_a_map_is_refused():
    with pytest.raises(ValueError, match="test maps"):
        seed_scores(rows({("g_s0", "map_a"): 1.0}), ["g"], 150000)
    with pytest.raises(ValueError, match="not every map"):
        seed_scores(rows({("g_s0", MAPS[0]): 1.0, ("g_s0", MAPS[1]): 1.0, ("g_f50000_s0", MAPS[0]): 1.0}), ["g"],
                    150000)


def test_the_command_draws_the_curves_and_writes_their_figures(tmp_path):
    values = {(name, m): 5.0 * (i + 1) for i, name in enumerate(["g_f50000_s0", "g_s0", "g_f50000_s1", "g_s1"])
              for m in MAPS}
    with open(tmp_path / "t.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows(values)[0]))
        w.writeheader()
        w.writerows(rows(values))
    out = subprocess.run([sys.executable, "recipes/plots.py", "mode=curves", f"inputs=[{tmp_path / 't.csv'}]",
                          "groups=[g]", f"out={tmp_path / 'c.png'}"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads((tmp_path / "c.json").read_text())
    assert data["curves"]["g"]["mean"] == [10.0, 15.0]  # (5 + 15) / 2 at 50k, (10 + 20) / 2 at the end
    out = subprocess.run([sys.executable, "recipes/plots.py", "mode=curves", f"inputs=[{tmp_path / 't.csv'}]",
                          "groups=[g,h]", f"out={tmp_path / 'c.png'}"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode != 0 and "no flights of h" in out.stderr
