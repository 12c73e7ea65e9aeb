"""Learning curves from the CSV logs of one or more training runs.

    python recipes/plot_training.py runs/d3qn_proposed runs/d3qn_baseline --out curves.png

Each run is labelled by its reward and seed (read from ``RUN/hydra/config.yaml``; ``--labels`` to
name them yourself). Panels: the training return with one axis per reward (the proposed and the
baseline rewards have different scales), the horizontal travel distance per training episode
(training map, with exploration; dotted: the first logged window, a random policy), and the
greedy evaluation's travel distance on the map the recipe evaluates on (named in the title).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

from vertinav.cli import one_line_errors  # noqa: E402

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


def plot(runs: list[Path], labels: list[str] | None = None):
    """The figure: one return axis per reward, travel distance in training, greedy travel distance."""
    runs = [Path(r) for r in runs]
    infos = [run_info(r) for r in runs]
    labels = labels or [_label(i, r) for i, r in zip(infos, runs)]
    rewards = list(dict.fromkeys(i["reward"] or "unknown" for i in infos))
    n = len(rewards) + 2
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


def main(argv=None) -> int:
    """Bad input, the file system (read-only, full disk, a name too long, not a folder) and Ctrl-C end in
    one line and a non-zero exit status (:func:`vertinav.cli.one_line_errors`), never a traceback."""
    with one_line_errors("plot_training"):
        return run(argv)


def run(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="run folders (runs/<name>) with logs/scalars/*.csv")
    ap.add_argument("--labels", nargs="+", help="a legend label per run (default: reward and seed)")
    ap.add_argument("--out", default="docs/images/learning_curves.png")
    args = ap.parse_args(argv)
    missing = [r for r in args.runs if not (Path(r) / "logs" / "scalars").is_dir()]
    if missing:
        ap.error(f"no logs/scalars in {', '.join(missing)} (a run folder written by recipes/d3qn.py)")
    if args.labels and len(args.labels) != len(args.runs):
        ap.error(f"--labels: {len(args.labels)} labels for {len(args.runs)} runs")
    fig = plot(args.runs, args.labels)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    main()  # errors end the process with their own status
