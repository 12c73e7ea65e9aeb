"""Throughput of the whole training recipe, collector included, for named variants side by side.

    python benchmarks/recipe_throughput.py [--frames 3200] [--rounds 2] [--variant NAME='KEY=VALUE ...'] ...
    python benchmarks/recipe_throughput.py --against fbf9df7 --variant fast='KEY=VALUE ...'   # beside a revision
    python benchmarks/recipe_throughput.py --learner conv24   # every variant with that learner (recipes/config/learner/)

Each variant runs ``recipes/d3qn.py`` for ``--frames`` frames (200 of them random, no periodic
greedy flight, no snapshots) in a fresh run folder, in alternating rounds so that a shared, noisy
machine slows all alike. A run's rate is its frames over the seconds the recipe itself counts in
collection and learning (the ``frames_per_s`` it logs over the whole run; its closing ``done: ...
collect Xs, learn Ys`` line where that log is missing), so Ray's start-up is left out. Without
``--variant`` it compares the recipe's local collector with one Ray collector, with and without
prefetching, and with the local prefetching collector (docs/scale-out.md, "Collecting while the learner
learns"; docs/training.md, "Collection beside learning"). ``--against REV`` runs the
recipe of the git revision ``REV`` (a temporary ``git worktree``, its own default config) as the first
variant, named after it, in the same alternating rounds; every variant must take as many gradient steps
a frame as the first, or it stops before printing a ratio. Last line:
``<name>_frames_per_s=<n> ... ratio_<name>=<n / first>``: the medians of the rounds.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import statistics
import subprocess
import sys
import tempfile
from contextlib import ExitStack
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/ (also when a test loads this file)
from revision import revision_tree  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_VARIANTS = {
    "local": "collector.prefetch=false threads=2",
    "ray": "collector.backend=ray collector.num_collectors=1 collector.prefetch=false threads=1",
    "ray_prefetch": "collector.backend=ray collector.num_collectors=1 collector.prefetch=true threads=1",
    "local_prefetch": "collector.prefetch=true threads=1",
}
DONE = re.compile(r"done: (\d+) frames, (\d+) updates.*collect ([\d.]+)s, learn ([\d.]+)s")


def run(overrides: list[str], frames: int, run_dir: Path, code_root: Path = ROOT) -> tuple[float, float]:
    """``(frames/s, gradient steps a frame)`` of one recipe run of ``frames`` frames (the recipe in ``code_root``)."""
    cmd = [sys.executable, str(code_root / "recipes" / "d3qn.py"), f"collector.total_frames={frames}",
           "collector.init_random_frames=200", "logger.eval_interval=0", "checkpoint.snapshots=false",
           f"logger.log_interval={frames}", f"run_dir={run_dir}", *overrides]
    env = dict(os.environ, PYTHONPATH=str(code_root))
    out = subprocess.run(cmd, cwd=code_root, env=env, capture_output=True, text=True, timeout=3600)
    match = DONE.search(out.stdout)
    if out.returncode != 0 or match is None:
        raise SystemExit(f"recipe_throughput: {' '.join(overrides)} failed:\n{(out.stdout + out.stderr)[-2000:]}")
    done, updates, collect, learn = int(match[1]), int(match[2]), float(match[3]), float(match[4])
    logged = Path(run_dir) / "logs" / "scalars" / "frames_per_s.csv"
    rows = logged.read_text().split() if logged.exists() else []
    last = rows[-1].split(",") if rows else None
    if last is not None and int(float(last[0])) == done:  # the run's whole rate, unrounded
        return float(last[1]), updates / done
    return done / max(collect + learn, 1e-3), updates / done


def same_ratio(utd: dict) -> None:
    """Frames/s compare only at one update-to-data ratio: ``utd`` (name -> gradient steps a frame) must agree."""
    first, first_utd = next(iter(utd.items()))
    for name, value in utd.items():
        if abs(value - first_utd) > 1e-9:
            raise SystemExit(f"recipe_throughput: {name} took {value:.4f} gradient steps a frame and {first} "
                             f"{first_utd:.4f}: frames/s compare only at one update-to-data ratio "
                             "(set optim.updates_per_batch)")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=3200)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--variant", action="append", default=[], metavar="NAME='KEY=VALUE ...'",
                    help="a named list of recipe overrides (repeatable); the first is the reference")
    ap.add_argument("--against", default=None, metavar="REV",
                    help="also run the recipe of git revision REV, first: the reference")
    ap.add_argument("--against-overrides", default="", metavar="'KEY=VALUE ...'",
                    help="with --against: overrides for REV's runs only")
    ap.add_argument("--learner", default=None, metavar="NAME",
                    help="the learner of every variant (learner=NAME before its overrides); not of --against's runs")
    args = ap.parse_args()
    if args.frames < 400 or args.rounds < 1:
        ap.error("--frames must be >= 400 (200 random frames, then learning) and --rounds >= 1")
    variants = {}
    for item in args.variant:
        name, sep, overrides = item.partition("=")
        if not sep or not re.fullmatch(r"[A-Za-z0-9_]+", name):
            ap.error(f"--variant {item!r}: must be NAME='KEY=VALUE ...' with a name of letters, digits and _")
        variants[name] = overrides
    if args.against_overrides and not args.against:
        ap.error("--against-overrides applies with --against only")
    variants = variants or dict(DEFAULT_VARIANTS)
    if args.learner is not None:
        from vertinav.training.config import learners

        if args.learner not in learners():
            ap.error(f"--learner {args.learner!r}: must be one of {', '.join(learners())} (recipes/config/learner/)")
        variants = {name: f"learner={args.learner} {overrides}".strip() for name, overrides in variants.items()}
    roots = {name: ROOT for name in variants}
    rates = {name: [] for name in variants}
    utd = {}
    with tempfile.TemporaryDirectory() as tmp, ExitStack() as trees:
        if args.against:
            name = re.sub(r"[^A-Za-z0-9_]", "_", args.against)
            if name in variants:
                ap.error(f"--against {args.against}: a variant is named {name!r} already")
            roots = {name: trees.enter_context(revision_tree(args.against, "recipe_throughput")), **roots}
            variants = {name: args.against_overrides, **variants}
            rates = {name: [], **rates}
        for r in range(args.rounds):
            for name, overrides in variants.items():
                rate, utd[name] = run(shlex.split(overrides), args.frames, Path(tmp) / f"{name}_{r}", roots[name])
                rates[name].append(rate)
                print(f"round {r}: {name} ({overrides or 'its defaults'}) {rate:.1f} frames/s, "
                      f"{utd[name]:.4f} gradient steps a frame", flush=True)
    same_ratio(utd)
    med = {name: statistics.median(v) for name, v in rates.items()}
    first = next(iter(med.values()))
    print(" ".join([f"{n}_frames_per_s={v:.1f}" for n, v in med.items()]
                   + [f"ratio_{n}={v / first:.2f}" for n, v in list(med.items())[1:]]))


if __name__ == "__main__":
    sys.exit(main())
