"""Table I over seeds (paper §V-B, Table I): each trained seed is one sample, not each trial.

A run's agent flies ``n`` trials per map; its *seed mean* is the mean of those trials. Per map and
row (the baseline, the proposed reward and any further one, such as another reading of it) the table
gives every seed mean of TD and T, their mean, and each row's ratio to the baseline of the means of
seed means, each over its own seeds, with a 95 % percentile interval from resampling seeds with replacement,
each row's seeds on their own (seed k of one reward shares nothing with seed k of another:
:func:`bootstrap_ratio_ci_unpaired`, ``scipy.stats.bootstrap`` with ``paired=False``). A ratio whose interval holds 1 is not a
difference. Beside TD it reports the net progress along the circuit, since TD also counts a drone
that shuttles between two bars.

Input: trial rows with ``map``, ``method``, ``travel_distance``, ``flight_time`` and ``net_progress``
-- the ``trials.csv`` of ``recipes/evaluate.py`` or of a sweep -- where a trained agent's method is
``<group>_s<seed>`` (the sweep's run names) and the random policy's is ``random``.
"""

from __future__ import annotations

import csv
import math
import re
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
from scipy import stats

__all__ = ["bootstrap_ratio_ci", "bootstrap_ratio_ci_unpaired", "PAPER_TABLE1", "MAP_KEYS", "TRIAL_COLUMNS", "read_trials", "write_trials",
           "split_method", "group_trials", "table_rows", "check_rows", "extra_rows", "seed_table", "render_seed_table", "plot_seed_spread",
           "spread_figure", "TABLE_KEYS", "table_maps", "final_table"]

PAPER_TABLE1 = {  # the paper's Table I: TD (m), T (s)
    "map_a": {"random": (5.71, 68.22), "baseline": (102.02, 397.48), "proposed": (178.21, 426.3)},
    "map_b": {"random": (10.87, 136.6), "baseline": (139.87, 670.91), "proposed": (383.38, 992.19)},
    "map_c": {"random": (6.45, 88.19), "baseline": (105.72, 450.46), "proposed": (183.34, 576.33)},
}
MAP_KEYS = {"map_a": "A", "map_b": "B", "map_c": "C"}
METRICS = {"td": "travel_distance", "t": "flight_time", "np": "net_progress"}
RESERVED_ROWS = ("random", "paper", "protocol")  # keys of a map's entry or of the table that are not rows
TABLE_KEYS = ("protocol", "tuning", "winner", "fresh")  # keys of a table that are not maps (final_table's blocks)
_SEEDED = re.compile(r"^(?P<group>.+)_s(?P<seed>[0-9]+)$")


def _ratio_of_means(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.mean(a, axis=axis) / np.mean(b, axis=axis)


def _percentile_ci(a, b, paired: bool, samples: int, seed: int) -> tuple[float, float]:
    """``scipy.stats.bootstrap``'s 95 % percentile interval of mean(a) / mean(b); a resampled ratio that is
    undefined (0 / 0) is left out, and none defined gives (nan, nan)."""
    # scipy takes two observations a sample or more; a one-seed side resamples to itself, as [x, x] does
    a, b = (np.repeat(np.asarray(v, float), 2) if len(v) == 1 else np.asarray(v, float) for v in (a, b))
    with warnings.catch_warnings(), np.errstate(divide="ignore", invalid="ignore"):
        warnings.simplefilter("ignore", stats.DegenerateDataWarning)  # a constant or undefined ratio: handled below
        res = stats.bootstrap((a, b), _ratio_of_means, paired=paired, vectorized=True, n_resamples=int(samples),
                              confidence_level=0.95, method="percentile", random_state=np.random.default_rng(seed))
    ratios = res.bootstrap_distribution
    if not np.isfinite(ratios).any():
        return math.nan, math.nan
    with np.errstate(invalid="ignore"):
        lo, hi = np.nanpercentile(ratios, [2.5, 97.5])  # scipy's own percentile takes no undefined ratio
    return float(lo), float(hi)


def bootstrap_ratio_ci(a: np.ndarray, b: np.ndarray, samples: int = 10000, seed: int = 0) -> tuple[float, float]:
    """95 % percentile interval of mean(a) / mean(b) over seed pairs resampled with replacement
    (``scipy.stats.bootstrap``, ``paired=True``: seed ``i`` of ``a`` and of ``b`` are drawn together)."""
    if len(a) != len(b):
        raise ValueError(f"a paired interval needs as many seeds a side ({len(a)} and {len(b)})")
    return _percentile_ci(a, b, True, samples, seed)


def bootstrap_ratio_ci_unpaired(a: np.ndarray, b: np.ndarray, samples: int = 10000, seed: int = 0
                                ) -> tuple[float, float]:
    """95 % percentile interval of mean(a) / mean(b), the seeds of ``a`` and of ``b`` resampled with replacement
    each on their own (``scipy.stats.bootstrap``, ``paired=False``): for two recipes whose runs share no pairing
    (another config, other seeds)."""
    return _percentile_ci(a, b, False, samples, seed)


TRIAL_COLUMNS = ("map", "method", "trial", "travel_distance", "flight_time", "end", "net_progress")


def read_trials(paths: Iterable[str | Path]) -> list[dict]:
    """The rows of one or more ``trials.csv`` files (``recipes/evaluate.py``'s or a sweep's), joined.

    A file that cannot be read, or that lacks one of :data:`TRIAL_COLUMNS`, is a ValueError naming it.
    """
    rows: list[dict] = []
    for path in paths:
        try:
            with open(path, newline="") as f:
                part = list(csv.DictReader(f))
        except OSError as err:
            raise ValueError(f"cannot read {path}: {err.strerror}") from None
        missing = [c for c in TRIAL_COLUMNS if c not in (part[0] if part else {})]
        if missing:
            raise ValueError(f"{path} is not a trials table (no column {missing[0]!r})")
        rows += part
    return rows


def write_trials(path: str | Path, rows: list[Mapping], append: bool = False) -> None:
    """Write trial rows as a ``trials.csv`` (:func:`read_trials` reads it back), the header from the first
    row; ``append=True`` adds them to an existing file without a second header (a new file gets one).

    Rows without one of :data:`TRIAL_COLUMNS` are a ValueError, so no table is written that cannot be read.
    """
    if not rows:
        raise ValueError(f"no trial rows to write to {path}")
    fields = list(rows[0])
    missing = [c for c in TRIAL_COLUMNS if c not in fields]
    if missing:
        raise ValueError(f"trial rows for {path} lack the column {missing[0]!r}")
    path = Path(path)
    header = not (append and path.exists() and path.stat().st_size > 0)
    with open(path, "a" if append else "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        if header:
            w.writeheader()
        w.writerows(rows)


def split_method(method: str) -> tuple[str, int | None]:
    """``"baseline_s3"`` -> ``("baseline", 3)``; a name without ``_s<seed>`` -> ``(name, None)``."""
    m = _SEEDED.match(method)
    return (m["group"], int(m["seed"])) if m else (method, None)


def group_trials(rows: Iterable[Mapping], groups: Mapping[str, str] | None = None, random: str | None = "random"
                 ) -> dict:
    """``{(map, row, seed): {trial index: trial row}}``: the trials of each run, a run being one seed of a row.

    ``groups``: row -> the group of its method names (``<group>_s<seed>``); None: every method so named is a
    run of its own group. The method ``random`` (when ``random`` is given) is keyed ``(map, "random", None)``;
    other methods are left out. A ValueError names a run with the same trial twice.
    """
    by_name = None if groups is None else {g: row for row, g in groups.items()}
    trials: dict = {}
    for r in rows:
        key = _run_key(r, by_name, random)
        if key is None:
            continue
        per = trials.setdefault(key, {})
        t = int(r["trial"])
        if t in per:
            raise ValueError(f"{r['map']}: {r['method']} has trial {t} twice")
        per[t] = r
    return trials


def _run_key(r: Mapping, by_name: Mapping[str, str] | None, random: str | None):
    """:func:`group_trials`'s key ``(map, row, seed)`` of one trial row, or None for a row no table of ``by_name``
    (group -> row; None: every group) reads."""
    group, seed = split_method(str(r["method"]))
    if random is not None and str(r["method"]) == random:
        return (r["map"], "random", None)
    if seed is not None and (by_name is None or group in by_name):
        return (r["map"], group if by_name is None else by_name[group], seed)
    return None


def table_rows(rows: Iterable[Mapping], groups: Mapping[str, str], random: str | None = "random") -> list[Mapping]:
    """The trial rows a table of ``groups`` reads (:func:`group_trials`'s), in their order: the methods
    ``<group>_s<seed>`` of the named groups and the random policy's; the ones to keep beside the table."""
    by_name = {g: row for row, g in groups.items()}
    return [r for r in rows if _run_key(r, by_name, random) is not None]


def check_rows(groups: Mapping[str, str]) -> None:
    """The rows of a seed table: ``baseline`` and ``proposed`` and any other names, each its own group.

    A ValueError says what is wrong: a missing row, a row named as a key the table holds itself
    (``random``: the random policy's row, ``paper``, ``protocol``), a name that is not a plain word, or
    two rows reading one group.
    """
    if not isinstance(groups, Mapping):
        raise ValueError(f"the rows must be a mapping row -> group, got {groups!r:.80}")
    if not {"baseline", "proposed"} <= set(groups):
        raise ValueError(f"the rows must include baseline and proposed, got {sorted(map(str, groups))!r:.80}")
    for row, group in groups.items():
        if row in RESERVED_ROWS or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", str(row)) \
                or str(row).endswith("_ratio"):
            raise ValueError(f"row name {row!r:.40}: a plain word other than {', '.join(RESERVED_ROWS)}, "
                             "not ending in _ratio")
        if not isinstance(group, str) or not group:
            raise ValueError(f"row {row}: its group must be a method-name prefix, got {group!r:.40}")
    if len(set(groups.values())) != len(groups):
        raise ValueError(f"two rows read the same group: {dict(groups)!r:.80}")


def extra_rows(table: Mapping) -> list[str]:
    """The table's rows beyond random, baseline and proposed, in the order they were given."""
    return [r for r in table["protocol"]["groups"] if r not in ("baseline", "proposed")]


def _value(row: Mapping, key: str) -> float:
    v = float(row[key])
    return abs(v) if key == "net_progress" else v  # net progress counts either direction of the circuit


def seed_table(rows: Iterable[Mapping], groups: Mapping[str, str] | None = None, random: str = "random",
               samples: int = 10000, boot_seed: int = 0, protocol: Mapping | None = None) -> dict:
    """The seed-level Table I as a dict: ``{map key: {"random": .., "baseline": .., "proposed": ..,
    "td_ratio": .., "t_ratio": .., "np_ratio": ..}, ..., "protocol": {..}}``.

    ``groups``: table row -> the group of the method names, default ``{"baseline": "baseline",
    "proposed": "proposed"}`` (a sweep over ``{recipe: [d3qn, baseline]}`` names them ``d3qn`` and
    ``baseline``: pass ``{"baseline": "baseline", "proposed": "d3qn"}``). Rows beyond these two (e.g.
    ``{"literal": "literal"}``, another reading of the proposed reward) are rows of the same table, each
    with its own ratios to the baseline under ``<row>_td_ratio``, ``<row>_t_ratio``, ``<row>_np_ratio``. Each trained row holds
    ``seeds``, ``trials`` (per seed), ``seed_td_means``, ``seed_t_means``, ``seed_np_means`` and their
    means ``td_mean``, ``t_mean``, ``np_mean``; ``td_ratio.value`` = mean(proposed seed_td_means) /
    mean(baseline seed_td_means), each over its own seeds, ``ci95`` its unpaired seed-bootstrap interval,
    ``seeds`` and ``baseline_seeds`` the two rows' seeds, ``row_mean`` and ``baseline_mean`` the two means,
    ``seeds_higher`` how many of the row's seed means are above the baseline's mean and ``pairs_higher`` the
    share of (row seed, baseline seed) pairs in which the row's seed is ahead.
    A map is keyed ``A``/``B``/``C`` for the test maps, by its name otherwise. A ValueError names a
    row with no seeds on a map, rows :func:`check_rows` refuses, or two rows for one trial.
    """
    groups = dict(groups or {"baseline": "baseline", "proposed": "proposed"})
    check_rows(groups)
    trials = group_trials(rows, groups, random)
    maps = list(dict.fromkeys(k[0] for k in trials))
    out: dict = {}
    for m in maps:
        entry: dict = {}
        if (m, "random", None) in trials:
            res = list(trials[(m, "random", None)].values())
            entry["random"] = {"trials": len(res), **{f"{k}_mean": float(np.mean([_value(t, c) for t in res]))
                                                      for k, c in METRICS.items()}}
        for row in groups:
            seeds = sorted(s for (mm, rr, s) in trials if mm == m and rr == row)
            if not seeds:
                raise ValueError(f"{m}: no seeds of {row!r} (methods named {groups[row]}_s<seed>)")
            res = [list(trials[(m, row, s)].values()) for s in seeds]
            e = {"seeds": seeds, "trials": [len(x) for x in res]}
            for k, c in METRICS.items():
                e[f"seed_{k}_means"] = [float(np.mean([_value(t, c) for t in x])) for x in res]
                e[f"{k}_mean"] = float(np.mean(e[f"seed_{k}_means"]))
            entry[row] = e
        for row in groups:
            if row == "baseline":
                continue
            prefix = "" if row == "proposed" else f"{row}_"
            for k in METRICS:  # each row's own seeds: seed k of one reward shares nothing with seed k of another
                a, b = np.array(entry[row][f"seed_{k}_means"]), np.array(entry["baseline"][f"seed_{k}_means"])
                value = float(a.mean() / b.mean()) if b.mean() > 0 else math.inf
                lo, hi = bootstrap_ratio_ci_unpaired(a, b, samples, boot_seed)
                entry[f"{prefix}{k}_ratio"] = {"value": value, "ci95": [lo, hi], "seeds": entry[row]["seeds"],
                                               "baseline_seeds": entry["baseline"]["seeds"],
                                               "row_mean": float(a.mean()), "baseline_mean": float(b.mean()),
                                               "seeds_higher": int((a > b.mean()).sum()),
                                               "pairs_higher": float((a[:, None] > b[None, :]).mean())}
        paper = PAPER_TABLE1.get(m)
        if paper:
            entry["paper"] = {row: {"td": v[0], "t": v[1]} for row, v in paper.items()}
            entry["paper"]["td_ratio"] = paper["proposed"][0] / paper["baseline"][0]
            entry["paper"]["t_ratio"] = paper["proposed"][1] / paper["baseline"][1]
        out[MAP_KEYS.get(m, m)] = entry
    out["protocol"] = {"bootstrap": {"samples": int(samples), "seed": int(boot_seed),
                                     "resampled": "each row's seeds on their own, with replacement (unpaired)"}, "groups": groups,
                       **dict(protocol or {})}
    return out


def table_maps(table: Mapping) -> list[str]:
    """The map keys of a seed table, in its order: every key but :data:`TABLE_KEYS`."""
    return [k for k in table if k not in TABLE_KEYS]


def check_tuning_block(tuning: Mapping, groups: Mapping[str, str], flown: Iterable[str],
                       fresh_maps: Iterable[str]) -> None:
    """The rules of a tuned Table I (:func:`final_table`), checkable before its flights: ``tuning`` has the
    ``"tuning"`` and ``"winner"`` blocks, every row of ``groups`` has a winner and every fresh map is among the
    maps ``flown``. A ValueError names what is missing."""
    if not isinstance(tuning, Mapping) or not {"tuning", "winner"} <= set(tuning):
        raise ValueError("the tuning block holds no 'tuning' and 'winner' blocks (python recipes/tables.py "
                         "mode=tuning writes them)")
    missing = sorted(set(groups) - set(tuning["winner"]))
    if missing:
        raise ValueError(f"rows {missing} have no winner in the tuning block (its rewards: {sorted(tuning['winner'])})")
    fresh_maps, flown = list(fresh_maps), set(flown)
    if not fresh_maps or set(fresh_maps) - flown:
        raise ValueError(f"fresh maps not flown: {sorted(set(fresh_maps) - flown) or 'none given'}")


def final_table(rows: Iterable[Mapping], groups: Mapping[str, str], tuning: Mapping, fresh_maps: Iterable[str],
                random: str = "random", samples: int = 10000, boot_seed: int = 0, protocol: Mapping | None = None) -> dict:
    """The tuned Table I (docs/table1_protocol.md, "The table"): :func:`seed_table` of the rows on every map but
    ``fresh_maps``, with the ``"tuning"`` and ``"winner"`` keys of ``tuning``
    (:func:`vertinav.eval.tuning.tuning_block`) and a ``"fresh"`` key: the seed table of the rows on
    ``fresh_maps``, in the same shape. Every row of ``groups`` must be a reward of ``tuning["winner"]``,
    and every fresh map must have been flown. A ValueError names what is missing."""
    rows, fresh_maps = list(rows), list(dict.fromkeys(fresh_maps))
    if set(tuning) != {"tuning", "winner"}:
        raise ValueError(f"the tuning block has the keys {sorted(tuning)}, expected ['tuning', 'winner']")
    check_tuning_block(tuning, groups, {r["map"] for r in rows}, fresh_maps)
    test = [r for r in rows if r["map"] not in fresh_maps]
    if not test:
        raise ValueError("no trials on maps other than the fresh ones")
    fresh = [r for r in rows if r["map"] in fresh_maps]
    kw = {"random": random, "samples": samples, "boot_seed": boot_seed}
    out = seed_table(test, groups, protocol=protocol, **kw)
    out["fresh"] = seed_table(fresh, groups, protocol={"maps": fresh_maps}, **kw)
    out["tuning"], out["winner"] = dict(tuning["tuning"]), dict(tuning["winner"])
    return out


def _means(r: Mapping) -> str:
    return (f"{r['row_mean']:.1f} / {r['baseline_mean']:.1f} "
            f"({len(r['seeds'])} / {len(r.get('baseline_seeds', r['seeds']))} seeds)")


def _pairs(r: Mapping) -> str:
    return f"{100 * r['pairs_higher']:.0f} %" if "pairs_higher" in r else "-"


def _ci(r: Mapping) -> str:
    lo, hi = r["ci95"]
    return f"{r['value']:.2f} [{lo:.2f}, {hi:.2f}]"


def _paper(paper: Mapping, key: str) -> str:
    """The paper's figure, or "-" on a map the paper has no figure for (the procedural ones)."""
    return f"{paper[key]:.2f}" if key in paper else "-"


def render_seed_table(table: Mapping) -> str:
    """Markdown laid out like the paper's Table I: per map, TD and T of each row (ours: the mean of seed
    means, the number of seeds and the spread of seed means), the paper's beside, then the ratios."""
    lines = ["| Map | Method | seeds | TD (m): mean of seed means | seed means min-max | T (s) | net progress (m) "
             "| TD (m) paper | T (s) paper |", "|---|---|---|---|---|---|---|---|---|"]
    maps = table_maps(table)
    for m in maps:
        e = table[m]
        paper = e.get("paper", {})
        for row in ("random", "baseline", "proposed", *extra_rows(table)):
            if row not in e:
                continue
            r = e[row]
            p = paper.get(row)
            spread = (f"{min(r['seed_td_means']):.1f}-{max(r['seed_td_means']):.1f}" if "seeds" in r else "-")
            lines.append(f"| {m} | {row} | {len(r['seeds']) if 'seeds' in r else '-'} | {r['td_mean']:.1f} | {spread} "
                         f"| {r['t_mean']:.1f} | {r['np_mean']:.1f} | {p['td'] if p else '-'} | {p['t'] if p else '-'} |")
    lines += ["", "| Map | proposed / baseline TD [95 % seed-bootstrap] | paper | T ratio [95 %] | paper "
              "| net-progress ratio [95 %] | proposed seeds beyond the baseline's mean TD | seed pairs proposed ahead "
              "| mean TD, proposed / baseline |",
              "|---|---|---|---|---|---|---|---|---|"]
    for m in maps:
        e = table[m]
        if "td_ratio" not in e:
            continue
        paper = e.get("paper", {})
        lines.append(f"| {m} | {_ci(e['td_ratio'])} | {_paper(paper, 'td_ratio')} | {_ci(e['t_ratio'])} "
                     f"| {_paper(paper, 't_ratio')} | {_ci(e['np_ratio'])} "
                     f"| {e['td_ratio']['seeds_higher']}/{len(e['td_ratio']['seeds'])} "
                     f"| {_pairs(e['td_ratio'])} | {_means(e['td_ratio'])} |")
    for row in extra_rows(table):
        lines += ["", f"| Map | {row} / baseline TD [95 % seed-bootstrap] | T ratio [95 %] | net-progress ratio [95 %] "
                  f"| {row} seeds beyond the baseline's mean TD | seed pairs {row} ahead | mean TD, {row} / baseline |",
                  "|---|---|---|---|---|---|---|"]
        for m in maps:
            e = table[m]
            if f"{row}_td_ratio" in e:
                r = e[f"{row}_td_ratio"]
                lines.append(f"| {m} | {_ci(r)} | {_ci(e[f'{row}_t_ratio'])} | {_ci(e[f'{row}_np_ratio'])} "
                             f"| {r['seeds_higher']}/{len(r['seeds'])} | {_pairs(r)} | {_means(r)} |")
    b = table["protocol"]["bootstrap"]
    lines += ["", f"Ratios: a row's mean of seed means over the baseline's, each over its own seeds; interval: "
              f"{b['samples']} resamples (seed {b['seed']}), each row's seeds resampled on their own (unpaired), "
              f"percentiles 2.5 and 97.5. Seed pairs ahead: the share of (row seed, baseline seed) pairs in which "
              f"the row's seed mean TD is the larger."]
    if "winner" in table:
        lines += ["", "Each reward's recipe, chosen on the validation maps (docs/table1_protocol.md):", "",
                  "| reward | winner | each candidate's score: mean net progress (m) over its seeds |", "|---|---|---|"]
        for reward, cand in table["winner"].items():
            scores = ", ".join(f"{c} {v['mean_score']:.1f}" for c, v in table["tuning"][reward].items())
            lines.append(f"| {reward} | {cand} | {scores} |")
    if "fresh" in table:
        lines += ["", "Fresh test maps (flown once, after every run was trained):", "", render_seed_table(table["fresh"]).rstrip()]
    return "\n".join(lines) + "\n"


def plot_seed_spread(table: Mapping, path) -> None:
    """Save :func:`spread_figure` of ``table`` at ``path`` (PNG, 100 dpi)."""
    spread_figure(table).savefig(path, dpi=100)


def spread_figure(table: Mapping):
    """TD per seed, every row (both rewards and any further reading), each map: one dot per seed, a bar at the
    mean of seed means, the random policy's mean dashed and the paper's figures as crosses; one panel per map,
    titled with its ratios. Returns a matplotlib ``Figure`` of its own (no pyplot: the caller's backend and
    figures are left alone)."""
    from matplotlib.figure import Figure

    maps = table_maps(table)
    fig = Figure(figsize=((1.0 + len(table["protocol"]["groups"])) * len(maps) + 1.2, 3.6))
    axes = fig.subplots(1, len(maps), squeeze=False)
    rows = ["baseline", "proposed", *extra_rows(table)]
    palette = iter(["tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan"])
    colors = {"baseline": "tab:orange", "proposed": "tab:blue", **{r: next(palette, "tab:gray") for r in rows[2:]}}
    for ax, m in zip(axes[0], maps):
        e = table[m]
        for i, row in enumerate(rows):
            if row not in e:
                continue
            v = np.asarray(e[row]["seed_td_means"])
            x = i + np.linspace(-0.15, 0.15, len(v)) if len(v) > 1 else np.full(1, float(i))
            ax.plot(x, v, "o", color=colors[row], alpha=0.8, ms=5, label=f"{row}: one seed" if m == maps[0] else None)
            ax.hlines(v.mean(), i - 0.3, i + 0.3, color=colors[row], lw=2.5)
            p = e.get("paper", {}).get(row)
            if p:
                ax.plot(i + 0.38, p["td"], "x", color="k", ms=7, mew=1.5, label="paper" if m == maps[0] and i == 0 else None)
        if "random" in e:
            ax.axhline(e["random"]["td_mean"], color="0.5", ls="--", lw=1, label="random policy" if m == maps[0] else None)
        ax.set_xticks(range(len(rows)), rows)
        ax.set_xlim(-0.6, len(rows) - 0.4)
        ax.set_ylim(bottom=0)
        title = f"map {m}" if len(m) == 1 else m
        if "td_ratio" in e:
            title += f"\nproposed / baseline TD {_ci(e['td_ratio'])}"
        for row in rows[2:]:
            if f"{row}_td_ratio" in e:
                title += f"\n{row} / baseline TD {_ci(e[f'{row}_td_ratio'])}"
        ax.set_title(title, fontsize=9)
        ax.set_ylabel("TD per seed: mean over trials (m)")
    fig.legend(loc="center right", fontsize=7)
    fig.tight_layout(rect=(0, 0, 0.9, 1))
    return fig
