"""Retention of clean-trained against randomised agents (docs/deploy.md, "Randomisation that survives it").

    python studies/retention.py --clean docs/results/sim_to_real.json \\
        --randomised docs/results/sim_to_real_randomised.json --out docs/results --name retention

Both inputs are tables of ``studies/sim_to_real.py`` over the same maps, trials and cap. An agent's retention
under a condition is its mean TD (or net progress) there over its mean TD under ``protocol``; a group's retention
is the ratio of its agents' means, as the sim-to-real table's ratios are. Per map, and over all maps (each
agent's mean over the maps' trials), for ``sitl_noise`` and ``sitl_lag``: each group's retention, and the
randomised group's over the clean group's with a 95 % bootstrap interval that resamples the agents of each group
on their own (unpaired: the groups are other runs; within a group an agent's conditions stay together), 10,000
resamples; beside them each group's mean TD under the protocol and under the condition (a group that flies less
far under the protocol can keep more of it). ``keeps_90`` says whether the randomised group's retention is at least 0.9 in every row.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

CONDITIONS = ("sitl_noise", "sitl_lag")  # the conditions with what a real flight adds
METRICS = ("td", "np")
SAMPLES = 10000
KEEP = 0.9  # the bar: a randomised recipe that keeps >= 90 % becomes a named recipe


def _agent_means(table: dict, maps: list[str], cond: str, key: str) -> np.ndarray:
    """Each agent's mean over ``maps`` (the maps' per-agent means, equal trials a map)."""
    return np.mean([table[m][cond][f"agent_{key}_means"] for m in maps], axis=0)


def _retention(pairs: np.ndarray) -> float:
    """``pairs``: [2, agents] (condition, protocol): the ratio of the agents' means."""
    return float(pairs[0].mean() / pairs[1].mean())


def compare(clean: dict, randomised: dict, samples: int = SAMPLES, seed: int = 0) -> dict:
    """Per map (and ``all``) and condition: both groups' retention and their ratio with its interval."""
    from scipy.stats import bootstrap

    maps = clean["protocol"]["maps"]
    for key in ("maps", "trials", "cap_s"):
        if clean["protocol"][key] != randomised["protocol"][key]:
            raise ValueError(f"the tables differ in {key}: {clean['protocol'][key]} and "
                             f"{randomised['protocol'][key]}")
    out: dict = {}
    for where, group in [*((m, [m]) for m in maps), ("all", maps)]:
        out[where] = {}
        for cond in CONDITIONS:
            entry = {}
            for key in METRICS:
                c = np.stack([_agent_means(clean, group, cond, key), _agent_means(clean, group, "protocol", key)])
                r = np.stack([_agent_means(randomised, group, cond, key),
                              _agent_means(randomised, group, "protocol", key)])
                ratio = _retention(r) / _retention(c)

                def stat(cs, rs, axis=-1):
                    return (rs[0].mean(axis) / rs[1].mean(axis)) / (cs[0].mean(axis) / cs[1].mean(axis))

                ci = bootstrap((c, r), stat, paired=False, vectorized=True, axis=-1, n_resamples=samples,
                               method="percentile", random_state=np.random.default_rng(seed)).confidence_interval
                entry[key] = {"clean": _retention(c), "randomised": _retention(r), "ratio": float(ratio),
                              # the agents' mean figures (m): under the protocol, then under the condition
                              "clean_m": [float(c[1].mean()), float(c[0].mean())],
                              "randomised_m": [float(r[1].mean()), float(r[0].mean())],
                              "ci95": [float(ci.low), float(ci.high)],
                              "clean_agents": (c[0] / c[1]).tolist(), "randomised_agents": (r[0] / r[1]).tolist()}
            out[where][cond] = entry
    out["keeps_90"] = all(out[w][c][k]["randomised"] >= KEEP for w in out for c in CONDITIONS for k in METRICS)
    return out


def render(t: dict) -> str:
    lines = ["| maps | condition | TD (m), clean: protocol -> condition | randomised | TD retention, clean "
             "| randomised | randomised / clean [95 %] | net-progress retention, clean | randomised "
             "| randomised / clean [95 %] |", "|---|---|---|---|---|---|---|---|---|---|"]
    for where, entry in t.items():
        if where in ("keeps_90", "protocol"):
            continue
        for cond, e in entry.items():
            td = e["td"]
            cells = [f"{td['clean_m'][0]:.1f} -> {td['clean_m'][1]:.1f}",
                     f"{td['randomised_m'][0]:.1f} -> {td['randomised_m'][1]:.1f}"]
            for key in METRICS:
                x = e[key]
                cells += [f"{x['clean']:.2f}", f"{x['randomised']:.2f}",
                          f"{x['ratio']:.2f} [{x['ci95'][0]:.2f}, {x['ci95'][1]:.2f}]"]
            lines.append(f"| {where} | {cond} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clean", required=True, help="the clean-trained agents' sim-to-real table (.json)")
    ap.add_argument("--randomised", required=True, help="the randomised agents' sim-to-real table (.json)")
    ap.add_argument("--out", required=True, help="the folder of NAME.json and NAME.md")
    ap.add_argument("--name", default="retention")
    a = ap.parse_args(argv)
    tables = []
    for path in (a.clean, a.randomised):
        try:
            tables.append(json.loads(Path(path).read_text()))
        except (OSError, json.JSONDecodeError) as err:
            raise SystemExit(f"cannot read the table {path}: {err}") from None
        if "protocol" not in tables[-1]:
            raise SystemExit(f"{path} is not a table of studies/sim_to_real.py (no 'protocol' block)")
    t = compare(*tables)
    t["protocol"] = {"clean": a.clean, "randomised": a.randomised, "samples": SAMPLES,
                     "bootstrap": "unpaired between the groups, an agent's conditions together", "keep": KEEP,
                     "clean_agents": tables[0]["protocol"]["agents"],
                     "randomised_agents": tables[1]["protocol"]["agents"]}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{a.name}.json").write_text(json.dumps(t, indent=1))
    command = "python studies/retention.py " + " ".join(argv if argv is not None else sys.argv[1:])
    md = ("# Retention under software in the loop: clean-trained against randomised agents\n\n"
          f"{len(tables[0]['protocol']['agents'])} clean and {len(tables[1]['protocol']['agents'])} randomised "
          "agents; retention = a condition's TD (net progress) over the protocol's (studies/retention.py's "
          f"docstring; docs/deploy.md §8). Command: `{command}`.\n\n" + render(t)
          + f"\nThe randomised agents keep at least {KEEP:.0%} in every row: {'yes' if t['keeps_90'] else 'no'}.\n")
    (out / f"{a.name}.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
