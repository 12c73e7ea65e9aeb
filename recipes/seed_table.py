"""Table I over seeds from flown trials: ``python recipes/seed_table.py TRIALS.csv [...] --out DIR``.

    python recipes/seed_table.py runs/table1_seeds/trials.csv runs/eval/<random>/trials.csv \\
        --proposed d3qn --baseline baseline --row literal=literal --out docs/results --name table1_seeds

Reads the ``trials.csv`` of a sweep or of ``recipes/evaluate.py`` (several files are joined), takes
the methods named ``<group>_s<seed>`` of the two groups (and of any ``--row``) and the ``random`` method, and writes
``NAME.json`` (per map: every seed mean of TD, T and net progress, their means, the proposed /
baseline ratios with seed-bootstrap intervals, the paper's figures), ``NAME.md`` and ``NAME.png``
(TD per seed), and ``NAME_trials.csv``: the trial rows the table was made from (the named groups' seeds and
the random policy on the kept maps), so that the table can be rebuilt and its flights re-flown from the
committed checkpoints (``vertinav.eval.reflight``). Maps other than A, B, C keep their names (``--maps`` picks some).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vertinav.cli import one_line_errors
from vertinav.eval.seed_table import (plot_seed_spread, read_trials, render_seed_table, seed_table, table_rows,
                                      write_trials)


def main(argv=None) -> int:
    """Bad input, the file system (read-only, full disk, a name too long, not a folder) and Ctrl-C end in
    one line and a non-zero exit status (:func:`vertinav.cli.one_line_errors`), never a traceback."""
    with one_line_errors("seed_table"):
        return run(argv)


def run(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("trials", nargs="+", help="trials.csv files (a sweep's or recipes/evaluate.py's)")
    ap.add_argument("--proposed", default="proposed", help="the group of the proposed reward's runs (<group>_s<seed>)")
    ap.add_argument("--baseline", default="baseline", help="the group of the baseline reward's runs")
    ap.add_argument("--row", action="append", default=[], metavar="ROW=GROUP",
                    help="a further row of the same table with its own ratios to the baseline, e.g. literal=literal "
                         "(another reading of the proposed reward); repeatable")
    ap.add_argument("--maps", default=None, help="comma-separated maps to keep (default: every map in the files)")
    ap.add_argument("--out", required=True, help="the folder to write NAME.json, NAME.md and NAME.png into")
    ap.add_argument("--name", default="table1_seeds")
    ap.add_argument("--bootstrap-samples", type=int, default=10000)
    ap.add_argument("--bootstrap-seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.bootstrap_samples < 1:
        raise SystemExit("--bootstrap-samples must be >= 1")
    groups = {"baseline": args.baseline, "proposed": args.proposed}
    for item in args.row:
        row, sep, group = item.partition("=")
        if not sep or not row or not group or row in groups:
            raise SystemExit(f"seed_table: --row {item!r}: ROW=GROUP, a row other than baseline and proposed")
        groups[row] = group
    try:
        rows = read_trials(args.trials)
    except ValueError as err:
        raise SystemExit(f"seed_table: {err}") from None
    if args.maps:
        keep = {m.strip() for m in args.maps.split(",")}
        missing = sorted(keep - {r["map"] for r in rows})
        if missing:
            raise SystemExit(f"seed_table: --maps {', '.join(missing)}: no trials on "
                             f"{'this map' if len(missing) == 1 else 'these maps'} in the files (their maps: "
                             f"{', '.join(sorted({r['map'] for r in rows}))})")
        rows = [r for r in rows if r["map"] in keep]
    try:
        table = seed_table(rows, groups,
                           samples=args.bootstrap_samples, boot_seed=args.bootstrap_seed,
                           protocol={"trials_files": [str(p) for p in args.trials]})
    except ValueError as err:
        raise SystemExit(f"seed_table: {err}") from None
    if len(table) == 1:
        raise SystemExit("seed_table: no trials of the named groups or of the random policy in the files")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{args.name}.json").write_text(json.dumps(table, indent=1))
    (out / f"{args.name}.md").write_text(render_seed_table(table))
    plot_seed_spread(table, out / f"{args.name}.png")
    write_trials(out / f"{args.name}_trials.csv", table_rows(rows, groups))
    print(render_seed_table(table))
    print(f"written: {out / args.name}.json, .md, .png, _trials.csv")
    return 0


if __name__ == "__main__":
    sys.exit(main())
