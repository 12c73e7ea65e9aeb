"""Train one recipe over several seeds and fly every run through the Table I protocol: one command per seed row.

    python studies/seed_study.py combined_cam64 --group cam64 --seeds 0 2 3 --push \\
        --against studies/data/seeds/cam64base_greedy_s0.csv studies/data/seeds/cam64base_greedy_s2.csv ...

New seed studies: ``recipes/sweep.py`` (Ray tasks on this machine or a cluster, the same resume and
evaluation, a table with the seed-bootstrap interval; docs/scale-out.md) supersedes this pool of
``--jobs`` subprocesses, which stays for the commands of the kept studies.

RECIPE is a config of studies/config (combined, combined_cam64, baseline_cam64) or of recipes/config
(d3qn, baseline, smoke, ...); the first is looked up first.

For every seed S, in up to ``--jobs`` processes at a time (a training run takes one core):

1. ``recipes/d3qn.py --config-dir studies/config --config-name RECIPE seed=S name=GROUP_sS threads=1
   [--train overrides]``. A killed run resumes from ``runs/GROUP_sS/checkpoint.pt``; a finished one returns at once.
2. ``recipes/evaluate.py trials=N generalisation=null '~methods' '+methods={GROUP_sS: runs/GROUP_sS/checkpoint.pt}'``
   into ``runs/eval_GROUP_sS_greedy`` and, with ``--push``, ``runs/eval_GROUP_sS_push`` (the in-flight
   air disturbance of studies/journal.md, round 9). An evaluation whose ``trials.csv`` holds ``--trials`` trials per map
   is not flown again.

Then ``studies/compare_seeds.py`` over the greedy trials (and the push trials): the per-seed means and,
with ``--against CSV ...`` (trials of another group: ``--pair GROUP OTHER``), the ratio of seed means.
Logs go to ``runs/GROUP_sS.log`` and ``runs/eval_GROUP_sS_*.log``.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from compare_seeds import render, seed_means

STUDIES = Path(__file__).resolve().parent
RECIPES = STUDIES.parent / "recipes"
CONFIG_DIRS = (STUDIES / "config", RECIPES / "config")  # the order Hydra searches with --config-dir studies/config
PUSH = "disturbance={force_std: 0.05, time_constant: 1.0}"  # studies/journal.md, round 9
_GROUP = re.compile(r"^[A-Za-z][A-Za-z0-9]*$")  # compare_seeds groups methods named <group>_s<seed>


def _run(cmd: list[str], log: Path) -> None:
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("a") as f:  # a resumed run keeps the log of its earlier parts
        rc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT).returncode
    if rc != 0:
        raise RuntimeError(f"{' '.join(cmd[:3])} ... failed (exit {rc}); see {log}")


def study_seed(args, seed: int) -> dict[str, Path]:
    """Train (or resume) one seed, then fly its evaluations; returns {kind: trials.csv}."""
    name = f"{args.group}_s{seed}"
    runs = Path(args.runs)
    _run([sys.executable, str(RECIPES / "d3qn.py"), "--config-dir", str(STUDIES / "config"),
          "--config-name", args.recipe, f"seed={seed}", f"name={name}",
          f"run_dir={runs / name}", "threads=1", *args.train], runs / f"{name}.log")
    checkpoint = runs / name / "checkpoint.pt"
    out = {}
    for kind in ["greedy", "push"] if args.push else ["greedy"]:
        out_dir = runs / f"eval_{name}_{kind}"
        if not _has_trials(out_dir / "trials.csv", args.trials):
            _run([sys.executable, str(RECIPES / "evaluate.py"), f"trials={args.trials}", "generalisation=null",
                  "~methods", f"+methods={{{name}: {checkpoint}}}", f"out_dir={out_dir}", "record.trials=0",
                  "jobs=1", "threads=1",
                  *([PUSH] if kind == "push" else []), *args.eval], runs / f"eval_{name}_{kind}.log")
        out[kind] = out_dir / "trials.csv"
    return out


def main(argv=None) -> str:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recipe", help="a config of studies/config or recipes/config (combined, combined_cam64, d3qn, ...)")
    ap.add_argument("--group", required=True, help="method name prefix: runs are GROUP_s<seed>")
    ap.add_argument("--seeds", type=int, nargs="+", required=True)
    ap.add_argument("--trials", type=int, default=12, help="trials per map (Table I: 35)")
    ap.add_argument("--push", action="store_true", help="also fly every run with the in-flight push")
    ap.add_argument("--jobs", type=int, default=2, help="seeds trained and flown at a time")
    ap.add_argument("--against", nargs="+", default=[], metavar="CSV",
                    help="greedy trials of another group (one group, <group>_s<seed> methods) to take the ratio to")
    ap.add_argument("--against-push", nargs="+", default=[], metavar="CSV", help="the same, flown with the push")
    ap.add_argument("--train", nargs="+", default=[], metavar="KEY=VALUE", help="overrides for recipes/d3qn.py")
    ap.add_argument("--eval", nargs="+", default=[], metavar="KEY=VALUE", help="overrides for recipes/evaluate.py")
    ap.add_argument("--metric", default="travel_distance",
                    help="compared column: travel_distance (TD), flight_time (T), abs_net_progress")
    ap.add_argument("--runs", default="runs", help="folder of the runs and their evaluations")
    args = ap.parse_args(argv)
    if not _GROUP.match(args.group):
        ap.error(f"--group {args.group!r}: letters and digits only (methods are named GROUP_s<seed>)")
    if not any((d / f"{args.recipe}.yaml").exists() for d in CONFIG_DIRS):
        known = sorted({p.stem for d in CONFIG_DIRS for p in d.glob("*.yaml")})
        ap.error(f"unknown recipe {args.recipe!r}; known: {known}")
    if len(set(args.seeds)) != len(args.seeds):
        ap.error(f"--seeds {args.seeds}: a seed is given twice")

    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        done = list(pool.map(lambda s: study_seed(args, s), args.seeds))

    report = []
    for kind, against in [("greedy", args.against), ("push", args.against_push)]:
        if kind == "push" and not args.push:
            continue
        rows = [r for path in [d[kind] for d in done] + list(against) for r in _read(path)
                if int(r["trial"]) < args.trials]
        other = _group_of(against) if against else None  # None: the per-seed means only, no ratio
        report.append(f"## {args.group}, {kind}\n\n{render(seed_means(rows, args.metric), args.group, other, args.metric)}")
    out = "\n".join(report)
    print(out)
    return out


def _read(path) -> list[dict]:
    import csv

    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _has_trials(path: Path, n: int) -> bool:
    """An earlier evaluation to reuse: it exists and flew at least ``n`` trials on every map."""
    if not path.exists():
        return False
    per_map: dict[str, int] = {}
    for row in _read(path):
        per_map[row["map"]] = per_map.get(row["map"], 0) + 1
    return bool(per_map) and min(per_map.values()) >= n


def _group_of(csvs: list[str]) -> str:
    groups = set()
    for path in csvs:
        for row in _read(path):
            m = re.match(r"^(.+)_s\d+$", row["method"])
            if m is None:
                raise SystemExit(f"--against {path}: method {row['method']!r} is not named <group>_s<seed>")
            groups.add(m.group(1))
    if len(groups) != 1:
        raise SystemExit(f"--against files hold {len(groups)} groups {sorted(groups)}; give one group's trials")
    return groups.pop()


if __name__ == "__main__":
    main()
