"""Every bad input gets an error that names the problem."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
import torch

import vertinav.envs  # noqa: F401  (registers the Gymnasium env)
from vertinav.envs import DroneNavEnv, MapError, NavSimulator, load_map, make_env
from vertinav.envs.maps import parse_map

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def env():
    e = DroneNavEnv({"start_noise": {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}})
    e.set_seed(0)
    return e


@pytest.fixture(scope="module")
def sim():
    s = NavSimulator()
    s.seed(0)
    s.reset(0)
    return s


# ------------------------------------------------------------------ actions


@pytest.mark.parametrize("action, match", [
    (torch.zeros(11), r"shape \(10,\).*got shape \(11,\)"),
    (torch.zeros(2, 10), r"shape \(10,\).*got shape \(2, 10\)"),
    (torch.tensor(3), r"shape \(10,\).*got shape \(\)"),
    (torch.tensor([1, 1, 0, 0, 0, 0, 0, 0, 0, 0]), "exactly one entry"),
    (torch.zeros(10, dtype=torch.long), "exactly one entry"),
    (torch.tensor([0.5, 0, 0, 0, 0, 0, 0, 0, 0, 0]), "exactly one entry"),
    (torch.tensor([2, 0, 0, 0, 0, 0, 0, 0, 0, 0]), "exactly one entry"),
])
def test_env_invalid_action(env, action, match):
    with pytest.raises(ValueError, match=match):
        env.action_index(action)
    td = env.reset()
    td["action"] = action
    with pytest.raises(ValueError, match="invalid action"):
        env.step(td)


def test_env_valid_action_accepted(env):
    a = torch.zeros(10, dtype=torch.long)
    a[3] = 1
    assert env.action_index(a) == 3
    assert env.action_index(a.bool()) == 3


@pytest.mark.parametrize("action", [10, -1, 1.5, True, False, np.bool_(True), "0", None, 10**9])
def test_simulator_invalid_action(sim, action):
    sim.reset(0)
    with pytest.raises(ValueError, match=r"invalid action .*integer in \[0, 10\)"):
        sim.step(action)


def test_simulator_numpy_integer_action_ok(sim):
    sim.reset(0)
    obs = sim.step(np.int64(1))
    assert obs["action_index"] == 1


def test_simulator_step_before_reset():
    s = NavSimulator()
    with pytest.raises(RuntimeError, match="before reset"):
        s.step(0)


def test_gym_invalid_action():
    env = gymnasium.make("vertinav/DroneNav-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="invalid action 99"):
        env.step(99)
    with pytest.raises(ValueError, match="invalid action"):
        env.step(-1)
    env.close()


# ------------------------------------------------------------------ config keys


def test_unknown_env_config_key():
    with pytest.raises(KeyError, match="bogus"):
        DroneNavEnv({"bogus": 1})
    with pytest.raises(KeyError, match="bogus"):
        NavSimulator({"bogus": 1})


def test_unknown_nested_env_config_key():
    with pytest.raises(KeyError, match=r"env\.camera\.fov"):
        NavSimulator({"camera": {"fov": 90}})
    with pytest.raises(KeyError, match=r"env\.start_noise\.roll"):
        NavSimulator({"start_noise": {"roll": 1.0}})


def test_unknown_make_env_key():
    with pytest.raises(KeyError, match="num_worker"):
        make_env({"num_worker": 2})
    with pytest.raises(KeyError, match=r"make_env\.image\.colour"):
        make_env({"image": {"colour": True}})
    with pytest.raises(KeyError, match=r"env\.bogus"):
        make_env({"env": {"bogus": 1}})


def test_unknown_lidar_key():
    with pytest.raises(TypeError, match="l9_range"):
        NavSimulator({"lidar": {"l9_range": 1.0}})


@pytest.mark.parametrize("cfg, match", [
    ({"dynamics": "teleport"}, "dynamics.*teleport"),
    ({"velocity_source": "gps"}, "velocity_source.*gps"),
    ({"start_indices": [0, 10]}, r"start_indices \[10\] out of range"),
    ({"start_indices": [-1]}, r"start_indices \[-1\] out of range"),
    ({"controller_decimation": 3}, "controller_decimation"),
    ({"reward": "fancy"}, "unknown reward 'fancy'"),
    ({"reward_params": {"bogus_weight": 1.0}}, "bogus_weight"),
    ({"reward": "baseline", "reward_params": {"beta": 2.0}}, "beta"),
    ({"actions": []}, "at least one action"),
    ({"actions": [{"name": "diag", "vx": 0.8, "wz": 0.5}]}, r"actions\[0\] \(diag\).*one axis"),
    ({"actions": [{"name": "f", "vx": 0.8}, {"name": "up_fwd", "vx": 0.4, "vz": 0.2}]},
     r"actions\[1\] \(up_fwd\).*one axis"),
    ({"actions": [{"name": "f", "vy": 0.8}]}, r"actions\[0\].*vy"),
    ({"actions": ["forward"]}, r"actions\[0\].*mapping"),
    ({"camera": {"height": 0}}, "resolution"),
])
def test_bad_env_config_values(cfg, match):
    with pytest.raises(ValueError, match=match):
        NavSimulator(cfg)


# ------------------------------------------------------------------ maps


def test_unknown_map_name():
    with pytest.raises(MapError, match="nowhere") as err:
        load_map("nowhere")
    msg = str(err.value)
    for name in ("map_a", "map_b", "map_c", "train"):
        assert name in msg
    with pytest.raises(MapError, match="nowhere"):
        NavSimulator({"map": "nowhere"})


def test_missing_map_file(tmp_path):
    path = tmp_path / "absent.yaml"
    with pytest.raises(MapError, match="absent.yaml"):
        load_map(path)


GOOD = """\
name: tiny
height: 3.0
corridor:
  loop: [[0, 0], [20, 0], [20, 10], [0, 10]]
  width: 3.0
obstacles:
  - {type: pillar, s: 5.0, d: 0.5, radius: 0.25}
  - {type: bar, s: 12.0, z: 0.75}
starts:
  - {s: 1.0, z: 1.2}
"""


def _replace(old, new):
    assert old in GOOD
    return GOOD.replace(old, new)


BAD_MAPS = {
    "missing-corridor": ("""\
name: tiny
starts:
  - {s: 1.0}
""", "corridor"),
    "loop-too-short": (_replace("[[0, 0], [20, 0], [20, 10], [0, 10]]", "[[0, 0], [20, 0]]"), "corridor.loop"),
    "loop-not-list": (_replace("[[0, 0], [20, 0], [20, 10], [0, 10]]", "square"), "corridor.loop"),
    "loop-bad-point": (_replace("[20, 10]", "[20, 10, 3]"), "corridor.loop[2]"),
    "loop-nan-coordinate": (_replace("[20, 10]", "[20, .nan]"), "corridor.loop[2][1]"),
    "loop-repeated-point": (_replace("[20, 10], [0, 10]", "[20, 10], [20, 10], [0, 10]"), "corridor.loop"),
    "corridor-unknown-key": (_replace("  width: 3.0", "  width: 3.0\n  length: 5"), "corridor.length"),
    "negative-width": (_replace("width: 3.0", "width: -3.0"), "corridor.width"),
    "unknown-obstacle-type": (_replace("type: pillar", "type: tree"), "obstacles[0].type"),
    "bar-without-z": (_replace("{type: bar, s: 12.0, z: 0.75}", "{type: bar, s: 12.0}"), "obstacles[1].z"),
    "non-number-radius": (_replace("radius: 0.25", "radius: wide"), "obstacles[0].radius"),
    "negative-radius": (_replace("radius: 0.25", "radius: -0.25"), "obstacles[0].radius"),
    "bool-radius": (_replace("radius: 0.25", "radius: true"), "obstacles[0].radius"),
    "obstacle-unknown-field": (_replace("radius: 0.25", "radius: 0.25, colour: red"), "obstacles[0].colour"),
    "obstacle-no-placement": (_replace("{type: pillar, s: 5.0, d: 0.5, radius: 0.25}", "{type: pillar}"),
                              "obstacles[0]"),
    "obstacle-not-mapping": (_replace("{type: pillar, s: 5.0, d: 0.5, radius: 0.25}", "pillar"), "obstacles[0]"),
    "obstacle-bad-pos": (_replace("{type: pillar, s: 5.0, d: 0.5, radius: 0.25}", "{type: pillar, pos: [1]}"),
                         "obstacles[0].pos"),
    "start-above-ceiling": (_replace("{s: 1.0, z: 1.2}", "{s: 1.0, z: 3.5}"), "starts[0].z"),
    "start-at-ceiling": (_replace("{s: 1.0, z: 1.2}", "{s: 1.0, z: 3.0}"), "starts[0].z"),
    "start-below-floor": (_replace("{s: 1.0, z: 1.2}", "{s: 1.0, z: -1.0}"), "starts[0].z"),
    "start-no-placement": (_replace("{s: 1.0, z: 1.2}", "{z: 1.2}"), "starts[0]"),
    "start-unknown-field": (_replace("{s: 1.0, z: 1.2}", "{s: 1.0, z: 1.2, roll: 3}"), "starts[0].roll"),
    "no-starts": (_replace("starts:\n  - {s: 1.0, z: 1.2}\n", "starts: []\n"), "starts"),
    "unknown-top-level": (GOOD + "weather: rain\n", "weather"),
    "name-not-string": (_replace("name: tiny", "name: [tiny]"), "name"),
    "height-not-number": (_replace("height: 3.0", "height: tall"), "height"),
}


def test_good_map_file_loads(tmp_path):
    path = tmp_path / "good.yaml"
    path.write_text(GOOD)
    m = load_map(path)
    assert m.name == "tiny" and len(m.obstacles) == 2 and len(m.starts) == 1
    assert m.source == str(path)


@pytest.mark.parametrize("case", list(BAD_MAPS))
def test_malformed_map_file(tmp_path, case):
    text, field = BAD_MAPS[case]
    path = tmp_path / f"{case}.yaml"
    path.write_text(text)
    with pytest.raises(MapError) as err:
        load_map(path)
    msg = str(err.value)
    assert str(path) in msg, msg
    assert f"field '{field}'" in msg, msg
    # through the simulator config as well
    with pytest.raises(MapError, match=case):
        NavSimulator({"map": str(path)})


def test_invalid_yaml_syntax(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: broken\ncorridor: {loop: [[0, 0], [1, 0]\n  width: 3\n")
    with pytest.raises(MapError, match="not valid YAML") as err:
        load_map(path)
    assert str(path) in str(err.value)


def test_top_level_not_mapping(tmp_path):
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(MapError, match="mapping at the top level") as err:
        load_map(path)
    assert str(path) in str(err.value)


def test_bad_map_dict_names_dict_source():
    with pytest.raises(MapError, match=r"<dict>: field 'corridor'"):
        parse_map({"name": "x", "starts": [{"s": 0}]})


def test_bad_procedural_seed():
    # a non-integer seed is an error (ValueError at least; MapError is a ValueError)
    with pytest.raises(ValueError):
        load_map("procedural:abc")


@pytest.mark.parametrize("index", [10, -1])
def test_reset_bad_start_index(sim, index):
    with pytest.raises(ValueError, match="start"):
        sim.reset(index)
