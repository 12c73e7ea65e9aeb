"""The validation table that chooses among candidates: ``python recipes/validation_table.py TRIALS.csv [...]
--candidates LABEL=GROUP,... --out DIR``.

    python recipes/validation_table.py studies/data/validation/in24x32.csv runs/validate_readings/trials.csv \\
        --candidates default=in24x32,literal,combined --seeds 0,1,2 --out docs/results --name validation

Reads ``trials.csv`` files flown by the validation protocol (``recipes/evaluate.py --config-name validation``
or a sweep with ``evaluation.role=validation``), takes the methods named ``<group>_s<seed>`` of each
candidate (``LABEL=GROUP``, or ``GROUP`` for both), and writes ``NAME.json`` and ``NAME.md``: every seed's
TD, net progress, flight time and collisions per map, each candidate's score (mean net progress) and
the choice by the rule of docs/table1_protocol.md (``vertinav/eval/validation_table.py``). A test map
in the files is refused.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vertinav.eval.seed_table import read_trials
from vertinav.eval.validation_table import render_validation_table, validation_table


def parse_candidates(text: str) -> dict[str, str]:
    """``"default=in24x32,literal"`` -> ``{"default": "in24x32", "literal": "literal"}``."""
    out: dict[str, str] = {}
    for item in (x.strip() for x in text.split(",")):
        if not item:
            continue
        label, _, group = item.partition("=")
        label, group = label.strip(), (group.strip() or label.strip())
        if not label or label in out:
            raise ValueError(f"--candidates: {item!r} is empty or given twice")
        out[label] = group
    if not out:
        raise ValueError("--candidates: no candidate given")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("trials", nargs="+", help="trials.csv files flown by the validation protocol")
    ap.add_argument("--candidates", required=True, help="LABEL=GROUP or GROUP, comma-separated, in table order")
    ap.add_argument("--seeds", default=None, help="comma-separated seeds to compare (default: every seed in the files)")
    ap.add_argument("--tie", type=float, default=0.05, help="scores within this fraction of the best tie (TD decides)")
    ap.add_argument("--out", required=True, help="the folder to write NAME.json and NAME.md into")
    ap.add_argument("--name", default="validation")
    args = ap.parse_args(argv)
    try:
        candidates = parse_candidates(args.candidates)
        seeds = None if args.seeds is None else [int(x) for x in args.seeds.split(",") if x.strip()]
        table = validation_table(read_trials(args.trials), candidates, tie=args.tie, seeds=seeds)
    except ValueError as err:
        raise SystemExit(f"validation_table: {err}") from None
    table["trials_files"] = [str(p) for p in args.trials]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    text = render_validation_table(table)
    (out / f"{args.name}.json").write_text(json.dumps(table, indent=1))
    (out / f"{args.name}.md").write_text(text)
    print(text)
    print(f"written: {out / args.name}.json, .md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
