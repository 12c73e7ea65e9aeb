"""The tuning protocol of Table I (docs/table1_protocol.md): the same candidate recipes for every reward.

Each reward (:data:`REWARDS`: its named recipe) is trained under every candidate (:data:`CANDIDATES`: the
keys a candidate sets, the same for every reward) at the seeds :data:`SEEDS`; every run's final checkpoint
flies the validation protocol, and each reward's winner is chosen on its own by the rule of
:func:`vertinav.eval.validation_table.validation_table` (the best mean absolute net progress; within 5 %,
the larger TD). A run is named ``<reward>_<candidate>_s<seed>`` (:func:`run_name`), its validation
trials carry that method name, and :func:`tuning_block` turns the per-reward validation tables into the
``"tuning"`` and ``"winner"`` keys of ``docs/results/table1_seeds.json``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from vertinav.checks import override_value
from vertinav.eval.validation_table import validation_table

__all__ = ["REWARDS", "CANDIDATES", "SEEDS", "TIE", "run_name", "overrides", "reward_recipe", "tuning_tables",
           "tuning_block",
           "behaviour", "render_behaviour"]

# reward -> (config folder, recipe name): the reward as its named recipe gives it
REWARDS = {
    "baseline": ("recipes/config", "baseline"),   # Eq. 10
    "literal": ("studies/config", "literal"),     # Eqs. 7-9 as printed, the Lidar episode end
    "proposed": ("recipes/config", "d3qn"),       # Eqs. 7-9 with the combined reading
}

# candidate -> the training keys it sets over every reward's recipe (docs/table1_protocol.md, "The candidate grid")
CANDIDATES = {
    "default": {"learner": "conv24", "optim.updates_per_batch": 4},
    "utd05": {"learner": "conv24", "optim.updates_per_batch": 8},
    "fast": {"learner": "fast", "env.image.size": [12, 16], "network.geometry": "patch4",
             "network.channels": [16, 16, 16], "network.hidden": 64, "loss.impl": "direct",
             "optim.updates_per_batch": 8, "collector.backend": "ray", "collector.num_collectors": 1, "collector.prefetch": True},
    "in36x48": {"learner": "conv24", "env.image.size": [36, 48], "optim.updates_per_batch": 8},
}
SEEDS = (0, 1, 2)
TIE = 0.05  # scores within 5 % of the best tie; the larger TD wins among them


def run_name(reward: str, candidate: str, seed: int) -> str:
    """``"baseline_fast_s2"``: the run's name, and its method name in the validation trials."""
    if reward not in REWARDS:
        raise ValueError(f"unknown reward {reward!r} (known: {', '.join(REWARDS)})")
    if candidate not in CANDIDATES:
        raise ValueError(f"unknown candidate {candidate!r} (known: {', '.join(CANDIDATES)})")
    return f"{reward}_{candidate}_s{int(seed)}"


def overrides(candidate: str) -> list[str]:
    """The candidate's keys as command-line overrides of ``recipes/d3qn.py``, e.g. ``optim.updates_per_batch=8``."""
    if candidate not in CANDIDATES:
        raise ValueError(f"unknown candidate {candidate!r} (known: {', '.join(CANDIDATES)})")
    return [f"{k}={override_value(v)}" for k, v in CANDIDATES[candidate].items()]


def reward_recipe(reward: str) -> list[str]:
    """The command-line arguments of ``recipes/d3qn.py`` that name the reward's recipe."""
    if reward not in REWARDS:
        raise ValueError(f"unknown reward {reward!r} (known: {', '.join(REWARDS)})")
    folder, name = REWARDS[reward]
    return (["--config-dir", folder] if folder != "recipes/config" else []) + ["--config-name", name]


def tuning_tables(rows: Iterable[Mapping], seeds: Iterable[int] = SEEDS) -> dict[str, dict]:
    """Each reward's validation table over every candidate (:func:`validation_table`, methods named by
    :func:`run_name`) at ``seeds``. A ValueError names a reward or candidate whose runs are missing."""
    rows = list(rows)
    return {reward: validation_table(rows, {c: f"{reward}_{c}" for c in CANDIDATES}, tie=TIE, seeds=seeds)
            for reward in REWARDS}


def tuning_block(tables: Mapping[str, Mapping]) -> dict:
    """``{"tuning": {reward: {candidate: {"config", "seeds", "score", "td"}}}, "winner": {reward: candidate}}``
    from :func:`tuning_tables`; ``score`` and ``td`` are the per-seed figures, in the order of ``seeds``.
    Every reward must have every candidate of :data:`CANDIDATES` with the same seeds (at least 3)."""
    tuning, winner = {}, {}
    for reward in REWARDS:
        if reward not in tables:
            raise ValueError(f"no tuning table for the reward {reward!r}")
        table = tables[reward]
        if set(table["candidates"]) != set(CANDIDATES):
            raise ValueError(f"{reward}: candidates {sorted(table['candidates'])}, the protocol's are "
                             f"{sorted(CANDIDATES)}")
        tuning[reward] = {}
        for c in CANDIDATES:
            entry = table["candidates"][c]
            if len(entry["seeds"]) < 3:
                raise ValueError(f"{reward}, {c}: {len(entry['seeds'])} seeds, the protocol needs at least 3")
            tuning[reward][c] = {"config": dict(CANDIDATES[c]), "seeds": list(entry["seeds"]),
                                 "score": [entry["per_seed"][s]["score"] for s in entry["seeds"]],
                                 "td": [entry["per_seed"][s]["td"] for s in entry["seeds"]],
                                 "mean_score": entry["score"]}
        winner[reward] = table["choice"]
    seeds = {tuple(v["seeds"]) for per in tuning.values() for v in per.values()}
    if len(seeds) != 1:
        raise ValueError(f"the rewards' candidates were scored on different seeds: {sorted(seeds)}")
    return {"tuning": tuning, "winner": winner}


ACTIONS = ("forward", "turn", "climb", "descend")  # the trial rows' n_<action> counts


def behaviour(rows: Iterable[Mapping], seeds: Iterable[int] = SEEDS) -> dict[str, dict[str, dict]]:
    """How each reward's runs fly under each candidate, over seeds: where the trials end and what the agent does.

    ``{reward: {candidate: {"seeds", "collided", "time_to_collision", "bars_crossed", "actions"}}}``: per seed
    (in the order of ``seeds``) the share of trials that end at a real contact, the median flight time of
    those that do (s; NaN when none does), the mean number of bars crossed per trial, and the share of each
    action of :data:`ACTIONS` among all the steps flown. Only (reward, candidate) pairs with every seed flown.
    """
    seeds = [int(s) for s in seeds]
    by_run: dict[str, list[Mapping]] = {}
    for r in rows:
        by_run.setdefault(str(r["method"]), []).append(r)
    out: dict[str, dict[str, dict]] = {}
    for reward in REWARDS:
        for cand in CANDIDATES:
            runs = [by_run.get(run_name(reward, cand, s)) for s in seeds]
            if not all(runs):
                continue
            entry = {"seeds": seeds, "collided": [], "time_to_collision": [], "bars_crossed": [],
                     "actions": {a: [] for a in ACTIONS}}
            for trials in runs:
                hit = [float(t["flight_time"]) for t in trials if t["end"] == "collision"]
                entry["collided"].append(len(hit) / len(trials))
                entry["time_to_collision"].append(float(np.median(hit)) if hit else float("nan"))
                entry["bars_crossed"].append(float(np.mean([float(t["bars_crossed"]) for t in trials])))
                counts = {a: sum(int(t[f"n_{a}"]) for t in trials) for a in ACTIONS}
                total = max(sum(counts.values()), 1)
                for a in ACTIONS:
                    entry["actions"][a].append(counts[a] / total)
            out.setdefault(reward, {})[cand] = entry
    return out


def render_behaviour(table: Mapping[str, Mapping[str, Mapping]]) -> str:
    """:func:`behaviour` as one markdown table: a row per reward and candidate, means over seeds (min-max)."""
    def spread(v, fmt):
        v = np.asarray(v, dtype=float)
        v = v[np.isfinite(v)]
        return "-" if not v.size else f"{fmt.format(v.mean())} ({fmt.format(v.min())}-{fmt.format(v.max())})"

    lines = ["| reward | candidate | seeds | trials ending at contact | median time to contact (s) "
             "| bars crossed per trial | " + " | ".join(f"{a} share" for a in ACTIONS) + " |",
             "|---|---|---|---|---|---|" + "---|" * len(ACTIONS)]
    for reward, per in table.items():
        for cand, e in per.items():
            lines.append(f"| {reward} | {cand} | {len(e['seeds'])} | {spread(e['collided'], '{:.0%}')} "
                         f"| {spread(e['time_to_collision'], '{:.0f}')} | {spread(e['bars_crossed'], '{:.2f}')} | "
                         + " | ".join(spread(e["actions"][a], "{:.0%}") for a in ACTIONS) + " |")
    return "\n".join(lines) + "\n"
