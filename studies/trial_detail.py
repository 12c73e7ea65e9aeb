"""Per-run detail of one or more evaluations' trials.csv: where the distance comes from.

    python studies/trial_detail.py runs/eval_push_s0/trials.csv [more.csv ...] [--trials 12] [--maps map_a,map_b]

For each (file, map, method), the means over its trials of ``travel_distance`` (TD),
``flight_time`` (T), ``|net_progress|`` (progress along the circuit: a drone that
shuttles travels far and makes none) and ``bars_crossed``, and the count of trials
that ended in a collision. Prints a Markdown table. ``--trials N`` keeps trials
0..N-1 (the first N of a 35-trial run are the trials of an N-trial run).
"""

from __future__ import annotations

import argparse
import collections
import csv
from pathlib import Path

import numpy as np

COLUMNS = ("travel_distance", "flight_time", "net_progress", "bars_crossed", "n_forward", "n_turn", "n_climb", "n_descend")


def read_trials(paths, trials: int | None = None, maps=None) -> list[dict]:
    rows = []
    for path in paths:
        with Path(path).open(newline="") as f:
            reader = csv.DictReader(f)
            missing = set(COLUMNS) | {"map", "method", "trial", "end"}
            missing -= set(reader.fieldnames or ())
            if missing:
                raise SystemExit(f"{path}: not a trials.csv of recipes/evaluate.py (missing {sorted(missing)})")
            rows += [{**r, "source": str(path)} for r in reader if (trials is None or int(r["trial"]) < trials)
                     and (maps is None or r["map"] in maps)]
    return rows


def detail(rows: list[dict]) -> list[dict]:
    """One line per (file, map, method) in first-seen order: means and the collision count."""
    groups = collections.defaultdict(list)
    for r in rows:
        groups[(r.get("source", ""), r["map"], r["method"])].append(r)
    return [{"source": source, "map": map_name, "method": method, **summary(rs)}
            for (source, map_name, method), rs in groups.items()]


def summary(rs: list[dict]) -> dict:
    """Trials, mean TD, T, |net progress| and bars crossed, the collision count and the action shares of ``rs``."""
    col = lambda k: np.array([float(r[k]) for r in rs])  # noqa: E731
    actions = col("n_forward") + col("n_turn") + col("n_climb") + col("n_descend")
    total = max(actions.sum(), 1.0)
    return {"trials": len(rs), "td": col("travel_distance").mean(), "t": col("flight_time").mean(),
            "net": np.abs(col("net_progress")).mean(), "bars": col("bars_crossed").mean(),
            "collisions": sum(r["end"] == "collision" for r in rs),
            "forward": col("n_forward").sum() / total,
            "vertical": (col("n_climb").sum() + col("n_descend").sum()) / total}


def markdown(lines: list[dict]) -> str:
    """A Markdown table; with a ``file`` column when the lines come from several files."""
    several = len({d["source"] for d in lines}) > 1
    head = "| map | method | TD (m) | T (s) | mean abs net progress (m) | bars crossed | collisions |"
    text = [("| file " if several else "") + head, ("|---" if several else "") + "|---|---|---|---|---|---|---|"]
    for d in sorted(lines, key=lambda d: d["map"]) if several else lines:
        text.append((f"| {d['source']} " if several else "") +
                    f"| {d['map']} | {d['method']} | {d['td']:.1f} | {d['t']:.0f} | {d['net']:.1f} | "
                    f"{d['bars']:.1f} | {d['collisions']}/{d['trials']} |")
    return "\n".join(text)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("csv", nargs="+")
    ap.add_argument("--trials", type=int, default=None)
    ap.add_argument("--maps", default=None, help="comma-separated maps (default: all in the CSVs)")
    args = ap.parse_args(argv)
    rows = read_trials(args.csv, args.trials, args.maps.split(",") if args.maps else None)
    if not rows:
        raise SystemExit("no trials left after --trials / --maps")
    print(markdown(detail(rows)))


if __name__ == "__main__":
    main()
