"""Top-view pictures of maps (and flown trajectories) with matplotlib."""

from __future__ import annotations

import math

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from vertinav.envs.maps import MapSpec, load_map  # noqa: E402

KIND_COLORS = {"pillar": "#8c6d4f", "column": "#7a7f8c", "cylinder": "#3373b3", "panel": "#b39966",
               "human": "#d9a580", "bar_low": "#d93326", "bar_high": "#7b3fbf"}


def _rect(ax, xy, length, width, yaw, color, label=None):
    c, s = math.cos(yaw), math.sin(yaw)
    corners = [(-length / 2, -width / 2), (length / 2, -width / 2), (length / 2, width / 2), (-length / 2, width / 2)]
    pts = [(xy[0] + c * x - s * y, xy[1] + s * x + c * y) for x, y in corners]
    ax.add_patch(Polygon(pts, closed=True, color=color, label=label))


def plot_map(map_spec: MapSpec | str, ax=None, trajectories=None, show_starts=True, title=None):
    """Draw ``map_spec`` from above; ``trajectories`` is a list of [N, >=2] xy arrays."""
    m = load_map(map_spec) if not isinstance(map_spec, MapSpec) else map_spec
    if ax is None:
        _, ax = plt.subplots(figsize=(8, 8 * 0.6))
    left, right = m.corridor.side_polygons()
    ax.add_patch(Polygon(left, closed=True, fill=False, lw=2, ec="k"))
    ax.add_patch(Polygon(right, closed=True, fill=False, lw=2, ec="k"))
    seen = set()

    def once(name):
        if name in seen:
            return None
        seen.add(name)
        return name

    for ob in m.obstacles:
        p = ob.params
        if ob.kind in ("pillar", "cylinder"):
            ax.add_patch(Circle(ob.xy, p["radius"], color=KIND_COLORS[ob.kind], label=once(ob.kind)))
        elif ob.kind == "column":
            _rect(ax, ob.xy, p["size"], p["size"], ob.heading, KIND_COLORS["column"], once("column"))
        elif ob.kind == "panel":
            _rect(ax, ob.xy, p["length"], p["thickness"], ob.heading + math.radians(p["yaw"]), KIND_COLORS["panel"],
                  once("panel"))
        elif ob.kind == "human":
            ax.add_patch(Circle(ob.xy, 0.22, color=KIND_COLORS["human"], label=once("human")))
        elif ob.kind == "bar":
            kind = "bar_low" if p["z"] < m.height / 2 else "bar_high"
            _rect(ax, ob.xy, p["depth"] * 2, m.corridor.width, ob.heading, KIND_COLORS[kind],
                  once("low bar (climb over)" if kind == "bar_low" else "high bar (duck under)"))
    if show_starts:
        xs = [s[0] for s in m.starts]
        ys = [s[1] for s in m.starts]
        ax.scatter(xs, ys, c="red", s=30, zorder=5, label="start poses")
        for s in m.starts:
            ax.arrow(s[0], s[1], 0.8 * math.cos(s[3]), 0.8 * math.sin(s[3]), head_width=0.25, color="red", zorder=5)
    for traj in trajectories or []:
        ax.plot(traj[:, 0], traj[:, 1], lw=1, alpha=0.8)
    both = np.concatenate([left, right])
    lo, hi = both.min(0) - 1.0, both.max(0) + 1.0
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"{m.name}  (circuit {m.corridor.length:.0f} m)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, framealpha=0.8)
    return ax


def save_map_picture(map_name: str, path: str, trajectories=None, title=None):
    fig, ax = plt.subplots(figsize=(9, 6))
    plot_map(map_name, ax, trajectories=trajectories, title=title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
