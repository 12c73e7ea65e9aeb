"""The validation table that chooses among candidates (a reward's readings or recipes: docs/table1_protocol.md).

Every candidate's seeds are flown by the validation protocol (``recipes/config/validation.yaml``:
procedural maps that neither training nor Table I uses, greedy, 12 trials a map, 200 s cap). Per
candidate, seed and map the table gives the mean TD, the mean net progress along the circuit (either
direction, as :mod:`vertinav.eval.seed_table` counts it), the mean flight time and the collisions.

The rule, fixed before the runs (docs/table1_protocol.md):

- a seed's **score** is its mean over the maps of its mean net progress per trial; a candidate's score
  is the mean of its seeds' scores (its TD likewise);
- the candidate with the best score is chosen, except that every candidate within ``tie`` (5 %) of the
  best score ties with it, and of the tied ones the one with the larger TD is chosen.

Net progress decides and TD only breaks ties, since TD also counts a drone that shuttles between two
bars. Only validation maps are accepted (:func:`vertinav.eval.splits.check_validation_maps`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from vertinav.eval.seed_table import split_method
from vertinav.eval.splits import check_validation_maps

__all__ = ["validation_table", "render_validation_table"]


def _progress(row: Mapping) -> float:
    return abs(float(row["net_progress"]))  # either direction of the circuit, as the seed table counts it


def validation_table(rows: Iterable[Mapping], candidates: Mapping[str, str], tie: float = 0.05,
                     seeds: Iterable[int] | None = None) -> dict:
    """``{"maps", "candidates": {label: {...}}, "ranking", "choice", "rule"}`` from trial rows.

    ``candidates``: the table's label -> the group of its methods (``<group>_s<seed>`` in ``rows``), in the
    order they are listed. ``seeds``: the seeds the table compares (every candidate must have each of
    them; others in ``rows`` are left out); None: every seed in ``rows``. Each candidate holds ``seeds``, per seed ``per_map`` (``td``, ``net_progress``,
    ``flight_time``, ``collisions``, ``trials``) and its ``score`` and ``td`` over the maps, and the
    candidate's ``score`` and ``td`` (means over its seeds). A ValueError names a candidate with no seeds,
    a seed that did not fly every map or flew different trial counts, a trial given twice, and a map that
    is not a validation map.
    """
    candidates = dict(candidates)
    if not candidates:
        raise ValueError("no candidates given")
    if not 0 <= float(tie) < 1:
        raise ValueError(f"tie={tie!r}: must be a fraction in [0, 1)")
    by_group = {g: label for label, g in candidates.items()}
    wanted = None if seeds is None else sorted({int(x) for x in seeds})
    if len(by_group) != len(candidates):
        raise ValueError(f"two candidates name the same group: {candidates}")
    trials: dict = {}  # (label, seed, map) -> {trial: row}
    for r in rows:
        group, seed = split_method(str(r["method"]))
        if seed is None or group not in by_group or (wanted is not None and seed not in wanted):
            continue
        per = trials.setdefault((by_group[group], seed, str(r["map"])), {})
        t = int(r["trial"])
        if t in per:
            raise ValueError(f"{r['map']}: {r['method']} has trial {t} twice")
        per[t] = r
    maps = sorted({k[2] for k in trials})
    check_validation_maps(maps)
    out: dict = {"maps": maps, "candidates": {}, "tie": float(tie)}
    for label, group in candidates.items():
        seeds = sorted({s for (lab, s, _) in trials if lab == label})
        if not seeds:
            raise ValueError(f"candidate {label!r}: no seeds (methods named {group}_s<seed>)")
        if wanted is not None and seeds != wanted:
            raise ValueError(f"candidate {label!r}: has seeds {seeds}, the table compares {wanted}")
        entry: dict = {"group": group, "seeds": seeds, "per_seed": {}}
        for s in seeds:
            missing = [m for m in maps if (label, s, m) not in trials]
            if missing:
                raise ValueError(f"candidate {label!r}, seed {s}: did not fly {missing}")
            counts = {len(trials[(label, s, m)]) for m in maps}
            if len(counts) > 1:
                raise ValueError(f"candidate {label!r}, seed {s}: flew different trial counts on the maps {counts}")
            per_map = {}
            for m in maps:
                res = list(trials[(label, s, m)].values())
                per_map[m] = {"trials": len(res),
                              "td": float(np.mean([float(x["travel_distance"]) for x in res])),
                              "net_progress": float(np.mean([_progress(x) for x in res])),
                              "flight_time": float(np.mean([float(x["flight_time"]) for x in res])),
                              "collisions": int(sum(x["end"] == "collision" for x in res))}
            entry["per_seed"][s] = {"per_map": per_map,
                                    "score": float(np.mean([v["net_progress"] for v in per_map.values()])),
                                    "td": float(np.mean([v["td"] for v in per_map.values()]))}
        entry["score"] = float(np.mean([v["score"] for v in entry["per_seed"].values()]))
        entry["td"] = float(np.mean([v["td"] for v in entry["per_seed"].values()]))
        entry["collisions"] = int(sum(p["collisions"] for v in entry["per_seed"].values() for p in v["per_map"].values()))
        entry["trials"] = int(sum(p["trials"] for v in entry["per_seed"].values() for p in v["per_map"].values()))
        out["candidates"][label] = entry
    ranked = sorted(candidates, key=lambda c: -out["candidates"][c]["score"])
    best = out["candidates"][ranked[0]]["score"]
    tied = [c for c in ranked if out["candidates"][c]["score"] >= (1 - tie) * best]
    out["ranking"] = ranked
    out["tied"] = tied
    out["choice"] = max(tied, key=lambda c: out["candidates"][c]["td"])  # ties keep the score order
    out["rule"] = (f"the best mean over seeds of the per-seed mean net progress over the maps; candidates within "
                   f"{tie:.0%} of the best score tie, and the tied candidate with the larger mean TD is chosen")
    return out


def render_validation_table(table: Mapping) -> str:
    """Markdown: per candidate and seed, TD / net progress / T / collisions on each map and the seed's score;
    then the candidates' scores, the tie and the choice."""
    maps = table["maps"]
    head = "| candidate | seed | " + " | ".join(f"{m}: TD / net progress (m), T (s), collisions" for m in maps)
    lines = [head + " | TD (m) | score: net progress (m) |", "|---|---|" + "---|" * len(maps) + "---|---|"]
    for label, c in table["candidates"].items():
        for s, v in c["per_seed"].items():
            cells = [f"{p['td']:.1f} / {p['net_progress']:.1f}, {p['flight_time']:.0f}, {p['collisions']}/{p['trials']}"
                     for p in (v["per_map"][m] for m in maps)]
            lines.append(f"| {label} | {s} | " + " | ".join(cells) + f" | {v['td']:.1f} | {v['score']:.1f} |")
    lines += ["", "| candidate | seeds | mean TD (m) | score: mean net progress (m) | collisions |", "|---|---|---|---|---|"]
    for label in table["ranking"]:
        c = table["candidates"][label]
        mark = " **(chosen)**" if label == table["choice"] else ""
        lines.append(f"| {label}{mark} | {len(c['seeds'])} | {c['td']:.1f} | {c['score']:.1f} | "
                     f"{c['collisions']} of {c['trials']} |")
    tied = table["tied"]
    lines += ["", f"Rule: {table['rule']}. " + (f"Tied: {', '.join(tied)}. " if len(tied) > 1 else "")
              + f"Chosen: {table['choice']}."]
    return "\n".join(lines) + "\n"
