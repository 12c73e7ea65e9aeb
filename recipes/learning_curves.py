"""Learning curves over seeds: ``python recipes/learning_curves.py TRIALS.csv [...] --groups G,... --out FILE.png``.

    python recipes/learning_curves.py studies/data/tuning/*.csv studies/data/tuning/snapshots/*.csv \\
        --groups baseline_default,literal_default --logs studies/data/tuning/logs --out docs/results/learning_curves.png

Reads validation flights (``recipes/evaluate.py --config-name validation``) of runs' snapshots, named
``<group>_f<frames>_s<seed>`` (the final checkpoint ``<group>_s<seed>``), and draws each group's validation
score (mean absolute net progress) against frames and against training time, mean over seeds with a 95 %
seed-bootstrap band (``vertinav/eval/curves.py``). ``--logs``: a folder of ``<group>_s<seed>/frames_per_s.csv``
(each run's ``logs/scalars``) for the time axis. Writes FILE.png and FILE.json (the figures).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vertinav.cli import one_line_errors
from vertinav.eval.curves import learning_curves, plot_curves, seed_scores
from vertinav.eval.seed_table import read_trials


def main(argv=None) -> int:
    """Bad input, the file system (read-only, full disk, a name too long, not a folder) and Ctrl-C end in
    one line and a non-zero exit status (:func:`vertinav.cli.one_line_errors`), never a traceback."""
    with one_line_errors("learning_curves"):
        return run(argv)


def run(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("trials", nargs="+", help="trials.csv files of snapshot flights (validation protocol)")
    ap.add_argument("--groups", required=True, help="comma-separated groups (runs named <group>_s<seed>)")
    ap.add_argument("--logs", default=None, help="folder of <run>/frames_per_s.csv for the time axis")
    ap.add_argument("--final-frames", type=int, default=150000, help="frames of a run's final checkpoint")
    ap.add_argument("--title", default="")
    ap.add_argument("--out", required=True, help="the picture (PNG); the figures go beside it as .json")
    args = ap.parse_args(argv)
    groups = [g.strip() for g in args.groups.split(",") if g.strip()]
    try:
        scores = seed_scores(read_trials(args.trials), groups, args.final_frames)
        missing = [g for g in groups if g not in scores]
        if missing:
            raise ValueError(f"no flights of {', '.join(missing)} (methods named <group>[_f<frames>]_s<seed>)")
        logs = None
        if args.logs:
            logs = {p.name: p for p in Path(args.logs).iterdir() if (p / "frames_per_s.csv").exists()}
        curves = learning_curves({g: scores[g] for g in groups}, logs)
    except (ValueError, OSError) as err:
        raise SystemExit(f"learning_curves: {err}") from None
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    plot_curves(curves, out, args.title)
    out.with_suffix(".json").write_text(json.dumps({"curves": curves, "trials_files": [str(p) for p in args.trials]},
                                                   indent=1))
    for g, c in curves.items():
        print(g + ": " + ", ".join(f"{f // 1000}k {m:.1f} m [{lo:.1f}, {hi:.1f}] ({t:.1f} min)"
                                   for f, m, (lo, hi), t in zip(c["frames"], c["mean"], c["ci95"], c["minutes"])))
    print(f"written: {out}, {out.with_suffix('.json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
