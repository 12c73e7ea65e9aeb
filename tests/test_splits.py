"""Map roles (vertinav/eval/splits.py): validation maps are neither training nor test maps."""

import pytest
from omegaconf import OmegaConf

from vertinav.envs.maps import load_map
from vertinav.eval.splits import (GENERALISATION_MAPS, TEST_MAPS, TRAINING_MAPS, VALIDATION_MAPS,
                                  check_validation_maps)


def test_the_roles_are_disjoint_and_every_map_loads():
    roles = [set(TRAINING_MAPS), set(VALIDATION_MAPS), set(TEST_MAPS), set(GENERALISATION_MAPS)]
    assert sum(len(r) for r in roles) == len(set().union(*roles))
    layouts = {name: load_map(name) for name in VALIDATION_MAPS}
    assert len({repr((m.corridor, m.obstacles)) for m in layouts.values()}) == len(VALIDATION_MAPS)  # three worlds


@pytest.mark.parametrize("bad", ["map_b", "procedural:90002"])
def test_a_test_map_is_refused_as_validation(bad):
    with pytest.raises(ValueError, match="test maps of the Table I protocol"):
        check_validation_maps([VALIDATION_MAPS[0], bad])


def test_the_training_maze_is_refused_unless_allowed():
    with pytest.raises(ValueError, match="training maze"):
        check_validation_maps(["train", *VALIDATION_MAPS])
    assert check_validation_maps(["train"], allow_training=True) == ("train",)
    with pytest.raises(ValueError, match="no validation maps"):
        check_validation_maps([])


def test_the_training_recipe_evaluates_on_a_validation_map():
    cfg = OmegaConf.load("recipes/config/d3qn.yaml")
    assert cfg.logger.eval_map == VALIDATION_MAPS[0]


def test_an_evaluation_role_checks_every_map_it_flies():
    from vertinav.eval.splits import check_role

    assert check_role("test", ["map_a", "procedural:90001"]) == ("map_a", "procedural:90001")
    assert check_role("validation", VALIDATION_MAPS) == VALIDATION_MAPS
    with pytest.raises(ValueError, match=r"\['procedural:95001'\] are generalisation maps, test maps of the Table I"):
        check_role("validation", [*VALIDATION_MAPS, "procedural:95001"])
    with pytest.raises(ValueError, match=r"role must be one of test, validation, got 'valdiation'"):
        check_role("valdiation", VALIDATION_MAPS)


def test_a_sweep_with_a_misspelt_role_is_refused_before_anything_trains():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "recipes/sweep.py", "recipe=smoke", "evaluation.role=valdiation"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode != 0
    assert "evaluation.role=valdiation: role must be one of test, validation" in out.stderr


@pytest.mark.parametrize("bad", ["map_a", "procedural:95001", "procedural:700001", "train"])
def test_the_training_recipes_evaluation_map_is_refused_when_it_is_not_a_validation_map(bad):
    from vertinav.training.config import ConfigError, compose_recipe, validate

    cfg = compose_recipe("d3qn", [f"logger.eval_map={bad}"])
    with pytest.raises(ConfigError, match=rf"logger.eval_map='{bad}': must be a map name or path, not a test"):
        validate(cfg)
