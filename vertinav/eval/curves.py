"""Learning curves over seeds: the validation score of a run's snapshots against frames and training time.

A run keeps slim snapshots every ``checkpoint.interval`` frames (``runs/<name>/snapshots/frames_<n>.pt``).
Flown by the validation protocol (``recipes/config/validation.yaml``) under the method name
``<group>_f<frames>_s<seed>`` (the final checkpoint as ``<group>_s<seed>``, at the run's total frames),
each snapshot gives a seed's score at that many frames: the mean absolute net progress over the
validation trials, as :mod:`vertinav.eval.validation_table` scores a candidate. Per group and frame count
the curve is the mean over seeds with a 95 % percentile bootstrap interval over seeds; the training time
at a frame count is the run's own (``logs/scalars/frames_per_s.csv``: frames over the seconds spent
collecting and learning so far), averaged over the group's seeds.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
from scipy import stats

from vertinav.eval.seed_table import split_method
from vertinav.eval.splits import check_validation_maps

__all__ = ["snapshot_name", "split_snapshot", "seed_scores", "training_seconds", "learning_curves", "plot_curves"]

_AT = re.compile(r"^(?P<group>.+)_f(?P<frames>[0-9]+)$")


def snapshot_name(group: str, frames: int, seed: int) -> str:
    """``("baseline_default", 50000, 1)`` -> ``"baseline_default_f50000_s1"``."""
    return f"{group}_f{int(frames)}_s{int(seed)}"


def split_snapshot(method: str, final_frames: int) -> tuple[str, int, int] | None:
    """``(group, frames, seed)`` of a snapshot's or a final checkpoint's method name; None for another name."""
    group, seed = split_method(method)
    if seed is None:
        return None
    m = _AT.match(group)
    return (m["group"], int(m["frames"]), seed) if m else (group, int(final_frames), seed)


def seed_scores(rows: Iterable[Mapping], groups: Iterable[str], final_frames: int) -> dict:
    """``{group: {frames: {seed: score}}}``: each snapshot's mean absolute net progress over its trials.
    Only validation maps are accepted; a snapshot that did not fly every map of the rows is a ValueError."""
    groups = set(groups)
    flights: dict = {}
    maps = set()
    for r in rows:
        key = split_snapshot(str(r["method"]), final_frames)
        if key is None or key[0] not in groups:
            continue
        maps.add(str(r["map"]))
        flights.setdefault(key, {}).setdefault(str(r["map"]), []).append(abs(float(r["net_progress"])))
    check_validation_maps(sorted(maps))
    out: dict = {}
    for (group, frames, seed), per_map in flights.items():
        if set(per_map) != maps:
            raise ValueError(f"{snapshot_name(group, frames, seed)}: flew {sorted(per_map)}, not every map {sorted(maps)}")
        out.setdefault(group, {}).setdefault(frames, {})[seed] = float(np.mean([np.mean(v) for v in per_map.values()]))
    return out


def training_seconds(scalars: str | Path, frames: int) -> float:
    """A run's training seconds at ``frames`` from its ``frames_per_s.csv`` (``step,value`` rows): frames over
    the rate at the logged step nearest below or at ``frames``; NaN when the log has no such step."""
    best = None
    with open(Path(scalars) / "frames_per_s.csv", newline="") as f:
        for step, value in csv.reader(f):
            step = int(float(step))
            if step <= frames and (best is None or step > best[0]):
                best = (step, float(value))
    if best is None or best[1] <= 0:
        return math.nan
    return frames / best[1]  # the run's mean rate so far, carried to the frame count


def _ci(values: np.ndarray, samples: int, seed: int) -> tuple[float, float]:
    if len(values) < 2 or np.all(values == values[0]):
        return float(values.mean()), float(values.mean())
    res = stats.bootstrap((values,), np.mean, n_resamples=int(samples), confidence_level=0.95, method="percentile",
                          random_state=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def learning_curves(scores: Mapping, logs: Mapping[str, str | Path] | None = None, samples: int = 10000,
                    boot_seed: int = 0) -> dict:
    """``{group: {"frames": [...], "seeds": [[...]], "mean": [...], "ci95": [[lo, hi], ...],
    "minutes": [...]}}`` from :func:`seed_scores`. ``logs``: run name (``<group>_s<seed>``) -> its
    ``logs/scalars`` folder; ``minutes`` is the mean over seeds of their training time (NaN without logs)."""
    out = {}
    for group, by_frames in scores.items():
        entry = {"frames": [], "seeds": [], "mean": [], "ci95": [], "minutes": []}
        for frames in sorted(by_frames):
            per_seed = by_frames[frames]
            values = np.array([per_seed[s] for s in sorted(per_seed)])
            minutes = [training_seconds(logs[f"{group}_s{s}"], frames) / 60 for s in sorted(per_seed)
                       if logs and f"{group}_s{s}" in logs]
            entry["frames"].append(int(frames))
            entry["seeds"].append(sorted(per_seed))
            entry["mean"].append(float(values.mean()))
            entry["ci95"].append(list(_ci(values, samples, boot_seed)))
            entry["minutes"].append(float(np.mean(minutes)) if minutes else math.nan)
        out[group] = entry
    return out


def plot_curves(curves: Mapping, path: str | Path, title: str = "") -> None:
    """Two panels: the validation score (mean absolute net progress, m) against frames and against training
    minutes, one line per group with its 95 % seed-bootstrap band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for group, c in curves.items():
        lo, hi = np.array([x[0] for x in c["ci95"]]), np.array([x[1] for x in c["ci95"]])
        n = max(len(s) for s in c["seeds"])
        for ax, x in ((axes[0], np.array(c["frames"]) / 1000), (axes[1], np.array(c["minutes"]))):
            if np.isnan(x).all():
                continue
            (line,) = ax.plot(x, c["mean"], marker="o", label=f"{group} ({n} seeds)")
            ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2)
    axes[0].set_xlabel("frames (thousands)")
    axes[1].set_xlabel("training time (min: collecting and learning)")
    axes[0].set_ylabel("validation score: mean |net progress| (m)")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
