"""Seed-level comparison of training runs from one evaluation's trials.csv.

    python recipes/evaluate.py trials=12 generalisation=null record.trials=0 out_dir=runs/eval_seeds \\
        'methods={proposed_s0: ..., proposed_s1: ..., baseline_s0: ..., baseline_s1: ...}'
    python studies/compare_seeds.py runs/eval_seeds/trials.csv [more.csv ...] [--alias proposed=proposed_s0]
        [--trials 12] [--pair proposed baseline] [--metric flight_time] [--out runs/eval_seeds/seeds.md]
        [--seed-means studies/data/seeds/greedy_td_s1-4.json] [--all-maps] [--unpaired]

Methods named ``<group>_s<seed>`` are grouped (``proposed_s0``, ``proposed_s1`` ->
``proposed``). For each map: every run's mean TD, the group's mean and std over
its runs (a seed is one sample: the trials of one run are not independent draws
of the method), the ratio of the proposed and baseline group means over the
seeds both have with a 95% seed-bootstrap interval (seed pairs resampled with
replacement), and in how many of those seed pairs proposed beats baseline.
Prints a Markdown table. ``--metric`` picks the trials.csv column compared
(default ``travel_distance``, TD; ``flight_time`` is Table I's T). ``abs_net_progress``,
the absolute ``net_progress`` of each trial, tells laps from shuttles: TD counts a drone
that flies back and forth between two bars as far as one that laps the circuit.

Several CSVs can be merged (the same protocol seed flies the same trials), with
``--alias OLD=NEW`` renaming a method of them (e.g. the ``proposed`` of the
35-trial Table I run to ``proposed_s0``) and ``--trials N`` keeping trials 0..N-1
(the first N trials of a 35-trial run are those of an N-trial run).

``--all-maps`` adds a row ``all maps``: per run, the mean over the maps of its per-map means (the
validation score of a recipe). ``--unpaired`` compares two recipes rather than seed pairs: the
ratio of the groups' seed means with each group's seeds resampled on their own
(:func:`vertinav.eval.seed_table.bootstrap_ratio_ci_unpaired`).

``--seed-means FILE`` adds runs whose trials are no longer at hand, from a JSON
``{"metric": ..., "trials": N, "means": {map: {group: {seed: mean}}}}`` of their
per-seed means (e.g. a table of an earlier round of studies/journal.md); a seed that a CSV also
has is an error, and so is a file made for another metric or trial count.
"""

from __future__ import annotations

import argparse
import collections
import csv
from pathlib import Path

import numpy as np

from vertinav.eval.seed_table import bootstrap_ratio_ci, bootstrap_ratio_ci_unpaired, group_trials


# derived metrics: name -> (trials.csv column, transform of its value)
DERIVED = {"abs_net_progress": ("net_progress", abs)}


def seed_means(rows: list[dict], metric: str = "travel_distance") -> dict:
    """``{map: {group: {seed: mean of metric}}}`` from trials.csv rows (metric: a numeric column, or a DERIVED one)."""
    column, transform = DERIVED.get(metric, (metric, float))
    if rows and column not in rows[0]:
        numeric = [k for k in rows[0] if k not in ("map", "method", "trial", "end")]
        raise SystemExit(f"--metric {metric!r} is not a column of trials.csv; columns: {', '.join(numeric)}"
                         f"; derived: {', '.join(DERIVED)}")
    try:  # <group>_s<seed> runs, grouped as the library's seed table groups them
        per_run = group_trials(rows, None, random=None)
    except ValueError as err:
        raise SystemExit(f"compare_seeds: {err}") from None
    if not per_run:
        raise SystemExit("no method is named <group>_s<seed> (e.g. proposed_s0) in this trials.csv")
    td = collections.defaultdict(lambda: collections.defaultdict(dict))
    for (map_name, group, seed), trials in per_run.items():
        td[map_name][group][seed] = float(np.mean([float(transform(float(t[column]))) for t in trials.values()]))
    return td


def merge_seed_means(td: dict, path: str, metric: str, trials: int | None) -> dict:
    """Add the per-seed means of a ``--seed-means`` JSON file to a :func:`seed_means` table."""
    import json

    try:
        data = json.loads(Path(path).read_text())
        means, file_metric, file_trials = data["means"], data["metric"], data["trials"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise SystemExit(f"--seed-means {path}: not a seed-means file ({err})") from None
    if file_metric != metric or (trials is not None and file_trials != trials):
        raise SystemExit(f"--seed-means {path} holds {file_metric} over {file_trials} trials, "
                         f"not {metric} over {trials} trials")
    for map_name, groups in means.items():
        for group, by_seed in groups.items():
            for seed, value in by_seed.items():
                have = td[map_name][group]
                if int(seed) in have:
                    raise SystemExit(f"--seed-means {path}: {map_name} {group}_s{seed} is already given (by a trials.csv or another --seed-means file)")
                have[int(seed)] = float(value)
    return td


def with_all_maps(td: dict) -> dict:
    """``td`` and a row ``all maps``: per run, the mean over the maps of its per-map means (runs flown on every map)."""
    maps = list(td)
    out = dict(td)
    allm = collections.defaultdict(dict)
    for group in {g for m in maps for g in td[m]}:
        seeds = set.intersection(*(set(td[m].get(group, {})) for m in maps))
        for seed in seeds:
            allm[group][seed] = float(np.mean([td[m][group][seed] for m in maps]))
    out["all maps"] = allm
    return out


def render(td: dict, a: str = "proposed", b: str = "baseline", metric: str = "travel_distance",
           unpaired: bool = False) -> str:
    label = {"travel_distance": "TD per seed (m)", "flight_time": "T per seed (s)",
             "abs_net_progress": "abs net progress per seed (m)"}.get(metric, f"{metric} per seed")
    lines = [f"| map | group | {label} | mean over seeds | std over seeds |", "|---|---|---|---|---|"]
    ratios = []
    for map_name, groups in td.items():
        for group, by_seed in sorted(groups.items()):
            v = np.array([by_seed[s] for s in sorted(by_seed)])
            per = ", ".join(f"s{s} {by_seed[s]:.1f}" for s in sorted(by_seed))
            lines.append(f"| {map_name} | {group} | {per} | {v.mean():.1f} | {v.std(ddof=1) if len(v) > 1 else 0:.1f} |")
        pa, pb = groups.get(a, {}), groups.get(b, {})
        common = sorted(set(pa) & set(pb))
        if unpaired and pa and pb:  # two recipes: every seed of each, resampled on their own
            va, vb = np.array(list(pa.values())), np.array(list(pb.values()))
            lo, hi = bootstrap_ratio_ci_unpaired(va, vb)
            ratios.append(f"| {map_name} | {va.mean() / vb.mean():.2f} | {len(va)} and {len(vb)} seeds "
                          f"| {lo:.2f}-{hi:.2f} |")
        elif common:
            wins = sum(pa[s] > pb[s] for s in common)
            va, vb = np.array([pa[s] for s in common]), np.array([pb[s] for s in common])  # paired seeds only
            lo, hi = bootstrap_ratio_ci(va, vb)
            ratios.append(f"| {map_name} | {va.mean() / vb.mean():.2f} | {wins}/{len(common)} | {lo:.2f}-{hi:.2f} |")
    if ratios:
        lines += ["", f"| map | {a}/{b} ratio of seed means | {'seeds' if unpaired else f'seeds where {a} > {b}'} "
                  f"| 95% seed-bootstrap interval{' (each group resampled on its own)' if unpaired else ''} |",
                  "|---|---|---|---|", *ratios]
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("trials_csv", nargs="+")
    ap.add_argument("--alias", action="append", default=[], help="OLD=NEW method rename")
    ap.add_argument("--trials", type=int, default=None, help="keep trials 0..N-1 of every run")
    ap.add_argument("--pair", nargs=2, default=("proposed", "baseline"), metavar=("A", "B"),
                    help="the two groups whose ratio of seed means is reported (A / B)")
    ap.add_argument("--metric", default="travel_distance",
                    help="trials.csv column to compare: travel_distance (TD, default), flight_time (T), ...; "
                         "or abs_net_progress (|net_progress|)")
    ap.add_argument("--seed-means", action="append", default=[], help="JSON of per-seed means to add")
    ap.add_argument("--out", default=None)
    ap.add_argument("--all-maps", action="store_true", help="add a row: per run the mean over every map")
    ap.add_argument("--unpaired", action="store_true",
                    help="two recipes, not seed pairs: resample each group's seeds on their own")
    args = ap.parse_args(argv)
    alias = {}
    for item in args.alias:
        if "=" not in item:
            raise SystemExit(f"--alias {item!r} is not OLD=NEW")
        old, new = item.split("=", 1)
        alias[old] = new
    rows = []
    for path in args.trials_csv:
        try:
            with open(path, newline="") as f:
                rows += [{**r, "method": alias.get(r["method"], r["method"])} for r in csv.DictReader(f)
                         if args.trials is None or int(r["trial"]) < args.trials]
        except OSError as err:
            raise SystemExit(f"compare_seeds: cannot read {path}: {err.strerror}") from None
    td = seed_means(rows, args.metric)
    for path in args.seed_means:
        td = merge_seed_means(td, path, args.metric, args.trials)
    if args.all_maps:
        td = with_all_maps(td)
    text = render(td, *args.pair, metric=args.metric, unpaired=args.unpaired)
    print(text)
    if args.out:
        Path(args.out).write_text(text)
    return text


if __name__ == "__main__":
    main()
