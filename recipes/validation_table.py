"""The validation table that chooses among candidates: ``python recipes/validation_table.py TRIALS.csv [...]
--candidates LABEL=GROUP,... --out DIR``, or every reward's by the tuning protocol: ``--tuning``.

    python recipes/validation_table.py studies/data/validation/in24x32.csv runs/validate_readings/trials.csv \\
        --candidates default=in24x32,literal,combined --seeds 0,1,2 --out docs/results --name validation

Reads ``trials.csv`` files flown by the validation protocol (``recipes/evaluate.py --config-name validation``
or a sweep with ``evaluation.role=validation``), takes the methods named ``<group>_s<seed>`` of each
candidate (``LABEL=GROUP``, or ``GROUP`` for both), and writes ``NAME.json`` and ``NAME.md``: every seed's
TD, net progress, flight time and collisions per map, each candidate's score (mean net progress) and
the choice by the rule of docs/table1_protocol.md (``vertinav/eval/validation_table.py``). A test map
in the files is refused.

    python recipes/validation_table.py studies/data/tuning/*.csv --tuning --out docs/results

``--tuning`` (``vertinav/eval/tuning.py``): the runs named ``<reward>_<candidate>_s<seed>``, every reward under
every candidate at seeds 0-2, one validation table per reward; writes ``tuning.json`` (the ``"tuning"`` and
``"winner"`` blocks of docs/table1_protocol.md and each reward's table) and ``tuning.md``. Missing runs are
named; ``--partial`` writes the candidates that have every seed so far, and no winner.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vertinav.cli import one_line_errors
from vertinav.eval.seed_table import read_trials
from vertinav.eval.tuning import (CANDIDATES, REWARDS, SEEDS, TIE, behaviour, render_behaviour, tuning_block,
                                  tuning_tables)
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


def partial_tables(rows: list[dict], seeds=SEEDS) -> dict[str, dict]:
    """Each reward's validation table over the candidates that flew every seed so far."""
    have = {str(r["method"]) for r in rows}
    out = {}
    for reward in REWARDS:
        done = {c: f"{reward}_{c}" for c in CANDIDATES if all(f"{reward}_{c}_s{s}" in have for s in seeds)}
        if done:
            out[reward] = validation_table(rows, done, tie=TIE, seeds=seeds)
    return out


def write_tuning(trials: list[str], out: Path, name: str, partial: bool) -> str:
    """The tuning protocol's tables and winners (``--tuning``), written as NAME.json and NAME.md."""
    rows = read_trials(trials)
    if partial:
        tables, block = partial_tables(rows), None
    else:
        tables = tuning_tables(rows)
        block = tuning_block(tables)
    flown = behaviour(rows)
    data = {**(block or {"partial": True}), "tables": tables, "behaviour": flown,
            "trials_files": [str(p) for p in trials]}
    lines = [f"# Tuning: every reward under the same candidates ({'partial: not every run has flown' if block is None else 'complete'})",
             "", "Protocol: docs/table1_protocol.md. Command: `python recipes/validation_table.py "
             + " ".join(str(p) for p in trials) + f" --tuning --out {out}" + (" --partial" if block is None else "")
             + "`.", ""]
    if block:
        lines += ["| reward | winner | " + " | ".join(f"{c}: score (m)" for c in CANDIDATES) + " |",
                  "|---|---|" + "---|" * len(CANDIDATES)]
        for reward, per in block["tuning"].items():
            lines.append(f"| {reward} | **{block['winner'][reward]}** | "
                         + " | ".join(f"{per[c]['mean_score']:.1f}" for c in CANDIDATES) + " |")
        lines.append("")
    for reward, table in tables.items():
        text = render_validation_table(table)
        if block is None:  # a choice among the candidates flown so far is not the protocol's
            text = text.replace("**(chosen)**", "(leading so far)").replace("Chosen:", "Leading so far:")
        lines += [f"## {reward}", "", text]
    lines += ["## How the trials end", "", "Per seed: the share of the 36 trials that end at a real contact, the median "
              "flight time of those, bars crossed per trial, and each action's share of the steps flown; "
              "the mean over seeds (min-max).", "", render_behaviour(flown)]
    text = "\n".join(lines)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(data, indent=1))
    (out / f"{name}.md").write_text(text)
    return text


def main(argv=None) -> int:
    """Bad input, the file system (read-only, full disk, a name too long, not a folder) and Ctrl-C end in
    one line and a non-zero exit status (:func:`vertinav.cli.one_line_errors`), never a traceback."""
    with one_line_errors("validation_table"):
        return run(argv)


def run(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("trials", nargs="+", help="trials.csv files flown by the validation protocol")
    ap.add_argument("--candidates", help="LABEL=GROUP or GROUP, comma-separated, in table order")
    ap.add_argument("--tuning", action="store_true", help="every reward's table by the tuning protocol (NAME: tuning)")
    ap.add_argument("--partial", action="store_true", help="with --tuning: the candidates flown so far, no winner")
    ap.add_argument("--seeds", default=None, help="comma-separated seeds to compare (default: every seed in the files)")
    ap.add_argument("--tie", type=float, default=0.05, help="scores within this fraction of the best tie (TD decides)")
    ap.add_argument("--out", required=True, help="the folder to write NAME.json and NAME.md into")
    ap.add_argument("--name", default=None, help="default: validation, or tuning with --tuning")
    args = ap.parse_args(argv)
    if args.tuning:
        if args.candidates or args.seeds:
            ap.error("--tuning takes the protocol's candidates and seeds (vertinav/eval/tuning.py), not --candidates/--seeds")
        try:
            text = write_tuning(args.trials, Path(args.out), args.name or "tuning", args.partial)
        except ValueError as err:
            raise SystemExit(f"validation_table: {err}") from None
        print(text)
        print(f"written: {Path(args.out) / (args.name or 'tuning')}.json, .md")
        return 0
    if not args.candidates:
        ap.error("--candidates is required (or --tuning)")
    args.name = args.name or "validation"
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
