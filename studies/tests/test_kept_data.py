"""The kept trials in studies/data/ give the figures the studies found (studies/journal.md).

The figures are pinned here against the data, not against the journal's prose: a reworded
sentence fails nothing, a changed trial file or a changed compare_seeds does. Seed pairs 1-3
were trained twice; their second greedy trials give the per-seed means kept from the first
(greedy_td_s1-4.json): a 150k-frame run is a function of its seed.
"""

import csv
import json
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SEEDS = ROOT / "studies" / "data" / "seeds"
# seed 0 of the default reward: Table I's trials (absolute, so SEEDS / TABLE1 is TABLE1)
TABLE1 = str(ROOT / "docs" / "results" / "trials.csv")


def seed_means(path, trials=12):
    totals = defaultdict(list)
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            if int(row["trial"]) < trials:
                totals[(row["map"], row["method"])].append(float(row["travel_distance"]))
    return {key: sum(v) / len(v) for key, v in totals.items()}


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_retrained_seed_pairs_reproduce_their_first_means(seed):
    quoted = json.loads((SEEDS / "greedy_td_s1-4.json").read_text())["means"]
    measured = seed_means(SEEDS / f"greedy_s{seed}.csv")
    for map_name, groups in quoted.items():
        for group, per_seed in groups.items():
            got = measured[(map_name, f"{group}_s{seed}")]
            assert round(got, 1) == per_seed[str(seed)], (map_name, group, got)


def _compare_seeds():
    import importlib.util

    spec = importlib.util.spec_from_file_location("compare_seeds", ROOT / "studies" / "compare_seeds.py")
    recipe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(recipe)
    return recipe


# greedy trials of the default reward, pairs 0-3: seed 0 is the committed pair, whose first 12 trials of Table I are these
GREEDY_0_3 = [TABLE1] + [f"greedy_s{s}.csv" for s in (1, 2, 3)]

# the journal's Summary table: (trials files, pair, metric) -> ratios of seed means on A / B / C
SUMMARY_ROWS = [
    ([f"push_s{s}.csv" for s in range(6)], ("mu01", "baseline"), "travel_distance", "1.92 / 2.98 / 3.45"),
    ([f"push_s{s}.csv" for s in range(6)], ("mu01", "baseline"), "flight_time", "1.79 / 3.77 / 4.41"),
    ([f"push_s{s}.csv" for s in range(6)], ("mu01", "baseline"), "abs_net_progress", "1.54 / 1.70 / 1.64"),
    (["pushtrained_push_s0.csv", "pushtrained_push_s1.csv"], ("pushmu01", "pushbase"), "travel_distance", "1.31 / 0.87 / 4.27"),
    (["pushtrained_push_s0.csv", "pushtrained_push_s1.csv"], ("pushmu01", "pushbase"), "flight_time", "1.64 / 1.20 / 2.34"),
    (["pushtrained_push_s0.csv", "pushtrained_push_s1.csv"], ("pushmu01", "pushbase"), "abs_net_progress", "1.16 / 0.71 / 5.93"),
    ([f"pushtrained{v}_push_s{s}.csv" for v in ("", "_nolidarend") for s in range(3)], ("pushnl", "pushbase"), "travel_distance", "2.21 / 1.68 / 5.57"),
    ([f"pushtrained{v}_push_s{s}.csv" for v in ("", "_nolidarend") for s in range(3)], ("pushnl", "pushbase"), "flight_time", "2.85 / 2.34 / 4.35"),
    ([f"pushtrained{v}_push_s{s}.csv" for v in ("", "_nolidarend") for s in range(3)], ("pushnl", "pushbase"), "abs_net_progress", "0.61 / 0.60 / 1.84"),
    # off_level_face=toward_cruise (face_s<s>) against the default (mu01_s<s>), pairs 1 and 4, with the push
    ([f"{v}push_s{s}.csv" for v in ("", "face_") for s in (1, 4)], ("face", "baseline"), "travel_distance", "0.46 / 0.73 / 0.33"),
    ([f"{v}push_s{s}.csv" for v in ("", "face_") for s in (1, 4)], ("face", "baseline"), "flight_time", "0.71 / 1.35 / 0.70"),
    ([f"{v}push_s{s}.csv" for v in ("", "face_") for s in (1, 4)], ("face", "baseline"), "abs_net_progress", "0.61 / 0.71 / 0.30"),
    ([f"{v}push_s{s}.csv" for v in ("", "facewide_") for s in (1, 4)], ("facewide", "baseline"), "travel_distance", "1.22 / 1.63 / 1.65"),
    ([f"{v}push_s{s}.csv" for v in ("", "facewide_") for s in (1, 4)], ("facewide", "baseline"), "flight_time", "1.53 / 2.17 / 2.36"),
    ([f"{v}push_s{s}.csv" for v in ("", "facewide_") for s in (1, 4)], ("facewide", "baseline"), "abs_net_progress", "1.65 / 1.61 / 1.78"),
    # wide faces on pairs 0, 1, 2, 4 against the default on the same pairs
    ([f"{v}push_s{s}.csv" for v in ("", "facewide_") for s in (0, 1, 2, 4)], ("facewide", "baseline"), "travel_distance", "1.17 / 1.55 / 1.65"),
    ([f"{v}push_s{s}.csv" for v in ("", "facewide_") for s in (0, 1, 2, 4)], ("facewide", "baseline"), "flight_time", "1.06 / 2.23 / 2.16"),
    ([f"{v}push_s{s}.csv" for v in ("", "facewide_") for s in (0, 1, 2, 4)], ("facewide", "baseline"), "abs_net_progress", "1.57 / 1.52 / 1.76"),
    ([f"{v}push_s{s}.csv" for v in ("", "facewide_") for s in range(6)], ("facewide", "baseline"), "travel_distance", "1.67 / 2.12 / 2.18"),
    ([f"{v}push_s{s}.csv" for v in ("", "facewide_") for s in range(6)], ("facewide", "baseline"), "flight_time", "1.49 / 2.74 / 2.73"),
    ([f"{v}push_s{s}.csv" for v in ("", "facewide_") for s in range(6)], ("facewide", "baseline"), "abs_net_progress", "2.08 / 2.10 / 2.28"),
    # the swept-path turning zone (path05_s<s>) on pairs 0-3, with the push and greedy
    ([f"{v}push_s{s}.csv" for v in ("", "path05_") for s in range(4)], ("path05", "baseline"), "travel_distance", "3.20 / 4.28 / 3.44"),
    ([f"{v}push_s{s}.csv" for v in ("", "path05_") for s in range(4)], ("path05", "baseline"), "flight_time", "2.21 / 3.88 / 4.75"),
    ([f"{v}push_s{s}.csv" for v in ("", "path05_") for s in range(4)], ("path05", "baseline"), "abs_net_progress", "5.36 / 4.35 / 3.33"),
    ([f"push_s{s}.csv" for s in range(4)], ("mu01", "baseline"), "travel_distance", "2.89 / 4.78 / 6.58"),
    (GREEDY_0_3 + [f"path05_greedy_s{s}.csv" for s in range(4)], ("path05", "baseline"), "travel_distance", "2.17 / 6.14 / 4.32"),
    (GREEDY_0_3 + [f"path05_greedy_s{s}.csv" for s in range(4)], ("path05", "baseline"), "flight_time", "1.63 / 2.35 / 3.15"),
    (GREEDY_0_3 + [f"path05_greedy_s{s}.csv" for s in range(4)], ("path05", "baseline"), "abs_net_progress", "5.76 / 5.98 / 4.12"),
    (GREEDY_0_3, ("mu01", "baseline"), "travel_distance", "1.48 / 3.84 / 4.90"),
    # the swept path on all six pairs; seed 4's default greedy trials are kept only as TD means
    ([f"{v}push_s{s}.csv" for v in ("", "path05_") for s in range(6)], ("path05", "baseline"), "travel_distance", "2.26 / 2.92 / 2.48"),
    ([f"{v}push_s{s}.csv" for v in ("", "path05_") for s in range(6)], ("path05", "baseline"), "flight_time", "2.04 / 3.20 / 3.43"),
    ([f"{v}push_s{s}.csv" for v in ("", "path05_") for s in range(6)], ("path05", "baseline"), "abs_net_progress", "2.63 / 2.74 / 1.93"),
    (GREEDY_0_3 + ["greedy_s5.csv"] + [f"path05_greedy_s{s}.csv" for s in range(6)], ("path05", "baseline"), "travel_distance", "1.41 / 1.78 / 1.55", ["--seed-means", "greedy_td_s4.json"]),
    (GREEDY_0_3 + ["greedy_s5.csv"], ("mu01", "baseline"), "travel_distance", "1.04 / 1.29 / 1.86", ["--seed-means", "greedy_td_s4.json"]),
    (GREEDY_0_3 + ["greedy_s5.csv"] + [f"path05_greedy_s{s}.csv" for s in (0, 1, 2, 3, 5)], ("path05", "baseline"), "flight_time", "1.43 / 2.29 / 2.55"),
    (GREEDY_0_3 + ["greedy_s5.csv"] + [f"path05_greedy_s{s}.csv" for s in (0, 1, 2, 3, 5)], ("path05", "baseline"), "abs_net_progress", "5.66 / 5.47 / 4.26"),
    (GREEDY_0_3 + ["greedy_s5.csv"], ("mu01", "baseline"), "flight_time", "1.45 / 2.46 / 2.68"),
    (GREEDY_0_3 + ["greedy_s5.csv"], ("mu01", "baseline"), "abs_net_progress", "2.88 / 2.92 / 3.00"),
    # the swept path without the Lidar episode end (path05nl_s<s>), pairs 0 and 3
    ([TABLE1, "greedy_s3.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("path05", "path05nl") for s in (0, 3)], ("path05nl", "baseline"), "travel_distance", "6.90 / 8.65 / 10.86"),
    ([TABLE1, "greedy_s3.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("path05", "path05nl") for s in (0, 3)], ("path05nl", "baseline"), "abs_net_progress", "2.67 / 1.49 / 2.23"),
    ([TABLE1, "greedy_s3.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("path05", "path05nl") for s in (0, 3)], ("path05", "baseline"), "travel_distance", "4.92 / 3.96 / 3.68"),
    ([TABLE1, "greedy_s3.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("path05", "path05nl") for s in (0, 3)], ("path05", "baseline"), "abs_net_progress", "4.67 / 3.69 / 3.56"),
    ([TABLE1, "greedy_s3.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("path05", "path05nl") for s in (0, 3)], ("mu01", "baseline"), "travel_distance", "4.83 / 6.03 / 5.36"),
    ([TABLE1, "greedy_s3.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("path05", "path05nl") for s in (0, 3)], ("mu01", "baseline"), "abs_net_progress", "3.59 / 5.19 / 3.93"),
    ([f"{v}push_s{s}.csv" for v in ("", "path05_", "path05nl_") for s in (0, 3)], ("path05nl", "baseline"), "travel_distance", "4.65 / 7.98 / 10.17"),
    ([f"{v}push_s{s}.csv" for v in ("", "path05_", "path05nl_") for s in (0, 3)], ("path05nl", "baseline"), "abs_net_progress", "2.21 / 1.78 / 2.46"),
    ([f"{v}push_s{s}.csv" for v in ("", "path05_", "path05nl_") for s in (0, 3)], ("path05", "baseline"), "travel_distance", "3.47 / 1.54 / 2.83"),
    ([f"{v}push_s{s}.csv" for v in ("", "path05_", "path05nl_") for s in (0, 3)], ("path05", "baseline"), "abs_net_progress", "3.72 / 1.50 / 2.67"),
    ([f"{v}push_s{s}.csv" for v in ("", "path05_", "path05nl_") for s in (0, 3)], ("mu01", "baseline"), "travel_distance", "4.07 / 6.32 / 7.61"),
    ([f"{v}push_s{s}.csv" for v in ("", "path05_", "path05nl_") for s in (0, 3)], ("mu01", "baseline"), "abs_net_progress", "3.57 / 4.60 / 5.71"),
    # the combined reading (combo_s<s>), pairs 0 and 3, greedy
    ([TABLE1, "greedy_s3.csv", "combo_greedy_s0.csv", "combo_greedy_s3.csv"], ("combo", "baseline"), "travel_distance", "5.97 / 7.60 / 4.72"),
    ([TABLE1, "greedy_s3.csv", "combo_greedy_s0.csv", "combo_greedy_s3.csv"], ("combo", "baseline"), "abs_net_progress", "5.41 / 6.40 / 3.20"),
    # the combined reading on all six pairs, with the push
    ([f"{v}push_s{s}.csv" for v in ("", "combo_", "path05_") for s in range(6)], ("combo", "baseline"), "travel_distance", "2.39 / 4.44 / 3.26"),
    ([f"{v}push_s{s}.csv" for v in ("", "combo_", "path05_") for s in range(6)], ("combo", "baseline"), "flight_time", "1.95 / 4.26 / 3.65"),
    ([f"{v}push_s{s}.csv" for v in ("", "combo_", "path05_") for s in range(6)], ("combo", "baseline"), "abs_net_progress", "2.41 / 2.81 / 1.90"),
    ([f"{v}push_s{s}.csv" for v in ("", "combo_", "path05_") for s in range(6)], ("combo", "mu01"), "abs_net_progress", "1.56 / 1.66 / 1.16"),
    ([f"{v}push_s{s}.csv" for v in ("", "combo_", "path05_") for s in range(6)], ("combo", "mu01"), "travel_distance", "1.24 / 1.49 / 0.94"),
    # the combined reading on all six pairs, greedy
    (GREEDY_0_3 + ["greedy_s5.csv"] + [f"combo_greedy_s{s}.csv" for s in range(6)], ("combo", "baseline"), "travel_distance", "1.49 / 2.02 / 2.19", ["--seed-means", "greedy_td_s4.json"]),
    (GREEDY_0_3 + ["greedy_s5.csv"] + [f"combo_greedy_s{s}.csv" for s in range(6)] + [f"path05_greedy_s{s}.csv" for s in range(6)], ("combo", "mu01"), "travel_distance", "1.43 / 1.56 / 1.18", ["--seed-means", "greedy_td_s4.json"]),
    (GREEDY_0_3 + ["greedy_s5.csv"] + [f"combo_greedy_s{s}.csv" for s in range(6)] + [f"path05_greedy_s{s}.csv" for s in range(6)], ("combo", "path05"), "travel_distance", "1.05 / 1.13 / 1.42", ["--seed-means", "greedy_td_s4.json"]),
    (GREEDY_0_3 + [f"combo_greedy_s{s}.csv" for s in range(4)], ("combo", "baseline"), "travel_distance", "2.30 / 6.16 / 6.10"),
    (GREEDY_0_3 + ["greedy_s5.csv"] + [f"combo_greedy_s{s}.csv" for s in (0, 1, 2, 3, 5)], ("combo", "baseline"), "flight_time", "1.39 / 2.75 / 2.25"),
    (GREEDY_0_3 + ["greedy_s5.csv"] + [f"combo_greedy_s{s}.csv" for s in (0, 1, 2, 3, 5)], ("combo", "baseline"), "abs_net_progress", "5.24 / 3.83 / 3.88"),
    (GREEDY_0_3 + ["greedy_s5.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("combo", "path05") for s in (0, 1, 2, 3, 5)], ("combo", "path05"), "abs_net_progress", "0.93 / 0.70 / 0.91"),
    # the combined reading with a 48 x 64 camera (cam64_s<s>), pairs 0 and 3
    ([TABLE1, "greedy_s3.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("cam64", "combo") for s in (0, 3)], ("cam64", "baseline"), "travel_distance", "7.46 / 7.11 / 4.59"),
    ([TABLE1, "greedy_s3.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("cam64", "combo") for s in (0, 3)], ("cam64", "baseline"), "abs_net_progress", "6.88 / 6.68 / 3.80"),
    ([TABLE1, "greedy_s3.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("cam64", "combo") for s in (0, 3)], ("cam64", "baseline"), "flight_time", "1.66 / 1.75 / 2.68"),
    ([TABLE1, "greedy_s3.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("cam64", "combo") for s in (0, 3)], ("cam64", "combo"), "travel_distance", "1.25 / 0.94 / 0.97"),
    ([TABLE1, "greedy_s3.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("cam64", "combo") for s in (0, 3)], ("cam64", "combo"), "abs_net_progress", "1.27 / 1.05 / 1.19"),
    ([TABLE1, "greedy_s3.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("cam64", "combo") for s in (0, 3)], ("cam64", "combo"), "flight_time", "1.03 / 1.06 / 2.81"),
    ([f"{v}push_s{s}.csv" for v in ("", "cam64_", "combo_") for s in (0, 3)], ("cam64", "baseline"), "travel_distance", "5.15 / 6.16 / 7.73"),
    ([f"{v}push_s{s}.csv" for v in ("", "cam64_", "combo_") for s in (0, 3)], ("cam64", "baseline"), "abs_net_progress", "5.46 / 6.11 / 6.05"),
    ([f"{v}push_s{s}.csv" for v in ("", "cam64_", "combo_") for s in (0, 3)], ("cam64", "baseline"), "flight_time", "1.90 / 3.87 / 7.14"),
    ([f"{v}push_s{s}.csv" for v in ("", "cam64_", "combo_") for s in (0, 3)], ("combo", "baseline"), "travel_distance", "4.61 / 6.79 / 3.49"),
    ([f"{v}push_s{s}.csv" for v in ("", "cam64_", "combo_") for s in (0, 3)], ("cam64", "combo"), "travel_distance", "1.12 / 0.91 / 2.21"),
    ([f"{v}push_s{s}.csv" for v in ("", "cam64_", "combo_") for s in (0, 3)], ("cam64", "combo"), "abs_net_progress", "1.14 / 1.02 / 2.10"),
    ([f"{v}push_s{s}.csv" for v in ("", "cam64_", "combo_") for s in (0, 3)], ("cam64", "combo"), "flight_time", "1.12 / 0.91 / 2.44"),
    ([TABLE1, "greedy_s2.csv", "greedy_s3.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("cam64", "combo") for s in (0, 2, 3)], ("cam64", "combo"), "travel_distance", "1.22 / 0.89 / 1.01"),
    ([TABLE1, "greedy_s2.csv", "greedy_s3.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("cam64", "combo") for s in (0, 2, 3)], ("cam64", "baseline"), "travel_distance", "6.13 / 5.39 / 6.62"),
    ([TABLE1, "greedy_s2.csv", "greedy_s3.csv"] + [f"{v}_greedy_s{s}.csv" for v in ("cam64", "combo") for s in (0, 2, 3)], ("combo", "baseline"), "travel_distance", "5.03 / 6.08 / 6.59"),
    # camera-matched pairs, the combined reading and the baseline reward both at 48 x 64 (cam64base_s<s>), pairs 0, 2, 3
    ([f"{v}_greedy_s{s}.csv" for v in ("cam64", "cam64base") for s in (0, 2, 3)], ("cam64", "cam64base"), "travel_distance", "1.68 / 2.12 / 3.88"),
    ([f"{v}_greedy_s{s}.csv" for v in ("cam64", "cam64base") for s in (0, 2, 3)], ("cam64", "cam64base"), "abs_net_progress", "1.59 / 2.50 / 2.25"),
    ([f"{v}_greedy_s{s}.csv" for v in ("cam64", "cam64base") for s in (0, 2, 3)], ("cam64", "cam64base"), "flight_time", "1.88 / 3.29 / 14.08"),
    ([f"{v}_push_s{s}.csv" for v in ("cam64", "cam64base") for s in (0, 2, 3)], ("cam64", "cam64base"), "travel_distance", "3.20 / 4.17 / 8.95"),
    ([f"{v}_push_s{s}.csv" for v in ("cam64", "cam64base") for s in (0, 2, 3)], ("cam64", "cam64base"), "abs_net_progress", "3.00 / 4.07 / 5.30"),
    ([f"{v}_push_s{s}.csv" for v in ("cam64", "cam64base") for s in (0, 2, 3)], ("cam64", "cam64base"), "flight_time", "3.50 / 4.63 / 14.20"),
    ([TABLE1, "greedy_s2.csv", "greedy_s3.csv"] + [f"cam64base_greedy_s{s}.csv" for s in (0, 2, 3)], ("cam64base", "baseline"), "travel_distance", "3.65 / 2.54 / 1.71"),
    ([TABLE1, "greedy_s2.csv", "greedy_s3.csv"] + [f"cam64base_greedy_s{s}.csv" for s in (0, 2, 3)], ("cam64base", "baseline"), "flight_time", "1.09 / 0.50 / 0.25"),
    ([f"{v}push_s{s}.csv" for v in ("", "cam64base_") for s in (0, 2, 3)], ("cam64base", "baseline"), "travel_distance", "1.86 / 1.24 / 0.98"),
    ([f"{v}push_s{s}.csv" for v in ("", "cam64_", "combo_") for s in (0, 2, 3)], ("cam64", "combo"), "travel_distance", "1.16 / 0.79 / 1.70"),
    ([f"{v}push_s{s}.csv" for v in ("", "cam64_", "combo_") for s in (0, 2, 3)], ("cam64", "baseline"), "travel_distance", "5.95 / 5.18 / 8.78"),
    ([f"{v}push_s{s}.csv" for v in ("", "cam64_", "combo_") for s in (0, 2, 3)], ("combo", "baseline"), "travel_distance", "5.11 / 6.57 / 5.16"),
    ([f"push_s{s}.csv" for s in (0, 1, 2, 4)], ("mu01", "baseline"), "travel_distance", "1.71 / 2.54 / 3.62"),
    ([f"push_s{s}.csv" for s in (0, 1, 2, 4)], ("mu01", "baseline"), "flight_time", "1.56 / 2.99 / 4.40"),
    ([f"push_s{s}.csv" for s in (0, 1, 2, 4)], ("mu01", "baseline"), "abs_net_progress", "1.37 / 1.41 / 1.71"),
    (["push_s1.csv", "push_s4.csv"], ("mu01", "baseline"), "travel_distance", "1.02 / 1.49 / 2.30"),
    (["push_s1.csv", "push_s4.csv"], ("mu01", "baseline"), "flight_time", "1.60 / 2.58 / 3.65"),
    (["push_s1.csv", "push_s4.csv"], ("mu01", "baseline"), "abs_net_progress", "0.54 / 0.31 / 0.34"),
]


@pytest.mark.parametrize("files,pair,metric,quoted,extra", [row if len(row) == 5 else (*row, []) for row in SUMMARY_ROWS])
def test_summary_ratios_come_from_the_kept_trials(files, pair, metric, quoted, extra):
    recipe = _compare_seeds()
    extra = [str(SEEDS / a) if a.endswith(".json") else a for a in extra]  # e.g. --seed-means FILE
    args = [str(SEEDS / f) for f in files] + ["--alias", "proposed=mu01_s0", "--alias", "baseline=baseline_s0",
                                             "--pair", *pair, "--metric", metric, "--trials", "12", *extra]
    text = recipe.main(args)
    ratios = [line.split("|")[2].strip() for line in text.splitlines()
              if line.startswith(("| map_a | ", "| map_b | ", "| map_c | ")) and line.split("|")[2].strip()[:1].isdigit()]
    assert " / ".join(ratios) == quoted


def _collisions_on(path, map_name):
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["map"] == map_name and int(r["trial"]) < 12]
    assert len(rows) == 12
    return sum(r["end"] == "collision" for r in rows)


def test_the_48x64_camera_crash_counts_on_map_c():
    """The combined reading crashes on C at 36 x 48 and not at 48 x 64 (seeds 0 and 3)."""
    counts = {(cam, kind): sum(_collisions_on(SEEDS / f"{cam}_{kind}_s{s}.csv", "map_c") for s in (0, 3))
              for cam in ("combo", "cam64") for kind in ("greedy", "push")}
    assert counts == {("combo", "greedy"): 20, ("cam64", "greedy"): 0, ("combo", "push"): 21, ("cam64", "push"): 6}


def _vertical_action_share(path, method):
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["method"] == method and int(r["trial"]) < 12
                and r["map"] in ("map_a", "map_b", "map_c")]
    assert len(rows) == 36
    vertical = sum(int(r["n_climb"]) + int(r["n_descend"]) for r in rows)
    return vertical / sum(int(r["n_forward"]) + int(r["n_turn"]) + int(r["n_climb"]) + int(r["n_descend"]) for r in rows)


def test_the_bobbing_baseline_is_one_run_not_the_reward():
    """Baseline seed 0 bobs in place at 36 x 48 (Table I's), and flies forward at 48 x 64."""
    bobbing = _vertical_action_share(TABLE1, "baseline")
    flying = _vertical_action_share(SEEDS / "cam64base_greedy_s0.csv", "cam64base_s0")
    assert (round(bobbing, 3), round(flying, 3)) == (0.974, 0.033)


def test_the_camera_matched_table1_of_seed_0():
    """Table I's protocol (35 trials) on the seed-0 pair, both rewards at 48 x 64."""
    table = json.loads((SEEDS.parent / "cam64_s0" / "table1.json").read_text())
    for m in "ABC":
        assert all(table[m][method]["trials"] == 35 for method in ("random", "baseline", "proposed"))
        assert table[m]["proposed"]["td_mean"] > table[m]["baseline"]["td_mean"] > table[m]["random"]["td_mean"]
    td = " / ".join(f"{table[m]['proposed']['td_mean'] / table[m]['baseline']['td_mean']:.2f}" for m in "ABC")
    t = " / ".join(f"{table[m]['proposed']['t_mean'] / table[m]['baseline']['t_mean']:.2f}" for m in "ABC")
    assert (td, t) == ("1.19 / 1.51 / 1.89", "1.16 / 3.10 / 7.97")
    with open(SEEDS.parent / "cam64_s0" / "trials.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == 3 * 3 * 35


def test_a_kept_validation_checkpoint_flies_its_kept_trials():
    """checkpoints/validation/ holds the slim final weights of the validation runs: seed 3 of the random-shift
    ablation flies its 12 kept trials on procedural:80002 again (the validation protocol, to a 40 s cap), and
    each trial that ended before 40 s ends the same way, at the same time and distance."""
    from vertinav.eval.reflight import kept_trials, refly, reflight_mismatches

    kept = kept_trials(ROOT / "studies" / "data" / "validation" / "shift1.csv", "shift1_s3", "procedural:80002")
    assert len(kept) == 12
    results = refly(ROOT / "checkpoints" / "validation" / "shift1_s3.pt", "shift1_s3", "procedural:80002", 12, 40.0)
    assert reflight_mismatches(results, kept, 40.0) == ([], 3)  # trials 2, 5 and 6 collide before 40 s


# docs/training.md's ablations on the validation maps: (trial files, extra arguments, pair) -> per metric, the
# lines studies/compare_seeds.py prints over all three maps (seed means, then the ratio with its interval)
VALIDATION = ROOT / "studies" / "data" / "validation"
S99 = ["--alias", "proposed=default_s99"]  # the committed agent (a seed 0 of an earlier revision) as the 36 x 48 default's s99
ABLATIONS = {
    "input: 24 x 32 against 36 x 48": (
        ["default_36x48.csv", "in24x32.csv"], S99, ("in24x32", "default"), {
            "travel_distance": ["| all maps | default | s0 47.8, s1 46.9, s99 75.0 | 56.6 |",
                                "| all maps | in24x32 | s0 53.4, s1 67.6, s2 50.0, s3 52.2 | 55.8 |",
                                "| all maps | 0.99 | 4 and 3 seeds | 0.75-1.28 |"],
            "abs_net_progress": ["| all maps | default | s0 49.5, s1 35.4, s99 36.4 | 40.5 |",
                                 "| all maps | in24x32 | s0 19.0, s1 60.3, s2 26.0, s3 54.1 | 39.8 |",
                                 "| all maps | 0.98 | 4 and 3 seeds | 0.55-1.45 |"]}),
    "the convolutions' geometry: patch4 against stride2": (
        ["in24x32.csv", "patch4.csv"], [], ("patch4", "in24x32"), {
            "travel_distance": ["| all maps | patch4 | s0 17.3, s1 58.1, s2 28.4 | 34.6 |",
                                "| all maps | 0.62 | 3 and 4 seeds | 0.32-1.03 |"],
            "abs_net_progress": ["| all maps | patch4 | s0 11.9, s1 61.2, s2 27.3 | 33.4 |",
                                 "| all maps | 0.84 | 3 and 4 seeds | 0.30-1.80 |"]}),
    "random shift, seeds 0-3": (
        ["in24x32.csv", "shift1.csv"], [], ("shift1", "in24x32"), {
            "travel_distance": ["| all maps | shift1 | s0 49.5, s1 47.2, s2 54.4, s3 48.5 | 49.9 |",
                                "| all maps | 0.89 | 4 and 4 seeds | 0.78-1.01 |"],
            "abs_net_progress": ["| all maps | shift1 | s0 50.9, s1 37.6, s2 39.4, s3 50.2 | 44.5 |",
                                 "| all maps | 1.12 | 4 and 4 seeds | 0.76-2.00 |"]}),
    "the ten-seed check: six seeds of the default against the 36 x 48 default": (
        ["in24x32.csv", "in24x32_s4-5.csv", "default_36x48.csv"], S99, ("in24x32", "default"), {
            "travel_distance": ["| all maps | in24x32 | s0 53.4, s1 67.6, s2 50.0, s3 52.2, s4 27.6, s5 63.3 | 52.3 |",
                                "| all maps | 0.93 | 6 and 3 seeds | 0.66-1.25 |"],
            "abs_net_progress": ["| all maps | in24x32 | s0 19.0, s1 60.3, s2 26.0, s3 54.1, s4 27.4, s5 18.5 | 34.2 |",
                                 "| all maps | default | s0 49.5, s1 35.4, s99 36.4 | 40.5 |",
                                 "| all maps | 0.85 | 6 and 3 seeds | 0.53-1.26 |"]}),
    "random shift seeds 0-3 against six seeds of the default": (
        ["in24x32.csv", "in24x32_s4-5.csv", "shift1.csv"], [], ("shift1", "in24x32"), {
            "travel_distance": ["| all maps | 0.95 | 4 and 6 seeds | 0.80-1.21 |"],
            "abs_net_progress": ["| all maps | 1.30 | 4 and 6 seeds | 0.89-2.08 |"]}),
    "random shift, six seeds against six": (
        ["in24x32.csv", "in24x32_s4-5.csv", "shift1.csv", "shift1_s4-5.csv"], [], ("shift1", "in24x32"), {
            "travel_distance": ["| all maps | shift1 | s0 49.5, s1 47.2, s2 54.4, s3 48.5, s4 32.1, s5 98.3 | 55.0 |",
                                "| all maps | 1.05 | 6 and 6 seeds | 0.75-1.52 |"],
            "abs_net_progress": ["| all maps | shift1 | s0 50.9, s1 37.6, s2 39.4, s3 50.2, s4 33.2, s5 102.5 | 52.3 |",
                                 "| all maps | 1.53 | 6 and 6 seeds | 0.94-2.64 |"]}),
    "LayerNorm, seeds 0-3, against the default's seeds 0-3": (
        ["in24x32.csv", "layer.csv"], [], ("layer", "in24x32"), {
            "travel_distance": ["| all maps | layer | s0 84.8, s1 67.2, s2 40.9, s3 80.4 | 68.3 |",
                                "| all maps | 1.22 | 4 and 4 seeds | 0.89-1.55 |"],
            "abs_net_progress": ["| all maps | layer | s0 71.1, s1 25.6, s2 7.2, s3 13.5 | 29.4 |",
                                 "| all maps | 0.74 | 4 and 4 seeds | 0.23-1.68 |"]}),
    "LayerNorm, seeds 0-3, against six seeds of the default": (
        ["in24x32.csv", "in24x32_s4-5.csv", "layer.csv"], [], ("layer", "in24x32"), {
            "travel_distance": ["| all maps | 1.31 | 4 and 6 seeds | 0.92-1.78 |"],
            "abs_net_progress": ["| all maps | 0.86 | 4 and 6 seeds | 0.28-1.93 |"]}),
    "the combined reading, seeds 0-2, against six seeds of the clearance_cruise reading (docs/training.md)": (
        ["in24x32.csv", "in24x32_s4-5.csv", "combined.csv"], [], ("combined", "in24x32"), {
            "travel_distance": ["| all maps | combined | s0 92.0, s1 46.9, s2 99.9 | 79.6 |",
                                "| all maps | 1.52 | 3 and 6 seeds | 0.93-2.16 |"],
            "abs_net_progress": ["| all maps | combined | s0 96.8, s1 49.2, s2 102.0 | 82.7 |",
                                 "| all maps | 2.42 | 3 and 6 seeds | 1.42-4.07 |"]}),
    "the ten-seed check of the recipe (the combined reading), seeds 0-4, against six seeds of clearance_cruise": (
        ["in24x32.csv", "in24x32_s4-5.csv", "combined.csv", "combined_s3-4.csv"], [], ("combined", "in24x32"), {
            "travel_distance": ["| all maps | combined | s0 92.0, s1 46.9, s2 99.9, s3 55.0, s4 70.5 | 72.9 |",
                                "| all maps | 1.39 | 5 and 6 seeds | 1.01-1.92 |"],
            "abs_net_progress": ["| all maps | combined | s0 96.8, s1 49.2, s2 102.0, s3 59.8, s4 55.8 | 72.7 |",
                                 "| all maps | 2.13 | 5 and 6 seeds | 1.37-3.52 |"]}),
    "the ten-seed check of the recipe, seeds 0-9, against six seeds of clearance_cruise": (
        ["in24x32.csv", "in24x32_s4-5.csv", "combined.csv", "combined_s3-4.csv", "combined_s5.csv", "combined_s6.csv",
         "combined_s7.csv", "combined_s8.csv", "combined_s9.csv"], [], ("combined", "in24x32"), {
            "travel_distance": ["| all maps | combined | s0 92.0, s1 46.9, s2 99.9, s3 55.0, s4 70.5, s5 58.0, s6 52.3, "
                                "s7 59.0, s8 79.6, s9 92.8 | 70.6 |", "| all maps | 1.35 | 10 and 6 seeds | 1.06-1.77 |"],
            "abs_net_progress": ["| all maps | combined | s0 96.8, s1 49.2, s2 102.0, s3 59.8, s4 55.8, s5 61.6, "
                                 "s6 47.4, s7 52.7, s8 83.0, s9 99.0 | 70.7 |",
                                 "| all maps | 2.07 | 10 and 6 seeds | 1.38-3.31 |"]}),
    "shrink-and-perturb resets, seeds 0-2, against the recipe's ten seeds": (
        ["combined.csv", "combined_s3-4.csv", "combined_s5.csv", "combined_s6.csv", "combined_s7.csv", "combined_s8.csv",
         "combined_s9.csv", "reset.csv"], [], ("reset", "combined"), {
            "travel_distance": ["| all maps | reset | s0 6.0, s1 50.2, s2 56.9 | 37.7 |",
                                "| all maps | 0.53 | 3 and 10 seeds | 0.09-0.86 |"],
            "abs_net_progress": ["| all maps | reset | s0 5.9, s1 53.4, s2 60.3 | 39.9 |",
                                 "| all maps | 0.56 | 3 and 10 seeds | 0.09-0.92 |"]}),
    "shrink-and-perturb resets, seeds 0-2, against the recipe's seeds 0-2": (
        ["combined.csv", "reset.csv"], [], ("reset", "combined"), {
            "travel_distance": ["| all maps | 0.47 | 3 and 3 seeds | 0.08-0.88 |"],
            "abs_net_progress": ["| all maps | 0.48 | 3 and 3 seeds | 0.07-0.89 |"]}),
    "the update-to-data ratio 0.25 (the recipe's), seeds 0-9, against the recipe's ten seeds at 0.5": (
        ["combined.csv", "combined_s3-4.csv", "combined_s5.csv", "combined_s6.csv", "combined_s7.csv", "combined_s8.csv",
         "combined_s9.csv", "utd4.csv"], [], ("utd4", "combined"), {
            "travel_distance": ["| all maps | utd4 | s0 84.1, s1 72.2, s2 84.1, s3 51.6, s4 53.0, s5 85.0, s6 94.2, "
                                "s7 61.6, s8 54.0, s9 100.1 | 74.0 |", "| all maps | 1.05 | 10 and 10 seeds | 0.84-1.30 |"],
            "abs_net_progress": ["| all maps | utd4 | s0 73.2, s1 76.3, s2 91.2, s3 46.4, s4 52.4, s5 86.7, s6 97.3, "
                                 "s7 67.1, s8 57.9, s9 108.8 | 75.7 |",
                                 "| all maps | 1.07 | 10 and 10 seeds | 0.84-1.36 |"]}),
    "the update-to-data ratio 0.25, seeds 0-9, against 0.5 at equal training time (seeds 1-4 at 90k frames)": (
        ["utd4.csv", "utd8_equal_time.csv"], [], ("utd4", "utd8t"), {
            "travel_distance": ["| all maps | utd8t | s1 45.7, s2 70.5, s3 26.0, s4 14.9 | 39.3 |",
                                "| all maps | 1.88 | 10 and 4 seeds | 1.18-3.77 |"],
            "abs_net_progress": ["| all maps | utd8t | s1 37.8, s2 71.8, s3 24.0, s4 14.1 | 36.9 |",
                                 "| all maps | 2.05 | 10 and 4 seeds | 1.23-4.18 |"]}),
    "the fast learner with the stride2 convolutions (12 x 16, hidden 64, direct loss, collection beside learning), "
    "seeds 0-9, against the recipe's ten seeds at 0.5": (
        ["combined.csv", "combined_s3-4.csv", "combined_s5.csv", "combined_s6.csv", "combined_s7.csv", "combined_s8.csv",
         "combined_s9.csv", "in12.csv"], [], ("in12", "combined"), {
            "travel_distance": ["| all maps | in12 | s0 43.1, s1 100.5, s2 67.6, s3 75.3, s4 62.3, s5 82.6, s6 100.7, "
                                "s7 65.1, s8 73.7, s9 58.6 | 72.9 |", "| all maps | 1.03 | 10 and 10 seeds | 0.83-1.28 |"],
            "abs_net_progress": ["| all maps | in12 | s0 45.2, s1 109.2, s2 53.9, s3 27.5, s4 65.6, s5 89.5, s6 102.4, "
                                 "s7 69.4, s8 13.7, s9 37.8 | 61.4 |", "| all maps | 0.87 | 10 and 10 seeds | 0.59-1.22 |"]}),
    "the fast learner (12 x 16, patch4 of 16 channels, hidden 64, direct loss, collection beside learning), seeds "
    "0-6, against the recipe's ten seeds at 0.5": (
        ["combined.csv", "combined_s3-4.csv", "combined_s5.csv", "combined_s6.csv", "combined_s7.csv", "combined_s8.csv",
         "combined_s9.csv", "in12p4.csv"], [], ("in12p4", "combined"), {
            "travel_distance": ["| all maps | in12p4 | s0 89.3, s1 77.0, s2 97.7, s3 29.3, s4 121.3, s5 77.4, s6 67.7 "
                                "| 80.0 |", "| all maps | 1.13 | 7 and 10 seeds | 0.82-1.50 |"],
            "abs_net_progress": ["| all maps | in12p4 | s0 93.1, s1 81.5, s2 102.4, s3 32.1, s4 130.1, s5 81.9, "
                                 "s6 70.9 | 84.6 |", "| all maps | 1.20 | 7 and 10 seeds | 0.86-1.61 |"]}),
    "the fast learner's seven seeds against the default recipe's ten (0.25)": (
        ["utd4.csv", "in12p4.csv"], [], ("in12p4", "utd4"), {
            "travel_distance": ["| all maps | 1.08 | 7 and 10 seeds | 0.79-1.41 |"],
            "abs_net_progress": ["| all maps | 1.12 | 7 and 10 seeds | 0.82-1.47 |"]}),
    "the fast learner's ten seeds (seeds 7-9: the tuned Table I's, flown on the validation maps) against the "
    "default recipe's ten (0.25): 7 over the ten-seed check's 40.5 m": (
        ["utd4.csv", "in12p4.csv", *(f"../tuning/proposed_fast_s{s}.csv" for s in (7, 8, 9))],
        [a for s in (7, 8, 9) for a in ("--alias", f"proposed_fast_s{s}=in12p4_s{s}")], ("in12p4", "utd4"), {
            "travel_distance": ["| all maps | 1.06 | 10 and 10 seeds | 0.83-1.33 |"],
            "abs_net_progress": ["| all maps | in12p4 | s0 93.1, s1 81.5, s2 102.4, s3 32.1, s4 130.1, s5 81.9, "
                                 "s6 70.9, s7 81.2, s8 39.1, s9 27.2 | 73.9 |",
                                 "| all maps | 0.98 | 10 and 10 seeds | 0.71-1.30 |"]}),
    "the fast learner at 0.25 (studies/config/fast_utd025.yaml), ten seeds against the default recipe's ten (0.25): "
    "8 over the ten-seed check's 40.5 m": (
        ["utd4.csv", *(f"../candidates/fast_utd025_s{s}.csv" for s in range(10))], [], ("fast_utd025", "utd4"), {
            "travel_distance": ["| all maps | 0.94 | 10 and 10 seeds | 0.74-1.19 |"],
            "abs_net_progress": ["| all maps | fast_utd025 | s0 75.9, s1 24.2, s2 8.1, s3 113.3, s4 74.3, s5 61.8, "
                                 "s6 55.5, s7 82.1, s8 99.4, s9 46.2 | 64.1 |",
                                 "| all maps | 0.85 | 10 and 10 seeds | 0.58-1.16 |"]}),
    "the fast learner's seven seeds against the same learner's ten with the stride2 convolutions": (
        ["in12.csv", "in12p4.csv"], [], ("in12p4", "in12"), {
            "travel_distance": ["| all maps | 1.10 | 7 and 10 seeds | 0.80-1.42 |"],
            "abs_net_progress": ["| all maps | 1.38 | 7 and 10 seeds | 0.94-2.09 |"]}),
    "the stride2 fast learner's ten seeds against the default recipe's ten (0.25)": (
        ["utd4.csv", "in12.csv"], [], ("in12", "utd4"), {
            "travel_distance": ["| all maps | 0.99 | 10 and 10 seeds | 0.81-1.21 |"],
            "abs_net_progress": ["| all maps | 0.81 | 10 and 10 seeds | 0.56-1.12 |"]}),
}
# the kept validation trial files: (rows: seeds x 3 maps x 12 trials, collisions among them)
VALIDATION_FILES = {"patch4.csv": (3 * 3 * 12, 11), "shift1.csv": (4 * 3 * 12, 43),
                    "in24x32_s4-5.csv": (2 * 3 * 12, 10), "shift1_s4-5.csv": (2 * 3 * 12, 9),
                    "layer.csv": (4 * 3 * 12, 10), "combined.csv": (3 * 3 * 12, 20),
                    "literal.csv": (3 * 3 * 12, 2), "combined_s3-4.csv": (2 * 3 * 12, 14),
                    "combined_s5.csv": (3 * 12, 1), "combined_s6.csv": (3 * 12, 0),
                    "combined_s7.csv": (3 * 12, 7), "combined_s8.csv": (3 * 12, 1),
                    "combined_s9.csv": (3 * 12, 0), "reset.csv": (3 * 3 * 12, 20),
                    "utd4.csv": (10 * 3 * 12, 65), "utd8_equal_time.csv": (4 * 3 * 12, 9),
                    "in12.csv": (10 * 3 * 12, 68), "in12p4.csv": (7 * 3 * 12, 37)}


@pytest.mark.parametrize("metric", ["travel_distance", "abs_net_progress"])
@pytest.mark.parametrize("ablation", ABLATIONS)
def test_the_validation_ablations_give_their_figures(ablation, metric):
    import compare_seeds

    files, extra, pair, lines = ABLATIONS[ablation]
    text = compare_seeds.main([*(str(VALIDATION / f) for f in files), *extra, "--pair", *pair, "--all-maps",
                               "--unpaired", "--metric", metric])
    for line in lines[metric]:
        assert line in text


@pytest.mark.parametrize("name", VALIDATION_FILES)
def test_the_kept_validation_trials_have_their_collisions(name):
    with open(VALIDATION / name, newline="") as f:
        rows = list(csv.DictReader(f))
    assert (len(rows), sum(r["end"] == "collision" for r in rows)) == VALIDATION_FILES[name]


def test_the_committed_validation_table_is_rebuilt_from_the_kept_trials(tmp_path):
    """docs/results/validation.{json,md}, the table that chose the recipe's reading (studies/table1_v1/protocol.md),
    come out of the kept trials byte for byte, and they choose the combined reading."""
    import subprocess
    import sys

    committed = ROOT / "docs" / "results"
    files = json.loads((committed / "validation.json").read_text())["trials_files"]
    assert files == [f"studies/data/validation/{n}.csv" for n in ("in24x32", "combined", "literal")]
    out = subprocess.run([sys.executable, "recipes/tables.py", "mode=validation",
                          f"inputs=[{','.join(files)}]", "candidates=[default:in24x32,literal,combined]",
                          "seeds=[0,1,2]", f"out={tmp_path}", "name=validation"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    for suffix in (".json", ".md"):
        assert (tmp_path / f"validation{suffix}").read_text() == (committed / f"validation{suffix}").read_text()
    table = json.loads((committed / "validation.json").read_text())
    scores = {c: (round(v["score"], 1), round(v["td"], 1), v["collisions"]) for c, v in table["candidates"].items()}
    assert scores == {"default": (35.1, 57.0, 5), "literal": (29.5, 35.3, 2), "combined": (82.7, 79.6, 20)}
    assert table["choice"] == "combined" and table["tied"] == ["combined"]


def test_the_resets_ablations_checkpoint_flies_its_kept_trials():
    """docs/training.md's resets ablation: seed 1's slim final weights fly its first 6 kept trials on
    procedural:80001 again to 20 s; trials 0 and 5 collide before it (at 4.0 and 13.0 s), the same way."""
    from vertinav.eval.reflight import kept_trials, refly, reflight_mismatches

    kept = kept_trials(VALIDATION / "reset.csv", "reset_s1", "procedural:80001")
    assert len(kept) == 12
    results = refly(ROOT / "checkpoints" / "validation" / "reset_s1.pt", "reset_s1", "procedural:80001", 6, 20.0)
    assert reflight_mismatches(results, kept, 20.0) == ([], 2)


def test_the_update_to_data_ablations_checkpoint_flies_its_kept_trials():
    """docs/training.md's update-to-data ratio ablation (the recipe's 0.25): seed 4's slim final weights fly its
    first 3 kept trials on procedural:80001 again to 50 s; trials 0 and 2 collide before it (at 48.8 and 32.6 s)."""
    from vertinav.eval.reflight import kept_trials, refly, reflight_mismatches

    kept = kept_trials(VALIDATION / "utd4.csv", "utd4_s4", "procedural:80001")
    assert len(kept) == 12
    results = refly(ROOT / "checkpoints" / "validation" / "utd4_s4.pt", "utd4_s4", "procedural:80001", 3, 50.0)
    assert reflight_mismatches(results, kept, 50.0) == ([], 2)


@pytest.mark.parametrize("metric, line", [("travel_distance", "| all maps | 1.66 | 4/4 | 1.28-2.56 |"),
                                          ("abs_net_progress", "| all maps | 1.80 | 4/4 | 1.38-2.92 |")])
def test_the_equal_time_pairs_of_the_update_to_data_ratio_give_their_figures(metric, line):
    """docs/training.md: seeds 1-4 trained side by side at 0.25 and 0.5; 0.25 at 150k frames against 0.5 at
    the 90k frames it had reached in the same training time, seed paired with seed."""
    import compare_seeds

    text = compare_seeds.main([str(VALIDATION / "utd4.csv"), str(VALIDATION / "utd8_equal_time.csv"),
                               "--pair", "utd4", "utd8t", "--all-maps", "--metric", metric])
    assert line in text


def test_the_equal_time_snapshot_flies_its_kept_trials():
    """docs/training.md's equal-time row: seed 2's UTD 0.5 snapshot at 90k frames flies its first 5 kept trials on
    procedural:80003 again to 35 s; trials 0 and 4 collide before it (at 33.4 and 19.2 s)."""
    from vertinav.eval.reflight import kept_trials, refly, reflight_mismatches

    kept = kept_trials(VALIDATION / "utd8_equal_time.csv", "utd8t_s2", "procedural:80003")
    assert len(kept) == 12
    results = refly(ROOT / "checkpoints" / "validation" / "utd8t_s2.pt", "utd8t_s2", "procedural:80003", 5, 35.0)
    assert reflight_mismatches(results, kept, 35.0) == ([], 2)


@pytest.mark.parametrize("metric, line", [("travel_distance", "| all maps | 1.03 | 5/10 | 0.78-1.38 |"),
                                          ("abs_net_progress", "| all maps | 0.87 | 5/10 | 0.54-1.33 |")])
def test_the_fast_learner_s_seed_pairs_give_their_figures(metric, line):
    """docs/training.md, "The fast learner": the stride2 seeds 0-9 at 12 x 16 against the recipe's seeds 0-9 at 0.5,
    paired."""
    import compare_seeds

    files = ["combined.csv", "combined_s3-4.csv", "combined_s5.csv", "combined_s6.csv", "combined_s7.csv",
             "combined_s8.csv", "combined_s9.csv", "in12.csv"]
    text = compare_seeds.main([*(str(VALIDATION / f) for f in files), "--pair", "in12", "combined", "--all-maps",
                               "--metric", metric])
    assert line in text


def test_the_fast_learner_flies_its_kept_trials():
    """docs/training.md's fast learner with the stride2 convolutions: seed 2's slim weights fly their first 4 kept
    trials on procedural:80002 again to 55 s; trials 2 and 3 collide before it (at 12.4 and 52.0 s)."""
    from vertinav.eval.reflight import kept_trials, refly, reflight_mismatches

    kept = kept_trials(VALIDATION / "in12.csv", "in12_s2", "procedural:80002")
    assert len(kept) == 12
    results = refly(ROOT / "checkpoints" / "validation" / "in12_s2.pt", "in12_s2", "procedural:80002", 4, 55.0)
    assert reflight_mismatches(results, kept, 55.0) == ([], 2)


def test_the_patch4_fast_learner_flies_its_kept_trials():
    """docs/training.md's fast learner (``--config-name fast``: 12 x 16, patch4 of 16 channels): seed 0's slim weights
    fly their first 4 kept trials on procedural:80003 again to 115 s; trials 1 and 3 collide before it (at 39.8 and
    110.8 s)."""
    from vertinav.eval.reflight import kept_trials, refly, reflight_mismatches

    kept = kept_trials(VALIDATION / "in12p4.csv", "in12p4_s0", "procedural:80003")
    assert len(kept) == 12
    results = refly(ROOT / "checkpoints" / "validation" / "in12p4_s0.pt", "in12p4_s0", "procedural:80003", 4, 115.0)
    assert reflight_mismatches(results, kept, 115.0) == ([], 2)
