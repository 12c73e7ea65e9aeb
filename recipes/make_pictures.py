"""Pictures for the README and docs: every map from above, and depth frames.

    python recipes/make_pictures.py [out=runs/pictures]   # out=docs/images refreshes the committed ones

Depth frames are taken in the training maze at start poses in front of a low
bar and a high bar, at the default resolution and at 128x160; with
``MUJOCO_GL=egl`` an RGB view from the same pose is added when rendering works.
"""

from __future__ import annotations

import sys
from pathlib import Path

import hydra

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from vertinav.envs import NavSimulator  # noqa: E402
from vertinav.envs.mapviz import save_map_picture  # noqa: E402
from vertinav.eval.config import check_command_line, run_task, validate  # noqa: E402


def depth_figure(out: Path):
    no_noise = {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}
    views = [(1, "low bar ahead (climb over)"), (2, "high bar ahead (duck under)"), (0, "open corridor, pillar")]
    fig, axes = plt.subplots(2, len(views), figsize=(4 * len(views), 6))
    for row, cam in enumerate(({}, {"height": 128, "width": 160})):
        sim = NavSimulator({"map": "train", "start_noise": no_noise, "camera": cam})
        for col, (start, title) in enumerate(views):
            depth = sim.reset(start_index=start)["depth"]
            ax = axes[row, col]
            im = ax.imshow(depth, cmap="viridis_r", vmin=0, vmax=sim.camera.max_range)
            ax.set_title(f"{title}\n{depth.shape[0]}x{depth.shape[1]} depth", fontsize=9)
            ax.axis("off")
    fig.colorbar(im, ax=axes, shrink=0.6, label="z-depth (m)")
    fig.savefig(out / "depth_frames.png", dpi=100, bbox_inches="tight")
    plt.close(fig)


def rgb_figure(out: Path):
    """Needs an OpenGL context (MUJOCO_GL=egl headless); skipped with a note when none works."""
    try:
        sim = NavSimulator({"map": "train", "start_noise": {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}})
        views = []
        for start in (1, 2, 0):
            sim.reset(start_index=start)
            views.append(sim.render_rgb(240, 320))
    except Exception as err:  # no GL context on this machine
        print(f"RGB pictures skipped: {err}")
        return
    fig, axes = plt.subplots(1, len(views), figsize=(12, 3.2))
    for ax, img, title in zip(axes, views, ("low bar ahead", "high bar ahead", "open corridor")):
        ax.imshow(img)
        ax.set_title(f"RGB (mujoco.Renderer): {title}", fontsize=9)
        ax.axis("off")
    fig.savefig(out / "rgb_frames.png", dpi=100, bbox_inches="tight")
    plt.close(fig)


def run(cfg: dict) -> int:
    out = Path(cfg["out"])
    out.mkdir(parents=True, exist_ok=True)
    for name in ("train", "map_a", "map_b", "map_c", "procedural:7"):
        save_map_picture(name, str(out / f"map_{name.replace(':', '_')}.png"))
    depth_figure(out)
    rgb_figure(out)
    print(f"pictures written to {out}")
    return 0


CONFIG_DIR = Path(__file__).resolve().parent / "config"  # absolute: the recipe also runs loaded as a file


@hydra.main(config_path=str(CONFIG_DIR), config_name="make_pictures", version_base="1.3")
def hydra_main(cfg) -> None:
    """Bad input, the file system (read-only, full disk, a name too long, not a folder) and Ctrl-C end in
    one line and a non-zero exit status (:func:`vertinav.cli.one_line_errors`), never a traceback."""
    run_task("make_pictures", run, cfg, validate)


def main(argv=None) -> None:
    """``argv``: the overrides (default: ``sys.argv[1:]``); a bad key or value ends in one line."""
    if argv is not None:
        sys.argv = [sys.argv[0], *argv]
    check_command_line("make_pictures", sys.argv[1:])  # unknown key ("did you mean"), wrong type: before Hydra
    hydra_main()


if __name__ == "__main__":
    main()
