"""Training plots: ``python recipes/plots.py mode=curves|runs inputs=[...] [KEY=VALUE ...]``.

``--help`` lists every key with its type and rule (schema: ``vertinav/eval/config.py``, ``PlotsConfig``).

``mode=curves``: learning curves over seeds (``vertinav/eval/curves.py``)::

    python recipes/plots.py mode=curves inputs=[$(ls studies/data/tuning/*.csv studies/data/tuning/snapshots/*.csv | paste -sd,)] \\
        groups=[baseline_default,literal_default] logs=studies/data/tuning/logs out=docs/results/learning_curves.png

reads validation flights (``recipes/evaluate.py --config-name validation``) of runs' snapshots, named
``<group>_f<frames>_s<seed>`` (the final checkpoint ``<group>_s<seed>``), and draws each group's validation
score (mean absolute net progress) against frames and against training time, mean over seeds with a 95 %
seed-bootstrap band. ``logs``: a folder of ``<group>_s<seed>/frames_per_s.csv`` (each run's ``logs/scalars``)
for the time axis. Writes FILE.png and FILE.json (the figures).

``mode=runs``: the CSV logs of one or more training runs (``vertinav.eval.report.training_figure``)::

    python recipes/plots.py mode=runs inputs=[runs/d3qn_proposed,runs/d3qn_baseline] out=runs/curves.png

each run labelled by its reward and seed (read from ``RUN/hydra/config.yaml``; ``labels`` to name them
yourself). Panels: the training return with one axis per reward, the horizontal travel distance per
training episode (dotted: the first logged window, a random policy), and the greedy evaluation's travel
distance on the map the recipe evaluates on (named in the title).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

from vertinav.eval.config import ConfigError, check_command_line, expand_inputs, run_task, validate

RUNS_OUT = "docs/images/learning_curves.png"  # mode=runs without out: the README's picture


def curves(cfg: dict) -> None:
    from vertinav.eval.curves import learning_curves, plot_curves, seed_scores
    from vertinav.eval.seed_table import read_trials

    groups = [g for g in (cfg["groups"] or []) if g.strip()]
    if not groups or not cfg["out"]:
        raise ConfigError("mode=curves needs groups=[G,...] and out=FILE.png")
    try:
        scores = seed_scores(read_trials(cfg["inputs"]), groups, cfg["final_frames"])
        missing = [g for g in groups if g not in scores]
        if missing:
            raise ValueError(f"no flights of {', '.join(missing)} (methods named <group>[_f<frames>]_s<seed>)")
        logs = None
        if cfg["logs"]:
            logs = {p.name: p for p in Path(cfg["logs"]).iterdir() if (p / "frames_per_s.csv").exists()}
        drawn = learning_curves({g: scores[g] for g in groups}, logs)
    except (ValueError, OSError) as err:
        raise SystemExit(f"plots: {err}") from None
    out = Path(cfg["out"])
    out.parent.mkdir(parents=True, exist_ok=True)
    plot_curves(drawn, out, cfg["title"])
    out.with_suffix(".json").write_text(json.dumps({"curves": drawn, "trials_files": [str(p) for p in cfg["inputs"]]},
                                                   indent=1))
    for g, c in drawn.items():
        print(g + ": " + ", ".join(f"{f // 1000}k {m:.1f} m [{lo:.1f}, {hi:.1f}] ({t:.1f} min)"
                                   for f, m, (lo, hi), t in zip(c["frames"], c["mean"], c["ci95"], c["minutes"])))
    print(f"written: {out}, {out.with_suffix('.json')}")


def runs(cfg: dict) -> None:
    from vertinav.eval.report import training_figure

    folders, labels = cfg["inputs"], cfg["labels"]
    missing = [r for r in folders if not (Path(r) / "logs" / "scalars").is_dir()]
    if missing:
        raise ConfigError(f"no logs/scalars in {', '.join(missing)} (a run folder written by recipes/d3qn.py)")
    if labels and len(labels) != len(folders):
        raise ConfigError(f"labels: {len(labels)} labels for {len(folders)} runs")
    fig = training_figure(folders, labels)
    out = Path(cfg["out"] or RUNS_OUT)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


CONFIG_DIR = Path(__file__).resolve().parent / "config"  # absolute: the recipe also runs loaded as a file


@hydra.main(config_path=str(CONFIG_DIR), config_name="plots", version_base="1.3")
def hydra_main(cfg: DictConfig) -> None:
    def task(plain: dict) -> None:
        plain["inputs"] = expand_inputs(plain["inputs"])
        (curves if plain["mode"] == "curves" else runs)(plain)

    run_task("plots", task, cfg, validate)  # the library's errors and the file system's as one line


def main(argv=None) -> None:
    """``argv``: the overrides (default: ``sys.argv[1:]``); a bad key or value ends in one line."""
    if argv is not None:
        sys.argv = [sys.argv[0], *argv]
    check_command_line("plots", sys.argv[1:])  # unknown key ("did you mean"), wrong type: before Hydra
    hydra_main()


if __name__ == "__main__":
    main()
