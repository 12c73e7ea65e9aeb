"""Throughput of the whole training recipe, collector included, for named variants side by side.

    python benchmarks/recipe_throughput.py [--frames 3200] [--rounds 2] [--variant NAME='KEY=VALUE ...'] ...

Each variant runs ``recipes/d3qn.py`` for ``--frames`` frames (200 of them random, no periodic
greedy flight, no snapshots) in a fresh run folder, in alternating rounds so that a shared, noisy
machine slows all alike. A run's rate is its frames over the seconds the recipe itself counts in
collection and learning (its closing ``done: ... collect Xs, learn Ys`` line), so Ray's start-up
is left out. Without ``--variant`` it compares the recipe's local collector with one Ray collector,
with and without prefetching (docs/scale-out.md, "Collecting while the learner learns"). Last line:
``<name>_frames_per_s=<n> ... ratio_<name>=<n / first>``: the medians of the rounds.
"""

from __future__ import annotations

import argparse
import re
import shlex
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_VARIANTS = {
    "local": "threads=2",
    "ray": "collector.backend=ray collector.num_collectors=1 threads=1",
    "ray_prefetch": "collector.backend=ray collector.num_collectors=1 collector.prefetch=true threads=1",
}
DONE = re.compile(r"done: (\d+) frames, (\d+) updates.*collect ([\d.]+)s, learn ([\d.]+)s")


def run(overrides: list[str], frames: int, run_dir: Path) -> float:
    cmd = [sys.executable, str(ROOT / "recipes" / "d3qn.py"), f"collector.total_frames={frames}",
           "collector.init_random_frames=200", "logger.eval_interval=0", "checkpoint.snapshots=false",
           f"run_dir={run_dir}", *overrides]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=3600)
    match = DONE.search(out.stdout)
    if out.returncode != 0 or match is None:
        raise SystemExit(f"recipe_throughput: {' '.join(overrides)} failed:\n{(out.stdout + out.stderr)[-2000:]}")
    frames, collect, learn = int(match[1]), float(match[3]), float(match[4])
    return frames / max(collect + learn, 1e-3)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=3200)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--variant", action="append", default=[], metavar="NAME='KEY=VALUE ...'",
                    help="a named list of recipe overrides (repeatable); the first is the reference")
    args = ap.parse_args()
    if args.frames < 400 or args.rounds < 1:
        ap.error("--frames must be >= 400 (200 random frames, then learning) and --rounds >= 1")
    variants = {}
    for item in args.variant:
        name, sep, overrides = item.partition("=")
        if not sep or not re.fullmatch(r"[A-Za-z0-9_]+", name):
            ap.error(f"--variant {item!r}: must be NAME='KEY=VALUE ...' with a name of letters, digits and _")
        variants[name] = overrides
    variants = variants or DEFAULT_VARIANTS
    rates = {name: [] for name in variants}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for name, overrides in variants.items():
                rate = run(shlex.split(overrides), args.frames, Path(tmp) / f"{name}_{r}")
                rates[name].append(rate)
                print(f"round {r}: {name} ({overrides}) {rate:.1f} frames/s", flush=True)
    med = {name: statistics.median(v) for name, v in rates.items()}
    first = next(iter(med.values()))
    print(" ".join([f"{n}_frames_per_s={v:.1f}" for n, v in med.items()]
                   + [f"ratio_{n}={v / first:.2f}" for n, v in list(med.items())[1:]]))


if __name__ == "__main__":
    sys.exit(main())
