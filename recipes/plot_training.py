"""Learning curves from the CSV logs of one or more runs.

    python recipes/plot_training.py runs/d3qn_proposed runs/d3qn_baseline --out docs/images/learning_curves.png

Plots episode return, episode travel distance (training maze, with exploration)
and greedy evaluation travel distance (test map) over frames, with the random
policy's level (the first logged window, taken at epsilon ~ 1) as a reference.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read_scalar(run: Path, name: str):
    path = run / "logs" / "scalars" / f"{name}.csv"
    if not path.exists():
        return np.zeros(0), np.zeros(0)
    rows = [r for r in csv.reader(path.open()) if r and r[0].replace(".", "").isdigit()]
    steps = np.array([float(r[0]) for r in rows])
    values = np.array([float(r[1]) for r in rows])
    order = np.argsort(steps, kind="stable")
    return steps[order], values[order]


def smooth(y, k=5):
    if len(y) < k:
        return y
    return np.convolve(np.pad(y, (k // 2, k - 1 - k // 2), mode="edge"), np.ones(k) / k, mode="valid")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--out", default="docs/images/learning_curves.png")
    args = ap.parse_args()
    panels = [("episode_return", "episode return (training)"),
              ("episode_travel_distance", "travel distance per episode, training maze (m)"),
              ("eval_travel_distance", "greedy travel distance, test map (m)")]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for run in map(Path, args.runs):
        for ax, (key, title) in zip(axes, panels):
            x, y = read_scalar(run, key)
            if len(x) == 0:
                continue
            style = "o-" if key.startswith("eval") else "-"
            ax.plot(x, y if key.startswith("eval") else smooth(y), style, label=run.name, lw=1.2, ms=3)
            if key == "episode_travel_distance":
                ax.axhline(y[0], ls=":", color=ax.lines[-1].get_color(), lw=1)
    for ax, (_, title) in zip(axes, panels):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("frames")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[1].text(0.02, 0.95, "dotted: first window (epsilon ~ 1, random policy)", transform=axes[1].transAxes,
                 fontsize=7, va="top")
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
