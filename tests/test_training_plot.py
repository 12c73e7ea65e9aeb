"""recipes/plots.py mode=runs (vertinav.eval.report.training_figure): runs named by reward and seed, one reward scale per axis, the evaluation map named."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from script_loader import load_script

from vertinav.eval.report import training_figure

ROOT = Path(__file__).resolve().parent.parent


def _script():
    return load_script("recipes/plots.py")


PLOT = _script()


def fake_run(folder: Path, recipe: str, seed: int, scale: float):
    """A run folder as recipes/d3qn.py leaves it: hydra/config.yaml and CSV scalars."""
    with initialize_config_dir(str(ROOT / "recipes" / "config"), version_base="1.3"):
        cfg = compose(recipe, overrides=[f"seed={seed}"])
    (folder / "hydra").mkdir(parents=True)
    (folder / "hydra" / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
    scalars = folder / "logs" / "scalars"
    scalars.mkdir(parents=True)
    steps = np.arange(2000, 30001, 2000)
    for name, values in {"episode_return": scale * np.linspace(-1, 1, len(steps)),
                         "episode_travel_distance": np.linspace(5, 40, len(steps))}.items():
        (scalars / f"{name}.csv").write_text("".join(f"{s},{v}\n" for s, v in zip(steps, values)))
    (scalars / "eval_travel_distance.csv").write_text("20000,12.5\n")
    return folder


def test_two_rewards_get_two_return_axes_and_readable_labels(tmp_path):
    runs = [fake_run(tmp_path / "mu01_proposed_s0", "d3qn", 0, 300.0),
            fake_run(tmp_path / "bars2_baseline_s0", "baseline", 3, 30.0)]
    fig = training_figure(runs)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles[0] == "training return, proposed reward (Eqs. 7-9)"
    assert titles[1] == "training return, baseline reward (Eq. 10)"
    assert "map train" in titles[2]
    assert titles[3].startswith("greedy travel distance on procedural:80001") and "2 trials of up to 500 steps" in titles[3]
    ret_proposed, ret_baseline = fig.axes[0].get_lines(), fig.axes[1].get_lines()
    assert [ln.get_label() for ln in ret_proposed] == ["proposed reward, seed 0"]
    assert [ln.get_label() for ln in ret_baseline] == ["baseline reward, seed 3"]
    assert np.abs(ret_baseline[0].get_ydata()).max() <= 30.0  # its own scale, not the proposed reward's
    legend = [t.get_text() for t in fig.axes[3].get_legend().get_texts()]
    assert legend == ["proposed reward, seed 0", "baseline reward, seed 3"]  # no folder names
    assert all(ax.get_xlabel() == "training frames" for ax in fig.axes)


def test_the_command_writes_the_picture_and_names_bad_folders(tmp_path, capsys):
    run = fake_run(tmp_path / "a", "smoke", 0, 10.0)
    PLOT.main(["mode=runs", f"inputs=[{run}]", "labels=['my run']", f"out={tmp_path / 'curves.png'}"])
    assert (tmp_path / "curves.png").stat().st_size > 10_000
    with pytest.raises(SystemExit):
        PLOT.main(["mode=runs", f"inputs=[{tmp_path / 'nope'}]"])
    assert "no logs/scalars in" in capsys.readouterr().err


def test_a_run_whose_config_says_env_env_is_read_as_env_sim(tmp_path):
    """A run folder's hydra/config.yaml that names the simulator env.env is read through migrate_config."""
    from vertinav.eval.report import run_info

    run = fake_run(tmp_path / "old_baseline_s2", "baseline", 2, 1.0)
    path = run / "hydra" / "config.yaml"
    path.write_text(path.read_text().replace("\n  sim:\n", "\n  env:\n"))
    assert "\n  env:\n    map: train\n" in path.read_text()
    info = run_info(run)
    assert (info["reward"], info["map"], info["seed"]) == ("baseline", "train", 2)
