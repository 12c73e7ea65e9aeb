"""Figures and tables written from flown trials and training logs: what the recipes draw and write.

* :func:`training_figure`: the learning curves of run folders (``recipes/plots.py mode=runs``): one
  return axis per reward, the travel distance per training episode, the greedy evaluation's travel distance.
* :func:`write_tuning`: the tuning protocol's tables and winners (``recipes/tables.py mode=tuning``).
* :func:`write_json_md`: a table's ``NAME.json`` and ``NAME.md``.
* ``recipes/evaluate.py``'s outputs: :func:`summary_table` (each map and method's means, intervals and the
  proposed / baseline tests), :func:`write_outputs` (table1.md, table1.json, summary.json,
  trials.csv and the pictures of :func:`plot_results`), :func:`write_seed_tables`, and
  :func:`check_outputs`, the guard that keeps every run but the named configs that own them out of the
  committed results in ``docs/``.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import yaml

from vertinav.eval.seed_table import (MAP_KEYS, PAPER_TABLE1, plot_seed_spread, read_trials, render_seed_table,
                                      seed_table, table_rows, write_trials)
from vertinav.eval.tuning import (CANDIDATES, REWARDS as TUNED_REWARDS, SEEDS, TIE, behaviour, render_behaviour,
                                  tuning_block, tuning_tables)
from vertinav.eval.validation_table import render_validation_table, validation_table


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_json_md(out: Path, name: str, data, text: str) -> None:
    """``out/NAME.json`` (``data``) and ``out/NAME.md`` (``text``), the folder made when missing."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(data, indent=1))
    (out / f"{name}.md").write_text(text)


# ------------------------------------------------------------------------------ training logs
REWARDS = {"proposed": "proposed reward (Eqs. 7-9)", "baseline": "baseline reward (Eq. 10)"}


def read_scalar(run: Path, name: str):
    path = run / "logs" / "scalars" / f"{name}.csv"
    if not path.exists():
        return np.zeros(0), np.zeros(0)
    rows = [r for r in csv.reader(path.open()) if len(r) == 2 and r[0].replace(".", "").isdigit()]
    steps = np.array([float(r[0]) for r in rows])
    values = np.array([float(r[1]) for r in rows])
    order = np.argsort(steps, kind="stable")
    return steps[order], values[order]


def smooth(y, k=5):
    if len(y) < k:
        return y
    return np.convolve(np.pad(y, (k // 2, k - 1 - k // 2), mode="edge"), np.ones(k) / k, mode="valid")


def run_info(run: Path) -> dict:
    """What the curves need to say from a run's config: reward, seed, maps, the evaluation's size."""
    from vertinav.policy import CheckpointError, migrate_config

    try:  # under today's keys (an older run's config says env.env: read as env.sim)
        cfg = migrate_config(yaml.safe_load((run / "hydra" / "config.yaml").read_text()) or {},
                             f"{run / 'hydra' / 'config.yaml'}")
    except (OSError, yaml.YAMLError, CheckpointError):
        cfg = {}
    sim = (cfg.get("env") or {}).get("sim") or {}
    log = cfg.get("logger") or {}
    reward = sim.get("reward", "proposed") if cfg else None
    return {"reward": reward, "seed": cfg.get("seed"), "map": sim.get("map", "train"),
            "eval_map": log.get("eval_map"), "eval_episodes": log.get("eval_episodes"),
            "eval_max_steps": log.get("eval_max_steps"), "eval_interval": log.get("eval_interval")}


def _label(info: dict, run: Path) -> str:
    if info["reward"] is None:
        return run.name
    text = REWARDS.get(info["reward"], f"{info['reward']} reward").split(" (")[0]
    return f"{text}, seed {info['seed']}" if info["seed"] is not None else text


def _kilo(x, _pos):
    return f"{x / 1000:g}k" if abs(x) >= 1000 else f"{x:g}"


def training_figure(runs: list[Path], labels: list[str] | None = None):
    """The figure: one return axis per reward, travel distance in training, greedy travel distance."""
    runs = [Path(r) for r in runs]
    infos = [run_info(r) for r in runs]
    labels = labels or [_label(i, r) for i, r in zip(infos, runs)]
    rewards = list(dict.fromkeys(i["reward"] or "unknown" for i in infos))
    n = len(rewards) + 2
    plt = _pyplot()
    from matplotlib.ticker import FuncFormatter

    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 4.4))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    ret_axes = dict(zip(rewards, axes[: len(rewards)]))
    ax_td, ax_eval = axes[-2], axes[-1]
    for k, (run, info, label) in enumerate(zip(runs, infos, labels)):
        colour = colours[k % len(colours)]
        x, y = read_scalar(run, "episode_return")
        if len(x):
            ret_axes[info["reward"] or "unknown"].plot(x, smooth(y), "-", color=colour, lw=1.4, label=label)
        x, y = read_scalar(run, "episode_travel_distance")
        if len(x):
            ax_td.plot(x, smooth(y), "-", color=colour, lw=1.4, label=label)
            ax_td.axhline(y[0], ls=":", color=colour, lw=1)
        x, y = read_scalar(run, "eval_travel_distance")
        if len(x):
            eval_label = label if len({i["eval_map"] for i in infos}) == 1 else f"{label} ({info['eval_map']})"
            ax_eval.plot(x, y, "o-", color=colour, lw=1.2, ms=4, label=eval_label)
    for reward, ax in ret_axes.items():
        ax.set_title(f"training return, {REWARDS.get(reward, reward + ' reward')}", fontsize=11)
        ax.set_ylabel("episode return (smoothed over 5 logs)", fontsize=10)
    maps = sorted({str(i["map"]) for i in infos})
    ax_td.set_title(f"travel distance per training episode\n(map {', '.join(maps)}, with exploration)", fontsize=11)
    ax_td.set_ylabel("horizontal travel distance (m)", fontsize=10)
    ax_td.plot([], [], ":", color="grey", lw=1, label="first logged window (random policy)")
    eval_maps = sorted({str(i["eval_map"]) for i in infos if i["eval_map"]})
    sizes = {(i["eval_episodes"], i["eval_max_steps"]) for i in infos if i["eval_map"]}
    size = ""
    if len(sizes) == 1:
        episodes, steps = sizes.pop()
        size = f"\n{episodes} trial{'s' if episodes != 1 else ''} of up to {steps} steps per point"
    ax_eval.set_title(f"greedy travel distance on {', '.join(eval_maps) or 'the evaluation map'}{size}", fontsize=11)
    ax_eval.set_ylabel("travel distance (m)", fontsize=10)
    for ax in axes:
        ax.set_xlabel("training frames", fontsize=10)
        ax.xaxis.set_major_formatter(FuncFormatter(_kilo))
        ax.tick_params(labelsize=9)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=9)
    fig.tight_layout()
    return fig



# ------------------------------------------------------------------------------ tables
def partial_tables(rows: list[dict], seeds=SEEDS) -> dict[str, dict]:
    """Each reward's validation table over the candidates that flew every seed so far."""
    have = {str(r["method"]) for r in rows}
    out = {}
    for reward in TUNED_REWARDS:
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
             "", "Protocol: docs/table1_protocol.md. Command: `python recipes/tables.py mode=tuning inputs=[" + ",".join(str(p) for p in trials)
             + f"] out={out}" + (" partial=true" if block is None else "") + "`.", ""]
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
    write_json_md(out, name, data, text)
    return text


# ------------------------------------------------------------------ the evaluation's outputs
ROOT = Path(__file__).resolve().parents[2]
CONFIG_DIR = ROOT / "recipes" / "config"  # the evaluation configs
DOCS = ROOT / "docs"  # committed documentation and results (tracked in git)
# the named configs that own committed results, and the keys a run of them may override: those that change
# neither the trials nor the tables
COMMITTED_CONFIGS = ("table1", "table1_seeds")
NEUTRAL_KEYS = ("jobs", "threads", "backend", "record")


def _output_dirs(cfg: dict) -> dict:
    """Every folder the evaluation writes into, by config key."""
    dirs = {"out_dir": cfg.get("out_dir"), "seed_table.out_dir": (cfg.get("seed_table") or {}).get("out_dir")}
    if int((cfg.get("record") or {}).get("trials", 0) or 0) > 0:
        dirs["record.dir"] = (cfg.get("record") or {}).get("dir")
    return {k: v for k, v in dirs.items() if isinstance(v, str) and v.strip()}


def _inside(path: str, folder: Path) -> bool:
    p, f = Path(path).resolve(), folder.resolve()
    return p == f or f in p.parents


def check_outputs(cfg: dict, config: Path, pristine: dict, config_dir: Path = CONFIG_DIR, docs: Path = DOCS):
    """Refuse (``SystemExit`` naming the key) an output folder inside ``docs/`` unless the run is one of the
    named configs that own the committed results (:data:`COMMITTED_CONFIGS`), as it stands.

    ``config``: the config file the run composed; ``pristine``: that config composed without overrides. An
    owner writes into ``docs/`` only where its own file says, and only with overrides of
    :data:`NEUTRAL_KEYS` (no ``quick=true``, ``trials``, ``maps`` or ``generalisation`` of its own; ``quick``
    is judged by the keys it sets).
    """
    in_docs = {k: v for k, v in _output_dirs(cfg).items() if _inside(v, docs)}
    if not in_docs:
        return
    where = ", ".join(f"{k}={v}" for k, v in in_docs.items())
    owner = Path(config).resolve().parent == Path(config_dir).resolve() and Path(config).stem in COMMITTED_CONFIGS
    if not owner:
        raise SystemExit(f"evaluation config: {where} is inside docs/, which holds the committed results; only "
                         f"the configs that own them write there (python recipes/evaluate.py --config-name "
                         f"{' / '.join(COMMITTED_CONFIGS)}); give another out_dir (default: runs/eval/<date_time>)")
    own = {k: v for k, v in _output_dirs(pristine).items() if _inside(v, docs)}
    for key, value in in_docs.items():
        if key not in own or Path(own[key]).resolve() != Path(value).resolve():
            raise SystemExit(f"evaluation config: {key}={value} is inside docs/; --config-name {Path(config).stem} "
                             f"writes into docs/ only {', '.join(f'{k}={v}' for k, v in own.items())}")
    changed = sorted(k for k in set(cfg) | set(pristine) if k not in NEUTRAL_KEYS and k not in in_docs
                     and k not in ("out_dir", "seed_table", "quick") and cfg.get(k) != pristine.get(k))
    st, st0 = dict(cfg.get("seed_table") or {}), dict(pristine.get("seed_table") or {})
    if "seed_table.out_dir" not in in_docs:
        st.pop("out_dir", None), st0.pop("out_dir", None)
    if st != st0:
        changed.append("seed_table")
    if changed:
        raise SystemExit(f"evaluation config: --config-name {Path(config).stem} writes the committed results in "
                         f"docs/ as the config stands, but this run changes {', '.join(changed)}; write a changed "
                         "protocol elsewhere (out_dir=runs/eval/NAME)")


def picture_name(map_name: str) -> str:
    """A file-name part for a map given by name, ``procedural:<seed>`` or a path to a YAML file."""
    if map_name.endswith((".yaml", ".yml")):
        map_name = Path(map_name).stem
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in map_name)


def write_seed_tables(out: Path, cfg: dict, rows: list[dict]):
    """With ``seed_table`` set: Table I over seeds (vertinav/eval/seed_table.py) from the methods named
    ``<group>_s<seed>``, as ``<name>.json``, ``.md`` and ``.png``, with the trial rows it read as ``<name>_trials.csv``.

    Without ``seed_table.tuning``: the maps' table, and the generalisation maps' as ``<name>_generalisation``.
    With ``seed_table.tuning`` (a JSON file with the ``"tuning"`` and ``"winner"`` blocks, ``recipes/tables.py
    mode=tuning``): the tuned Table I (:func:`~vertinav.eval.seed_table.final_table`), every map but the fresh test
    maps (:data:`~vertinav.eval.splits.FRESH_TEST_MAPS`) in one table, the fresh maps' beside it under ``"fresh"``:
    what ``recipes/tables.py mode=final`` makes of the same rows.

    They go to ``seed_table.out_dir`` when it is set (``recipes/config/table1_seeds.yaml``: docs/results, while
    the trials and per-method tables stay in the run's ``out_dir``), else beside the other outputs."""
    st = cfg.get("seed_table")
    if not st:
        return
    if st.get("out_dir"):
        out = Path(st["out_dir"])
        out.mkdir(parents=True, exist_ok=True)
    name = st.get("name") or "table1_seeds"
    groups = st.get("groups") or {"baseline": "baseline", "proposed": "proposed"}
    protocol = {k: cfg.get(k) for k in ("maps", "trials", "flight_time_cap", "seed", "start_noise", "epsilon")}
    if st.get("tuning"):
        from vertinav.eval.seed_table import final_table
        from vertinav.eval.splits import FRESH_TEST_MAPS

        data = json.loads(Path(st["tuning"]).read_text())
        protocol["generalisation"] = cfg.get("generalisation")
        parts = [("", final_table(rows, groups, {k: data[k] for k in ("tuning", "winner") if k in data},
                                  FRESH_TEST_MAPS, protocol=protocol), rows)]
    else:
        parts = []
        for suffix, part in (("", [r for r in rows if r["map"] in cfg["maps"]]),
                             ("_generalisation", [r for r in rows if r["map"] not in cfg["maps"]])):
            if part:
                gen = {"maps": sorted({r["map"] for r in part}), "trials": (cfg.get("generalisation") or {}).get(
                    "trials", cfg["trials"])} if suffix else {}
                parts.append((suffix, seed_table(part, groups, protocol={**protocol, **gen}), part))
    for suffix, table, part in parts:
        (out / f"{name}{suffix}.json").write_text(json.dumps(table, indent=1))
        (out / f"{name}{suffix}.md").write_text(render_seed_table(table))
        plot_seed_spread(table, out / f"{name}{suffix}.png")
        write_trials(out / f"{name}{suffix}_trials.csv", table_rows(part, groups))


def summarise(values) -> dict:
    """Mean, sample standard deviation and the t-interval of the mean (95 %) of ``values``."""
    from scipy import stats

    v = np.asarray(values, float)
    n = len(v)
    sd = float(v.std(ddof=1)) if n > 1 else 0.0
    half = float(stats.t.ppf(0.975, n - 1) * sd / math.sqrt(n)) if n > 1 else 0.0
    return {"mean": float(v.mean()), "std": sd, "ci95": [float(v.mean()) - half, float(v.mean()) + half]}


def summary_table(eval_maps, methods, results_by_job) -> tuple[dict, list[dict], dict]:
    """(summary, trial rows, paths by map) of finished jobs: per map and method TD and T (mean, std, interval),
    collisions, net progress and bars crossed; with ``proposed`` and ``baseline`` among the methods, their TD
    ratio with Welch's t-test and the Mann-Whitney test.

    ``eval_maps``: ``[(map, trials)]`` in table order; ``results_by_job``: ``(map, method) -> (results, paths)``.
    """
    from scipy import stats

    all_rows, summary, paths_by_map = [], {}, {}
    for map_name, trials in eval_maps:
        summary[map_name], paths_by_map[map_name] = {}, {}
        for method in methods:
            results, paths = results_by_job[(map_name, method)]
            for i, r in enumerate(results):
                all_rows.append({"map": map_name, "method": method, "trial": i, **r})
            td = summarise([r["travel_distance"] for r in results])
            tt = summarise([r["flight_time"] for r in results])
            summary[map_name][method] = {"td_mean": td["mean"], "td_std": td["std"], "td_ci95": td["ci95"],
                                         "t_mean": tt["mean"], "t_std": tt["std"], "t_ci95": tt["ci95"],
                                         "trials": trials,
                                         "collisions": sum(r["end"] == "collision" for r in results),
                                         "net_progress_mean": float(np.mean([abs(r["net_progress"])
                                                                             for r in results])),
                                         "bars_crossed_mean": float(np.mean([r["bars_crossed"] for r in results]))}
            paths_by_map[map_name][method] = paths
        if "proposed" in methods and "baseline" in methods:
            a = [r["travel_distance"] for r in all_rows if r["map"] == map_name and r["method"] == "proposed"]
            b = [r["travel_distance"] for r in all_rows if r["map"] == map_name and r["method"] == "baseline"]
            varied = np.std(a) + np.std(b) > 0  # the tests are undefined for two constant samples
            summary[map_name]["proposed_vs_baseline"] = {
                "welch_t_p": float(stats.ttest_ind(a, b, equal_var=False).pvalue) if varied else math.nan,
                "mann_whitney_p": float(stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)
                if varied else math.nan,
                "td_ratio": float(np.mean(a) / np.mean(b)) if np.mean(b) > 0 else math.inf,
            }
    return summary, all_rows, paths_by_map


def write_outputs(out: Path, cfg, summary, rows, paths_by_map, elapsed):
    table = {MAP_KEYS[m]: {k: {kk: vv for kk, vv in v.items() if kk in ("td_mean", "td_std", "t_mean", "t_std",
                                                                         "trials")}
                           for k, v in summary[m].items() if k != "proposed_vs_baseline"}
             for m in summary if m in MAP_KEYS}
    (out / "table1.json").write_text(json.dumps(table, indent=2))
    (out / "summary.json").write_text(json.dumps({"summary": summary, "elapsed_s": elapsed,
                                                  "config": cfg}, indent=2, default=str))
    write_trials(out / "trials.csv", rows)
    lines = ["| Map | Method | TD (m) ours | T (s) ours | TD (m) paper | T (s) paper | collisions "
             "| net progress (m) | bars crossed |",
             "|---|---|---|---|---|---|---|---|---|"]
    for m in summary:
        for method, s in summary[m].items():
            if method == "proposed_vs_baseline":
                continue
            paper = PAPER_TABLE1.get(m, {}).get(method)
            p_td, p_t = (f"{paper[0]:.2f}", f"{paper[1]:.2f}") if paper else ("-", "-")
            lines.append(f"| {MAP_KEYS.get(m, m)} | {method} | {s['td_mean']:.2f} +- {s['td_std']:.2f} | "
                         f"{s['t_mean']:.1f} +- {s['t_std']:.1f} | {p_td} | {p_t} | {s['collisions']}/{s['trials']} | "
                         f"{s['net_progress_mean']:.1f} | {s['bars_crossed_mean']:.1f} |")
    lines += ["", "| Map | Proposed/Baseline TD ratio (ours) | paper | Welch t-test p | Mann-Whitney p |",
              "|---|---|---|---|---|"]
    for m in summary:
        c = summary[m].get("proposed_vs_baseline")
        if c:
            paper = PAPER_TABLE1.get(m)
            pr = f"{paper['proposed'][0] / paper['baseline'][0]:.2f}" if paper else "-"
            lines.append(f"| {MAP_KEYS.get(m, m)} | {c['td_ratio']:.2f} | {pr} | {c['welch_t_p']:.2g} | "
                         f"{c['mann_whitney_p']:.2g} |")
    (out / "table1.md").write_text("\n".join(lines) + "\n")
    plot_results(out, summary, rows, paths_by_map)


METHOD_COLORS = {"random": "0.6", "baseline": "tab:orange", "proposed": "tab:blue"}
OTHER_COLORS = ["tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:red"]


def method_colors(methods) -> dict:
    """A colour for each of any number of methods: random, baseline and proposed keep theirs; the others take
    :data:`OTHER_COLORS` while they last, else evenly spaced colours of the ``turbo`` colormap (one each)."""
    methods = list(dict.fromkeys(methods))
    others = [m for m in methods if m not in METHOD_COLORS]
    if len(others) <= len(OTHER_COLORS):
        palette = OTHER_COLORS[:len(others)]
    else:
        import matplotlib

        palette = [tuple(float(c) for c in rgba) for rgba in
                   matplotlib.colormaps["turbo"](np.linspace(0.05, 0.95, len(others)))]
    colors = dict(zip(others, palette))
    return {m: METHOD_COLORS.get(m) or colors[m] for m in methods}


def _arc_length(corridor, xy: np.ndarray, every: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Arc length along the circuit of every ``every``-th point (and the indices used)."""
    idx = np.arange(0, len(xy), every)
    return np.array([corridor.project(xy[i])[0] for i in idx]), idx


def plot_results(out, summary, rows, paths_by_map):
    """Per map: the flown trials from above and from the side (altitude along the circuit, the bars
    drawn), starts and crashes marked; and the TD distributions as box plots."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle

    from vertinav.envs.mapviz import plot_map
    from vertinav.envs.maps import load_map

    ends = {(r["map"], r["method"], r["trial"]): r["end"] for r in rows}
    for m, by_method in paths_by_map.items():
        colors = method_colors(by_method)
        spec = load_map(m)
        fig, (top, side) = plt.subplots(2, 1, figsize=(10, 9.5), gridspec_kw={"height_ratios": [2.2, 1]})
        plot_map(spec, top, show_starts=False, title=f"{m}: every trial from above (colour = method)")
        for method, paths in by_method.items():
            c = colors[method]
            for k, p in enumerate(paths):
                top.plot(p[:, 0], p[:, 1], color=c, lw=0.7, alpha=0.55, label=method if k == 0 else None)
                top.plot(p[0, 0], p[0, 1], "o", ms=3, color=c)
                if ends.get((m, method, k)) == "collision":
                    top.plot(p[-1, 0], p[-1, 1], "x", ms=6, mew=1.5, color="red")
        handles, labels = top.get_legend_handles_labels()
        handles += [Line2D([], [], ls="", marker="o", color="k", ms=3), Line2D([], [], ls="", marker="x", color="red")]
        labels += ["start", "collision"]
        top.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
        # side view: altitude against the arc length along the circuit; bars as the height they block
        length = spec.corridor.length
        for ob in spec.obstacles:
            if ob.kind != "bar":
                continue
            s_bar = spec.corridor.project(np.asarray(ob.xy))[0]
            below, above = spec.bar_gaps(ob)
            low = ob.params["z"] < spec.height / 2
            side.add_patch(Rectangle((s_bar - ob.params["depth"], below), 2 * ob.params["depth"],
                                     spec.height - above - below, color="tab:red" if low else "tab:purple",
                                     alpha=0.6, lw=0))
        for method, paths in by_method.items():
            c = colors[method]
            for k, p in enumerate(paths):
                s_arc, idx = _arc_length(spec.corridor, p[:, :2], every=2)
                z = p[idx, 2].astype(float)
                wrap = np.flatnonzero(np.abs(np.diff(s_arc)) > length / 2) + 1  # a lap: break the line
                side.plot(np.insert(s_arc, wrap, np.nan), np.insert(z, wrap, np.nan), color=c, lw=0.8, alpha=0.6)
                if ends.get((m, method, k)) == "collision":
                    side.plot(spec.corridor.project(p[-1, :2])[0], p[-1, 2], "x", ms=6, mew=1.5, color="red")
        side.set_xlim(0, length)
        side.set_ylim(0, spec.height)
        side.set_xlabel("arc length along the circuit (m)")
        side.set_ylabel("altitude z (m)")
        side.set_title("from the side: altitude along the circuit (red: low bars to climb over, "
                       "purple: high bars to duck under)", fontsize=9)
        side.legend([Patch(color=colors[k]) for k in by_method], list(by_method), loc="upper left",
                    bbox_to_anchor=(1.01, 1.0), fontsize=7)
        fig.tight_layout()
        fig.savefig(out / f"trajectories_{picture_name(m)}.png", dpi=100)
        plt.close(fig)
    maps = list(summary)
    fig, axes = plt.subplots(1, len(maps), figsize=(3.2 * len(maps) + 1.6, 3.8), squeeze=False)
    for ax, m in zip(axes[0], maps):
        methods = [k for k in summary[m] if k != "proposed_vs_baseline"]
        data = [[r["travel_distance"] for r in rows if r["map"] == m and r["method"] == k] for k in methods]
        box = ax.boxplot(data, tick_labels=methods, showmeans=True, patch_artist=True)
        for patch, k in zip(box["boxes"], methods):
            patch.set_facecolor(method_colors(methods)[k])
            patch.set_alpha(0.5)
        ax.set_title(m, fontsize=9)
        ax.set_ylabel("travel distance TD (m)")
        ax.tick_params(axis="x", labelsize=7)
    axes[0][-1].legend([Line2D([], [], color="tab:orange"), Line2D([], [], ls="", marker="^", color="tab:green"),
                        Patch(facecolor="0.8", edgecolor="k"), Line2D([], [], color="k"),
                        Line2D([], [], ls="", marker="o", mfc="none", color="k")],
                       ["median", "mean", "middle half of the trials", "whiskers: trials within 1.5 box heights", "outlier trial"],
                       loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "td_distributions.png", dpi=100)
    plt.close(fig)
