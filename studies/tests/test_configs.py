"""studies/config: the named configs of the measured readings, against the command-line
overrides that trained the kept results (studies/journal.md), and the training command
that reads them (``recipes/d3qn.py --config-dir studies/config --config-name NAME``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

from vertinav.training.config import compose_recipe  # composes on the schema, as recipes/d3qn.py does

ROOT = Path(__file__).resolve().parents[2]
STUDIES_CONFIG, RECIPES_CONFIG = ROOT / "studies" / "config", ROOT / "recipes" / "config"

# the overrides that trained the kept results, in the present keys (studies/journal.md's preamble maps the old ones)
COMBINED = ["env.sim.reward_readings=[clearance_gating,cruise_altitude,{swept_path:{half_width:0.5}},"
            "{face_toward_cruise:{min_span_deg:36}}]", "env.sim.terminate_on_lidar=false"]
CAM64 = ["+env.sim.camera.height=48", "+env.sim.camera.width=64"]
# they flew the camera's own size: the recipes' default image was null (the camera's size) then, 24 x 32 now
NATIVE = ["env.image.size=null"]
# and they took 8 gradient steps per 16 frames (UTD 0.5), the recipes' 4 (UTD 0.25) came after
UTD05 = ["optim.updates_per_batch=8"]
# with the 24 x 32 learner's network, loss and collector, the recipes' before the fast learner became the default
CONV24 = ["learner=conv24"]
NAMED = [("combined", "d3qn", CONV24 + NATIVE + COMBINED + UTD05),
         ("combined_cam64", "d3qn", CONV24 + NATIVE + COMBINED + CAM64 + UTD05),
         ("baseline_cam64", "baseline", CONV24 + NATIVE + CAM64 + UTD05),
         # the protocol's readings 1 and 2 (studies/table1_v1/protocol.md); 3, the chosen, is d3qn.yaml's
         ("literal", "d3qn", [*CONV24, "env.sim.reward_readings=[]", "env.sim.terminate_on_lidar=true", *UTD05]),
         ("clearance_cruise", "d3qn", [*CONV24, "env.sim.reward_readings=[clearance_gating,cruise_altitude]",
                                       "env.sim.terminate_on_lidar=true", *UTD05])]


def compose_study(name: str):
    """A config of studies/config, its defaults (d3qn, baseline) found in recipes/config as with --config-dir."""
    return compose_recipe(name, extra_dir=STUDIES_CONFIG)


@pytest.mark.parametrize("config_name,base,overrides", NAMED)
def test_named_config_is_the_measured_overrides(config_name, base, overrides):
    named, by_hand = compose_study(config_name), compose_recipe(base, overrides)
    assert named.name != by_hand.name  # runs of the named config get their own folder
    named.name = by_hand.name
    assert named == by_hand


def test_the_training_command_reads_a_studies_config():
    """``--cfg job`` prints the composed config and trains nothing."""
    out = subprocess.run([sys.executable, str(ROOT / "recipes" / "d3qn.py"), "--config-dir", str(STUDIES_CONFIG),
                          "--config-name", "combined_cam64", "--cfg", "job"],
                         capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    printed = yaml.safe_load(out.stdout)
    assert printed == OmegaConf.to_container(compose_study("combined_cam64"))
    assert printed["name"] == "d3qn_combined_cam64" and printed["env"]["sim"]["camera"] == {"height": 48, "width": 64}


def test_the_studies_configs_do_not_shadow_a_recipe():
    """--config-dir puts studies/config before recipes/config: a same-named file would replace the recipe."""
    assert not {p.name for p in STUDIES_CONFIG.glob("*.yaml")} & {p.name for p in RECIPES_CONFIG.glob("*.yaml")}


@pytest.mark.parametrize("config_name,readings", [
    ("combined", {"clearance_gating": {"hull_half_height": 0.05}, "cruise_altitude": {"altitude": 1.2, "weight": 0.1},
                  "swept_path": {"half_width": 0.5}, "face_toward_cruise": {"band": 0.2, "min_span_deg": 36.0}}),
    ("baseline_cam64", None),
    ("literal", {}),
    ("clearance_cruise", {"clearance_gating": {"hull_half_height": 0.05},
                          "cruise_altitude": {"altitude": 1.2, "weight": 0.1}}),
])
def test_the_simulator_flies_the_named_readings(config_name, readings):
    """The readings the simulator builds from the named config, with every parameter's value."""
    from dataclasses import asdict

    from vertinav.envs.rewards import BaselineReward, make_reward

    env = OmegaConf.to_container(compose_study(config_name).env.sim)
    reward = make_reward(env["reward"], env["reward_params"], env["reward_readings"])
    if readings is None:
        assert isinstance(reward, BaselineReward)
    else:
        assert {r.name: asdict(r) for r in reward.readings} == readings


def test_the_recipe_trains_the_reading_the_validation_table_chose():
    """recipes/config/d3qn.yaml flies the reading docs/results/validation.json chose: the combined one, which the
    validation stage trained at 24 x 32 (studies/config/combined.yaml with env.image.size=[24,32]); with the conv24
    learner the recipe is that stage at the update-to-data ratio chosen since (0.25: 4 gradient steps per 16
    frames; the stage trained at 0.5)."""
    import json

    chosen = json.loads((ROOT / "docs" / "results" / "validation.json").read_text())["choice"]
    assert chosen == "combined"
    assert compose_recipe("d3qn", []).env.sim == compose_recipe("d3qn", ["learner=conv24"]).env.sim  # any learner
    recipe, stage = compose_recipe("d3qn", ["learner=conv24"]), compose_study("combined")
    assert (recipe.optim.updates_per_batch, stage.optim.updates_per_batch) == (4, 8)
    stage.env.image.size = [24, 32]
    stage.optim.updates_per_batch = 4
    stage.name = recipe.name
    assert recipe == stage and recipe.env.sim.terminate_on_lidar is False


@pytest.mark.parametrize("config_name, change", [
    ("fast_depth_noise", ["env.depth_noise={scale_error: 0.15}"]),
    ("fast_utd025", ["optim.updates_per_batch=4"])])
def test_a_fast_learner_study_is_the_fast_recipe_with_one_change(config_name, change):
    """recipes/config/fast_depth_noise.yaml and studies/config/fast_utd025.yaml: fast.yaml with one setting changed
    (and their own name and run folder)."""
    study = OmegaConf.to_container(compose_study(config_name), resolve=True)
    fast = OmegaConf.to_container(compose_recipe("fast"), resolve=True)
    base = OmegaConf.create(fast)
    for item in change:
        key, _, value = item.partition("=")
        OmegaConf.update(base, key, yaml.safe_load(value), merge=False)
    want = OmegaConf.to_container(base)
    want["name"] = f"d3qn_{config_name}"
    want["run_dir"] = f"runs/d3qn_{config_name}"  # the recipe's run_dir follows its name
    assert study == want
