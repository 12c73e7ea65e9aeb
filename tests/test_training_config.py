"""The training recipe's settings: the typed schema, range rules, typos, unknown recipes, --help, one-line errors."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from vertinav.training import config as training_config
from vertinav.training.config import (ConfigError, OptimConfig, TrainConfig, check_config_name, check_overrides,
                                      check_recipe_keys, flatten, schema_keys, training_differences, validate)

ROOT = Path(__file__).resolve().parent.parent
STUDIES = ROOT / "studies" / "config"
RECIPE_NAMES = ["d3qn", "baseline", "smoke", "no_shift", "stacked", "hard_update", "fast", "fast_depth_noise"]


def compose_recipe(name="smoke", overrides=()):
    return training_config.compose_recipe(name, overrides)


@pytest.mark.parametrize("name", RECIPE_NAMES)
def test_every_recipe_is_composed_on_the_schema_and_valid(name):
    cfg = compose_recipe(name)
    assert OmegaConf.get_type(cfg) is TrainConfig and OmegaConf.get_type(cfg.optim) is OptimConfig
    keys = flatten(OmegaConf.to_container(cfg))
    for key in schema_keys():
        assert any(k == key or k.startswith(key + ".") for k in keys), key
    validate(cfg)


def test_the_fast_recipe_is_the_trained_command():
    """recipes/config/fast.yaml is the command the fast learner's patch4 seeds trained with (docs/training.md, "The
    fast learner")."""
    trained = compose_recipe("d3qn", ["optim.updates_per_batch=8", "env.image.size=[12,16]", "network.hidden=64",
                                      "network.geometry=patch4", "network.channels=[16,16,16]",
                                      "loss.impl=direct", "collector.backend=ray", "collector.num_collectors=1",
                                      "collector.prefetch=true", "threads=1", "name=d3qn_fast"])
    fast = OmegaConf.to_container(compose_recipe("fast"))
    trained = OmegaConf.to_container(trained)
    # its seeds collected with one Ray collector a batch ahead; the recipe collects in a local process a batch
    # ahead, which gives the same weights for the same seed (tests/test_local_prefetch.py)
    assert (fast["collector"]["backend"], fast["collector"]["prefetch"]) == ("local", True)
    for cfg in (fast, trained):
        del cfg["collector"]["backend"], cfg["collector"]["num_collectors"]
    assert fast == trained


def test_the_default_recipe_is_the_candidate_its_ten_kept_seeds_trained():
    """recipes/config/d3qn.yaml is studies/config/fast_utd025.yaml but for its name: the ten kept seeds of
    studies/data/candidates/ are the default recipe's (docs/results/ablations.md, "The fast learner at 0.25")."""
    default = OmegaConf.to_container(training_config.compose_recipe("d3qn"), resolve=True)
    candidate = OmegaConf.to_container(training_config.compose_recipe("fast_utd025", extra_dir=STUDIES), resolve=True)
    assert candidate.pop("name") == "d3qn_fast_utd025" and default.pop("name") == "d3qn_proposed"
    assert candidate.pop("run_dir") == "runs/d3qn_fast_utd025" and default.pop("run_dir") == "runs/d3qn_proposed"
    assert default == candidate
    assert (default["network"]["geometry"], default["optim"]["updates_per_batch"], default["collector"]["prefetch"]) \
        == ("patch4", 4, True)


@pytest.mark.parametrize("name", ["combined", "combined_cam64", "baseline_cam64"])
def test_the_studies_recipes_compose_on_the_schema(name):
    """--config-dir studies/config: the studies' recipes extend d3qn / baseline and get the same checks."""
    cfg = training_config.compose_recipe(name, extra_dir=STUDIES)
    assert OmegaConf.get_type(cfg) is TrainConfig
    validate(cfg)


@pytest.mark.parametrize("override, message", [
    ("optim.lr=inf", "optim.lr=inf: must be > 0 and finite"),
    ("optim.lr=nan", "optim.lr=nan: must be > 0 and finite"),
    ("optim.lr=0", "optim.lr=0.0: must be > 0 and finite"),
    ("optim.batch_size=0", "optim.batch_size=0: must be >= 1"),
    ("optim.batch_size=-1", "optim.batch_size=-1: must be >= 1"),
    ("buffer.size=0", "buffer.size=0: must be >= optim.batch_size"),
    ("buffer.size=16", "buffer.size=16: must be >= optim.batch_size (32)"),
    ("env.frames=0", "env.frames=0: must be in [1, 64]"),
    ("loss.n_steps=0", "loss.n_steps=0: must be >= 1"),
    ("collector.eps_init=2", "collector.eps_init=2.0: must be in [0, 1]"),
    ("collector.eps_end=-1", "collector.eps_end=-1.0: must be in [0, 1]"),
    ("optim.max_grad_norm=-1", "optim.max_grad_norm=-1.0: must be > 0"),
    ("checkpoint.interval=0", "checkpoint.interval=0: must be >= 1"),
    ("checkpoint.interval_minutes=0", "checkpoint.interval_minutes=0.0: must be > 0"),
    ("logger.log_interval=0", "logger.log_interval=0: must be >= 1"),
    ("network.hidden=0", "network.hidden=0: must be >= 1"),
    ("network.channels=[8,16]", "network.channels=[8, 16]: must be three integers >= 1"),
    ("optim.updates_per_batch=-1", "optim.updates_per_batch=-1: must be >= 1"),
    ("collector.total_frames=0", "collector.total_frames=0: must be >= 1"),
    ("collector.total_frames=-5", "collector.total_frames=-5: must be >= 1"),
    ("collector.frames_per_batch=0", "collector.frames_per_batch=0: must be >= 1"),
    ("collector.frames_per_batch=15", "must be a multiple of the drones flown (env.num_envs x env.num_workers = 2)"),
    ("loss.tau=0", "loss.tau=0.0: must be in (0, 1]"),
    ("loss.gamma=1.5", "loss.gamma=1.5: must be in [0, 1]"),
    ("loss.target_update=sometimes", "loss.target_update='sometimes': must be 'soft' or 'hard'"),
    ("network.arch=stacked", "network.shift='forward': must be 'none' with network.arch='stacked'"),
    ("env.image.max_depth=0.05", "env.image.max_depth=0.05: must be > env.image.min_depth (0.1)"),
    ("seed=-1", "seed=-1: must be in [0, 2^31)"),
    ("name=../elsewhere", "name='../elsewhere': must be a non-empty name without '..'"),
    ("buffer.size=100000000000", "does not fit in this machine's"),
    ("+env.sim.flight_only=true", "env.sim.flight_only=True: evaluation's simulator (no Lidar read, every reward 0) "
                                  "cannot train"),
])
def test_a_value_out_of_range_names_the_key_and_the_rule(override, message):
    cfg = compose_recipe("smoke", [override])
    with pytest.raises(ConfigError) as err:
        validate(cfg)
    assert message in str(err.value)


def test_every_broken_rule_is_listed_one_per_line():
    cfg = compose_recipe("smoke", ["optim.lr=inf", "env.frames=0", "loss.n_steps=0"])
    with pytest.raises(ConfigError) as err:
        validate(cfg)
    assert str(err.value).splitlines() == ["env.frames=0: must be in [1, 64]", "loss.n_steps=0: must be >= 1",
                                           "optim.lr=inf: must be > 0 and finite"]


def test_the_schema_checks_types_when_hydra_composes():
    with pytest.raises(ConfigCompositionException):
        compose_recipe("smoke", ["optim.lr=abc"])
    with pytest.raises(ConfigCompositionException):
        compose_recipe("smoke", ["optim.batch_size=1.5"])


@pytest.mark.parametrize("override, suggestion", [
    ("optim.lrr=1e-3", "did you mean optim.lr?"),
    ("+optim.lrr=1e-3", "did you mean optim.lr?"),
    ("collectr.total_frames=5", "did you mean collector.total_frames?"),
    ("optim.batchsize=8", "did you mean optim.batch_size?"),
    ("loss.nsteps=1", "did you mean loss.n_steps?"),
])
def test_a_mistyped_key_gets_a_suggestion(override, suggestion):
    with pytest.raises(ConfigError) as err:
        check_overrides([override])
    assert suggestion in str(err.value) and "--help" in str(err.value)


def test_a_value_of_the_wrong_type_names_key_and_type():
    with pytest.raises(ConfigError, match=r"'optim.lr=abc': optim.lr must be a number, > 0 and finite"):
        check_overrides(["optim.lr=abc"])
    with pytest.raises(ConfigError, match=r"optim.batch_size must be an integer"):
        check_overrides(["optim.batch_size=many"])
    with pytest.raises(ConfigError, match=r"'optim=\{lrr: 1\}': Key 'lrr' not in 'OptimConfig'"):
        check_overrides(["optim={lrr: 1}"])
    check_overrides(["optim={lr: 1e-4}"])


def test_the_simulator_keys_and_hydra_keys_pass_to_their_owners():
    check_overrides(["+env.sim.camera.height=48", "env.sim.map=map_a", "hydra.run.dir=x", "optim.lr=1e-4",
                     "seed=1,2", "name=${seed}", "+env.sim.disturbance={force_std: 0.05, time_constant: 1.0}",
                     "env.depth_noise=null", "checkpoint.init_from=null"])


@pytest.mark.parametrize("override", ["env.depth_noise={}", "env.depth_noise={scale_error: 0.1}",
                                      "+env.depth_noise.scale_error=0.1", "env.depth_noise.scale_error=0.1"])
def test_a_mapping_for_a_null_default_on_the_command_line_is_refused(override):
    """OmegaConf does not merge a mapping into a null node ({} composes to null, silently: exact depth; any other
    mapping is a merge error), so env.depth_noise is refused on the command line, naming the way that works."""
    with pytest.raises(ConfigError, match=r"env\.depth_noise is a mapping whose default is null.*recipe file.*"
                                          r"env: \{depth_noise: \{KEY: VALUE\}\}"):
        check_overrides([override])


def test_a_recipe_file_sets_depth_noise(tmp_path):
    """The way that works: a recipe file whose defaults list the recipe sets the mapping as written."""
    (tmp_path / "noisy.yaml").write_text("defaults:\n  - smoke\n  - _self_\nenv:\n  depth_noise: {scale_error: 0.1}\n")
    cfg = training_config.compose_recipe("noisy", extra_dir=tmp_path)
    assert OmegaConf.to_container(cfg, resolve=True)["env"]["depth_noise"] == {"scale_error": 0.1}


def test_an_unknown_recipe_lists_the_recipes():
    with pytest.raises(ConfigError) as err:
        check_config_name("smok")
    text = str(err.value)
    assert "did you mean smoke?" in text
    for name in RECIPE_NAMES:
        assert f"{name} (" in text
    assert "evaluate" not in text  # the evaluation recipe's config is not a training recipe
    check_config_name("smoke")
    check_config_name("combined", [STUDIES])
    with pytest.raises(ConfigError, match="not a training recipe"):
        check_config_name("evaluate")


def test_only_resumable_keys_may_change_on_resume():
    saved = OmegaConf.to_container(compose_recipe("smoke"), resolve=True)
    allowed = OmegaConf.to_container(compose_recipe("smoke", [
        "collector.total_frames=999", "logger.log_interval=7", "logger.eval_interval=0", "threads=1",
        "checkpoint.interval=5", "checkpoint.interval_minutes=1", "checkpoint.save_buffer=true"]), resolve=True)
    assert training_differences(saved, allowed) == []
    changed = OmegaConf.to_container(compose_recipe("smoke", ["optim.lr=1e-4", "env.num_envs=4",
                                                              "+env.sim.camera.height=48"]), resolve=True)
    assert training_differences(saved, changed) == ["env.num_envs: 2 -> 4", "env.sim.camera.height: <unset> -> 48",
                                                    "optim.lr: 0.00025 -> 0.0001"]


def test_a_run_from_before_a_key_existed_resumes_at_its_default():
    """A saved config without keys the schema added later (with defaults of their own) still resumes,
    unless the new config sets one of them to something else."""
    now = OmegaConf.to_container(compose_recipe("smoke", ["learner=conv24"]), resolve=True)  # stride2: the default
    old = OmegaConf.to_container(compose_recipe("smoke", ["learner=conv24"]), resolve=True)
    del old["augment"], old["network"]["norm"], old["network"]["geometry"], old["optim"]["reset_interval"]
    del old["optim"]["reset_shrink"]
    for key in ("backend", "num_collectors", "sync"):
        del old["collector"][key]
    assert training_differences(old, now) == []
    normed = OmegaConf.to_container(compose_recipe("smoke", ["learner=conv24", "network.norm=layer"]), resolve=True)
    assert training_differences(old, normed) == ["network.norm: 'none' -> 'layer'"]
    del old["optim"]["lr"]  # a key with no default of its own stays a difference
    assert training_differences(old, now) == ["optim.lr: <unset> -> 0.00025"]


# ----------------------------------------------------------------------- env.env, renamed env.sim
@pytest.mark.parametrize("override, fix", [
    ("env.env.map=train", "env.sim.map=train"),
    ("+env.env.x=1", "+env.sim.x=1"),
    ("~env.env.reward_readings", "~env.sim.reward_readings"),
    ("env.env={map: train}", "env.sim={map: train}"),
])
def test_an_env_env_override_is_refused_naming_env_sim(override, fix):
    with pytest.raises(ConfigError) as err:
        check_overrides(["optim.lr=1e-4", override])
    assert str(err.value) == f"'{override}': env.env was renamed env.sim: write {fix}"


def test_a_recipe_yaml_with_env_env_is_refused_naming_env_sim(tmp_path):
    (tmp_path / "mine.yaml").write_text("defaults:\n  - d3qn\n  - _self_\nname: mine\nenv:\n  env:\n    map: map_a\n")
    (tmp_path / "child.yaml").write_text("defaults:\n  - mine\n  - _self_\nname: child\n")
    for name in ("mine", "child"):  # the yaml itself, or one its defaults lead through
        with pytest.raises(ConfigError) as err:
            check_recipe_keys(name, [str(tmp_path)])
        assert "mine.yaml: env.env was renamed env.sim: write `env: {sim: ...}` in place of `env: {env: ...}`" \
            in str(err.value)
    for name in (None, "d3qn", "smoke", "baseline"):  # the recipes say env.sim
        check_recipe_keys(name)
    for name in ("combined", "combined_cam64", "literal"):
        check_recipe_keys(name, [str(STUDIES)])


def test_validate_names_env_env_as_renamed():
    plain = OmegaConf.to_container(compose_recipe("smoke"), resolve=True)
    plain["env"]["env"] = plain["env"].pop("sim")
    with pytest.raises(ConfigError) as err:
        validate(plain)
    assert str(err.value) == "env.env was renamed env.sim: write env.sim"


def test_a_config_saved_with_env_env_compares_as_env_sim():
    now = OmegaConf.to_container(compose_recipe("smoke"), resolve=True)
    old = OmegaConf.to_container(compose_recipe("smoke"), resolve=True)
    old["env"]["env"] = old["env"].pop("sim")
    assert training_differences(old, now) == []
    assert "env" in old["env"]  # compared, not changed
    changed = OmegaConf.to_container(compose_recipe("smoke", ["env.sim.max_steps=9"]), resolve=True)
    assert training_differences(old, changed) == ["env.sim.max_steps: 500 -> 9"]


# --------------------------------------------------------------------------------- the command line
def _run_all(commands: dict[str, list[str]], env_extra=None) -> dict[str, subprocess.CompletedProcess]:
    """The recipe's command lines side by side (each pays the imports once)."""
    env = {**os.environ, **(env_extra or {})}
    env.pop("HYDRA_FULL_ERROR", None)
    procs = {}
    for key, args in commands.items():
        e = dict(env)
        if key.endswith("_full"):
            e["HYDRA_FULL_ERROR"] = "1"
        procs[key] = subprocess.Popen([sys.executable, str(ROOT / "recipes" / "d3qn.py"), *args], cwd=ROOT, env=e,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out = {}
    for key, p in procs.items():
        stdout, stderr = p.communicate(timeout=240)
        out[key] = subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr)
    return out


def _old_recipe(folder: Path) -> Path:
    """A user's recipe yaml that sets the simulator under env.env."""
    (folder / "old").mkdir()
    (folder / "old" / "old.yaml").write_text("defaults:\n  - smoke\n  - _self_\nenv:\n  env:\n    map: train\n")
    return folder / "old"


@pytest.fixture(scope="module")
def cli(tmp_path_factory):
    run = tmp_path_factory.mktemp("cli")
    return _run_all({
        "typo": ["--config-name", "smoke", f"run_dir={run}/a", "optim.lrr=1e-3"],
        "range": ["--config-name", "smoke", f"run_dir={run}/b", "optim.lr=inf"],
        "range_full": ["--config-name", "smoke", f"run_dir={run}/c", "optim.lr=inf"],
        "recipe": ["--config-name", "smok"],
        "old_key": ["--config-name", "smoke", f"run_dir={run}/d", "env.env.map=train"],
        "old_yaml": ["--config-dir", str(_old_recipe(run)), "--config-name", "old", f"run_dir={run}/e"],
        "help": ["--help", "--config-dir", "studies/config"],
    })


@pytest.mark.parametrize("case, line", [
    ("typo", "error: 'optim.lrr=1e-3': optim.lrr is not a setting of this recipe (did you mean optim.lr?)"),
    ("range", "error: optim.lr=inf: must be > 0 and finite"),
    ("recipe", "error: --config-name smok: not a training recipe (did you mean smoke?)"),
    ("old_key", "error: 'env.env.map=train': env.env was renamed env.sim: write env.sim.map=train"),
    ("old_yaml", "error: "),
])
def test_bad_input_on_the_command_line_is_one_line_without_traceback(cli, case, line):
    out = cli[case]
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip().splitlines()[0].startswith(line), out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr


def test_a_recipe_yaml_with_env_env_fails_before_training_naming_env_sim(cli):
    out = cli["old_yaml"]
    assert out.returncode == 2 and out.stdout == "", (out.stdout, out.stderr)
    assert out.stderr.strip().endswith("old.yaml: env.env was renamed env.sim: write `env: {sim: ...}` in place of "
                                       "`env: {env: ...}`"), out.stderr


def test_hydra_full_error_shows_the_traceback(cli):
    out = cli["range_full"]
    assert out.returncode != 0 and "Traceback" in out.stderr and "ConfigError" in out.stderr


def test_help_lists_the_recipes_and_documents_every_key(cli):
    out = cli["help"]
    assert out.returncode == 0, out.stderr
    for name in RECIPE_NAMES:
        assert f"  {name} " in out.stdout
    for key, (_, meta) in schema_keys().items():
        assert f"    {key} " in out.stdout and meta["doc"] in out.stdout, key
    assert "optim.lr                       Adam learning rate (a number, > 0 and finite)" in out.stdout
    assert "lr: 0.00025" in out.stdout  # the composed config with its values
    assert "  combined " in out.stdout  # --config-dir studies/config adds the studies' recipes
    # the learners, each with its file: `learner=NAME` is a choice of any recipe
    assert "Learners (learner=NAME" in out.stdout
    for name in training_config.learners():
        assert f"  {name} " in out.stdout and f"recipes/config/learner/{name}.yaml" in out.stdout
