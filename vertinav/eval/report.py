"""Figures and tables written from flown trials and training logs: what the recipes draw and write.

* :func:`training_figure`: the learning curves of run folders (``recipes/plots.py mode=runs``): one
  return axis per reward, the travel distance per training episode, the greedy evaluation's travel distance.
* :func:`write_tuning`: the tuning protocol's tables and winners (``recipes/tables.py mode=tuning``).
* :func:`write_json_md`: a table's ``NAME.json`` and ``NAME.md``.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import yaml

from vertinav.eval.seed_table import read_trials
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
    try:
        cfg = yaml.safe_load((run / "hydra" / "config.yaml").read_text()) or {}
    except (OSError, yaml.YAMLError):
        cfg = {}
    sim = (cfg.get("env") or {}).get("env") or {}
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
