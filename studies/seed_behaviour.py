"""What each seed's agent does on a set of maps: the diagnosis behind a seed-level table.

    python studies/seed_behaviour.py studies/table1_v1/results/table1_seeds_trials.csv [--maps map_a,map_b,map_c]

One line per run (``method`` of the trials, e.g. ``baseline_s3``), over all its trials on the
chosen maps: mean TD, mean flight time T, mean |net progress| along the circuit, mean bars
crossed, collisions, the share of its actions that fly forward and that climb or descend, and a
behaviour read off those figures by one fixed rule, in this order:

- ``crashes``: at least half of its trials end in a collision;
- ``stays``: mean TD under 30 m (it hovers or bobs near its start pose to the time cap; the
  paper's random policy flies 6-11 m and its baseline 102-140 m);
- ``advances``: mean |net progress| at least half its mean TD (its distance is progress along the
  circuit; on a 112 m circuit a lap needs 112 m of it);
- ``shuttles``: the rest (it travels, but back and forth or in circles).

The thresholds are ours (30 m, one half, one half), not the paper's; they only name what the
columns already show. Prints a Markdown table, and with ``--counts`` one more line per group
(``<group>_s<seed>`` runs) with how many of its seeds fall in each behaviour.
"""

from __future__ import annotations

import argparse
import collections

from trial_detail import read_trials, summary
from vertinav.eval.seed_table import split_method

BEHAVIOURS = ("crashes", "stays", "advances", "shuttles")


def behaviour(td: float, net: float, collisions: int, trials: int) -> str:
    """The fixed rule of the module docstring."""
    if collisions >= trials / 2:
        return "crashes"
    if td < 30.0:
        return "stays"
    return "advances" if net >= 0.5 * td else "shuttles"


def per_run(rows: list[dict]) -> list[dict]:
    """One line per run (``method``) in first-seen order, over all its rows."""
    runs = collections.defaultdict(list)
    for r in rows:
        runs[r["method"]].append(r)
    out = []
    for method, rs in runs.items():
        line = {"run": method, **summary(rs)}
        line["behaviour"] = behaviour(line["td"], line["net"], line["collisions"], line["trials"])
        out.append(line)
    return out


def counts(lines: list[dict]) -> dict[str, collections.Counter]:
    """Per group (the run name without ``_s<seed>``), how many runs show each behaviour."""
    out: dict[str, collections.Counter] = {}
    for d in lines:
        out.setdefault(split_method(d["run"])[0], collections.Counter())[d["behaviour"]] += 1
    return out


def markdown(lines: list[dict]) -> str:
    text = ["| run | trials | TD (m) | T (s) | abs net progress (m) | bars crossed | collisions | forward | climb or descend | behaviour |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for d in lines:
        text.append(f"| {d['run']} | {d['trials']} | {d['td']:.1f} | {d['t']:.0f} | {d['net']:.1f} | {d['bars']:.1f} | "
                    f"{d['collisions']}/{d['trials']} | {d['forward']:.0%} | {d['vertical']:.0%} | {d['behaviour']} |")
    return "\n".join(text)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("csv", nargs="+")
    ap.add_argument("--maps", default=None, help="comma-separated maps (default: all in the CSVs)")
    ap.add_argument("--counts", action="store_true", help="also print each group's count of seeds per behaviour")
    args = ap.parse_args(argv)
    rows = [r for r in read_trials(args.csv, maps=args.maps.split(",") if args.maps else None) if r["method"] != "random"]
    if not rows:
        raise SystemExit("no trials of a trained run left after --maps")
    lines = per_run(rows)
    print(markdown(lines))
    if args.counts:
        for group, c in counts(lines).items():
            print(f"\n{group}: " + ", ".join(f"{c[b]} {b}" for b in BEHAVIOURS) + f" (of {sum(c.values())} seeds)")


if __name__ == "__main__":
    main()
