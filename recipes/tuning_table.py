"""Each reward's winner by the tuning protocol: ``python recipes/tuning_table.py TRIALS.csv [...] --out DIR``.

    python recipes/tuning_table.py studies/data/tuning/*.csv --out docs/results

Reads validation trials (``recipes/evaluate.py --config-name validation``) of the runs named
``<reward>_<candidate>_s<seed>`` (``vertinav/eval/tuning.py``: every reward under every candidate, seeds
0-2), and writes ``NAME.json`` (the ``"tuning"`` and ``"winner"`` blocks of docs/table1_protocol.md, and
each reward's full validation table) and ``NAME.md`` (per reward: every seed's TD, net progress, flight
time and collisions per map, the candidates' scores and the winner). Missing runs are named; ``--partial``
writes the candidates that have every seed so far, without a winner for a reward that lacks any.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vertinav.eval.seed_table import read_trials
from vertinav.eval.tuning import CANDIDATES, REWARDS, SEEDS, TIE, tuning_block, tuning_tables
from vertinav.eval.validation_table import render_validation_table, validation_table


def partial_tables(rows: list[dict], seeds=SEEDS) -> dict[str, dict]:
    """Each reward's validation table over the candidates that flew every seed so far."""
    have = {str(r["method"]) for r in rows}
    out = {}
    for reward in REWARDS:
        done = {c: f"{reward}_{c}" for c in CANDIDATES if all(f"{reward}_{c}_s{s}" in have for s in seeds)}
        if done:
            out[reward] = validation_table(rows, done, tie=TIE, seeds=seeds)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("trials", nargs="+", help="trials.csv files flown by the validation protocol")
    ap.add_argument("--out", required=True, help="the folder to write NAME.json and NAME.md into")
    ap.add_argument("--name", default="tuning")
    ap.add_argument("--partial", action="store_true", help="write the candidates done so far; no winner is final")
    args = ap.parse_args(argv)
    try:
        rows = read_trials(args.trials)
        if args.partial:
            tables, block = partial_tables(rows), None
        else:
            tables = tuning_tables(rows)
            block = tuning_block(tables)
    except ValueError as err:
        raise SystemExit(f"tuning_table: {err}") from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    data = {**(block or {"partial": True}), "tables": tables, "trials_files": [str(p) for p in args.trials]}
    lines = [f"# Tuning: every reward under the same candidates ({'partial: not every run has flown' if block is None else 'complete'})",
             "", "Protocol: docs/table1_protocol.md. Command: `python recipes/tuning_table.py "
             + " ".join(str(p) for p in args.trials) + f" --out {args.out}" + (" --partial" if block is None else "")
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
    text = "\n".join(lines)
    (out / f"{args.name}.json").write_text(json.dumps(data, indent=1))
    (out / f"{args.name}.md").write_text(text)
    print(text)
    print(f"written: {out / args.name}.json, .md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
