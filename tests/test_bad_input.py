"""Every bad input gets an error of the library's own types that names the key or file and the rule.

Maps: ``MapError``; env and pipeline configs: ``ConfigError``; policy files: ``CheckpointError``
(tests/test_policy_file.py); all three are ``ValueError`` subclasses. Never a ``KeyError``,
``TypeError`` or ``ZeroDivisionError`` from deep inside, never a hang or a huge allocation.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch

import vertinav.envs  # noqa: F401  (registers the Gymnasium env)
from vertinav.envs import ConfigError, DroneNavEnv, MapError, NavSimulator, load_map, make_env
from vertinav.envs.config import env_config
from vertinav.envs.factory import make_transforms
from vertinav.envs.maps import MAX_FILE_BYTES, MIN_PASSAGE, parse_map
from vertinav.envs.procedural import generate_map
from vertinav.envs.transforms import DepthNoise, DepthToImage
from script_loader import load_script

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


def test_error_types_are_value_errors():
    assert issubclass(MapError, ValueError) and issubclass(ConfigError, ValueError)


def test_unknown_env_config_key():
    for make in (DroneNavEnv, NavSimulator):
        with pytest.raises(ConfigError, match="bogus"):
            make({"bogus": 1})
    with pytest.raises(KeyError, match="bogus"):  # an unknown key is also a KeyError, as a dict lookup's
        env_config({"bogus": 1})


def test_unknown_nested_env_config_key():
    with pytest.raises(ConfigError, match=r"env\.camera\.fov"):
        NavSimulator({"camera": {"fov": 90}})
    with pytest.raises(ConfigError, match=r"env\.start_noise\.roll"):
        NavSimulator({"start_noise": {"roll": 1.0}})


def test_unknown_make_env_key():
    with pytest.raises(ConfigError, match="num_worker"):
        make_env({"num_worker": 2})
    with pytest.raises(ConfigError, match=r"make_env\.image\.colour"):
        make_env({"image": {"colour": True}})
    with pytest.raises(ConfigError, match=r"env\.bogus"):
        make_env({"sim": {"bogus": 1}})


def test_unknown_lidar_key():
    with pytest.raises(ConfigError, match="l9_range"):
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
    ({"reward_params": {"beta": "big"}}, "beta"),
    ({"reward_readings": ["no_such_reading"]}, "no_such_reading"),
    ({"actions": []}, "at least one action"),
    ({"actions": [{"name": "diag", "vx": 0.8, "wz": 0.5}]}, r"actions\[0\] \(diag\).*one axis"),
    ({"actions": [{"name": "f", "vx": 0.8}, {"name": "up_fwd", "vx": 0.4, "vz": 0.2}]},
     r"actions\[1\] \(up_fwd\).*one axis"),
    ({"actions": [{"name": "f", "vy": 0.8}]}, r"actions\[0\].*vy"),
    ({"actions": ["forward"]}, r"actions\[0\].*mapping"),
    ({"actions": "forward"}, r"env\.actions must be a list"),
    ({"actions": [{"name": "f", "vx": "fast"}]}, r"actions\[0\]\.vx must be a finite number"),
    ({"actions": [{"name": "f", "vx": float("nan")}]}, r"actions\[0\]\.vx"),
    ({"actions": [{"name": "f", "vx": 1e9}]}, r"actions\[0\]\.vx must be in \[-10, 10\]"),
    ({"actions": [{"name": "f", "vx": 0.8}] * 65}, "at most 64 actions"),
    ({"camera": {"height": 0}}, r"env\.camera\.height must be in \[1, 1024\]"),
    ({"camera": {"width": -48}}, r"env\.camera\.width"),
    ({"camera": {"height": 36.5}}, r"env\.camera\.height must be an integer"),
    ({"camera": {"height": "36"}}, r"env\.camera\.height must be an integer"),
    ({"camera": {"hfov_deg": 180}}, r"env\.camera\.hfov_deg must be in \(0, 180\)"),
    ({"camera": {"vfov_deg": 0}}, r"env\.camera\.vfov_deg"),
    ({"camera": {"max_range": 0}}, r"env\.camera\.max_range must be in \(0"),
    ({"camera": {"max_range": float("inf")}}, r"env\.camera\.max_range must be a finite number"),
    ({"camera": None}, r"env\.camera must be a mapping"),
    ({"control_hz": 0}, r"env\.control_hz must be in \(0"),
    ({"control_hz": -5}, r"env\.control_hz"),
    ({"control_hz": float("nan")}, r"env\.control_hz must be a finite number"),
    ({"control_hz": "fast"}, r"env\.control_hz must be a finite number"),
    ({"control_hz": True}, r"env\.control_hz must be a finite number"),
    ({"control_hz": 1e-9}, "physics steps per control period"),
    ({"physics_dt": 0}, r"env\.physics_dt must be in \(0"),
    ({"physics_dt": -0.005}, r"env\.physics_dt"),
    ({"controller_decimation": 0}, r"env\.controller_decimation must be in \[1"),
    ({"max_steps": 0}, r"env\.max_steps must be in \[1"),
    ({"max_steps": -1}, r"env\.max_steps"),
    ({"max_steps": 2.5}, r"env\.max_steps must be an integer"),
    ({"start_noise": {"xy": -0.1}}, r"env\.start_noise\.xy must be in \[0"),
    ({"start_noise": {"yaw_deg": float("inf")}}, r"env\.start_noise\.yaw_deg"),
    ({"lidar": {"l1_range": 0}}, r"env\.lidar\.l1_range must be in \(0"),
    ({"lidar": {"l45_ring": 0}}, r"env\.lidar\.l45_ring must be in \[1"),
    ({"lidar": {"l45_half_angle_deg": 90}}, r"env\.lidar\.l45_half_angle_deg"),
    ({"lidar": {"l1_azimuth_deg": []}}, r"env\.lidar\.l1_azimuth_deg must be a list of 1 to 64"),
    ({"lidar": {"l1_azimuth_deg": ["left"]}}, r"env\.lidar\.l1_azimuth_deg\[0\]"),
    ({"lidar": {"l23_elevation_deg": [100]}}, r"env\.lidar\.l23_elevation_deg\[0\] must be in \[-90, 90\]"),
    ({"lidar": 5}, r"env\.lidar must be a mapping"),
    ({"map": 5}, r"env\.map must be a map name"),
    ({"map": []}, r"env\.map: an empty list"),
    ({"terminate_on_lidar": "yes"}, r"env\.terminate_on_lidar must be true or false"),
    ({"start_indices": "0"}, r"env\.start_indices must be null or a non-empty list"),
    ({"start_indices": [True]}, r"env\.start_indices\[0\] must be an integer"),
    ({"reward": 3}, r"env\.reward must be a reward name"),
    ({"reward_params": 3}, r"env\.reward_params must be a mapping"),
    ({"reward_readings": 5}, r"env\.reward_readings must be null"),
    ({"disturbance": {"force_std": -1.0, "time_constant": 1.0}}, "force_std"),
    ({"disturbance": {"force_std": 0.1}}, "time_constant"),
    ({"dynamics": "kinematic", "disturbance": {"force_std": 0.1, "time_constant": 1.0}}, "needs dynamics"),
])
def test_bad_env_config_values(cfg, match):
    with pytest.raises(ConfigError, match=match):
        NavSimulator(cfg)


def test_env_config_is_checked_before_the_world_is_built():
    """A 100000 x 100000 camera (about 1e10 rays, 240 GB of ray buffers) fails at once, allocating nothing."""
    import time
    import tracemalloc

    tracemalloc.start()
    t0 = time.perf_counter()
    for make in (NavSimulator, DroneNavEnv):
        with pytest.raises(ConfigError, match=r"env\.camera\.height must be in \[1, 1024\]"):
            make({"camera": {"height": 100000, "width": 100000}})
    with pytest.raises(ConfigError, match=r"env\.camera\.width"):
        make_env({"sim": {"camera": {"width": 100000}}})
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert time.perf_counter() - t0 < 5.0
    assert peak < 50e6, peak
    # a bad value in the simulator config fails before the map is read: no MapError for the bad map
    with pytest.raises(ConfigError, match="control_hz"):
        NavSimulator({"control_hz": 0, "map": "nowhere"})


def test_integral_floats_are_accepted_as_integers():
    cfg = env_config({"camera": {"height": 12.0, "width": 16.0}, "max_steps": 10.0})
    assert cfg["camera"]["height"] == 12 and isinstance(cfg["camera"]["height"], int)
    assert cfg["max_steps"] == 10 and isinstance(cfg["max_steps"], int)


@pytest.mark.parametrize("cfg, match", [
    ({"frames": 0}, r"make_env\.frames must be in \[1, 64\]"),
    ({"frames": -1}, r"make_env\.frames"),
    ({"frames": "6"}, r"make_env\.frames must be an integer"),
    ({"frames": 1.5}, r"make_env\.frames must be an integer"),
    ({"image": {"min_depth": -1.0}}, r"make_env\.image\.min_depth must be in \[0"),
    ({"image": {"max_depth": float("nan")}}, r"make_env\.image\.max_depth must be a finite number"),
    ({"image": {"min_depth": 5.0, "max_depth": 2.0}}, "min_depth < max_depth"),
    ({"image": {"mode": "log"}}, r"make_env\.image\.mode must be one of"),
    ({"image": {"size": [0, 8]}}, r"make_env\.image\.size\[0\] must be in \[1, 1024\]"),
    ({"image": {"size": [100000, 100000]}}, r"make_env\.image\.size\[0\]"),
    ({"image": {"size": 36}}, r"make_env\.image\.size must be null or \[height, width\]"),
    ({"image": None}, r"make_env\.image must be a mapping"),
    ({"num_envs": 0}, r"make_env\.num_envs must be in \[1"),
    ({"num_workers": 0}, r"make_env\.num_workers must be in \[1"),
    ({"num_workers": -2}, r"make_env\.num_workers"),
    ({"parallel": "no"}, r"make_env\.parallel must be true or false"),
    ({"depth_noise": {"edge_blur": 4}}, r"make_env\.depth_noise\.edge_blur must be 0 \(off\) or odd"),
    ({"depth_noise": {"hole_prob": 2.0}}, r"make_env\.depth_noise\.hole_prob must be in \[0, 1\]"),
    ({"depth_noise": {"bogus": 1}}, r"make_env\.depth_noise\.bogus"),
    ({"depth_noise": 0.1}, r"make_env\.depth_noise must be a mapping"),
    ({"sim": {"max_steps": 0}}, r"env\.max_steps"),
    ({"sim": {"control_hz": 0}}, r"env\.control_hz"),
])
def test_bad_pipeline_values(cfg, match):
    with pytest.raises(ConfigError, match=match):
        make_env(cfg)


def test_make_transforms_checks_its_config():
    with pytest.raises(ConfigError, match=r"make_env\.frames"):
        make_transforms({"frames": 0})
    with pytest.raises(ConfigError, match=r"make_env\.image\.size"):
        make_transforms({"image": {"size": [1, 2, 3]}})


@pytest.mark.parametrize("kwargs, match", [
    ({"mode": 3}, "mode"), ({"min_depth": "near"}, "min_depth"), ({"max_depth": float("inf")}, "max_depth"),
    ({"min_depth": 2.0, "max_depth": 2.0}, "min_depth < max_depth"), ({"size": (0, 4)}, r"size\[0\]"),
    ({"size": (4,)}, "size must be None"),
])
def test_depth_to_image_arguments(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        DepthToImage(**kwargs)


@pytest.mark.parametrize("kwargs, match", [
    ({"edge_blur": 4}, "odd"), ({"edge_blur": -1}, "edge_blur"), ({"scale_error": 1.5}, "scale_error"),
    ({"noise_std": float("nan")}, "noise_std"), ({"hole_prob": -0.1}, "hole_prob"), ({"seed": "x"}, "seed"),
])
def test_depth_noise_arguments(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        DepthNoise(**kwargs)


# ------------------------------------------------------------------ maps


def test_unknown_map_name():
    with pytest.raises(MapError, match="nowhere") as err:
        load_map("nowhere")
    msg = str(err.value)
    for name in ("map_a", "map_b", "map_c", "train"):
        assert name in msg
    with pytest.raises(MapError, match="nowhere"):
        NavSimulator({"map": "nowhere"})


@pytest.mark.parametrize("name", ["../maps/train", "../../vertinav/maps/train", "train/../map_a", "/etc/passwd",
                                  "..", ".", "", "map_a.v2", "train\x00", "~/train", "C:\\maps\\train"])
def test_map_names_stay_inside_the_maps_folder(name):
    """A name is letters, digits, _ and - (a file of vertinav/maps); anything else must be a .yaml path."""
    with pytest.raises(MapError, match="unknown map"):
        load_map(name)


def test_map_path_must_end_in_yaml(tmp_path):
    path = tmp_path / "map.txt"
    path.write_text("name: x\n")
    for given in (path, str(path)):
        with pytest.raises(MapError, match=r"\.yaml"):
            load_map(given)


@pytest.mark.parametrize("value", [5, 1.5, None, b"train", ["train"]])
def test_map_of_the_wrong_type(value):
    with pytest.raises(MapError, match="a map is a name"):
        load_map(value)


def test_missing_map_file(tmp_path):
    path = tmp_path / "absent.yaml"
    with pytest.raises(MapError, match="absent.yaml.*does not exist"):
        load_map(path)


def test_directory_named_yaml(tmp_path):
    (tmp_path / "x.yaml").mkdir()
    with pytest.raises(MapError, match="x.yaml is a directory"):
        load_map(tmp_path / "x.yaml")


def test_non_utf8_map_file(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes("name: caf\u00e9\n".encode("latin-1") + b"\xff\xfe")
    with pytest.raises(MapError, match=r"latin1.yaml is not UTF-8 text \(byte 0xe9 at offset 9\)"):
        load_map(path)


def test_oversized_map_file(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text("# " + "x" * MAX_FILE_BYTES + "\n")
    with pytest.raises(MapError, match="at most 1048576"):
        load_map(path)


def test_yaml_alias_bomb_fails_fast(tmp_path):
    """A billion-laughs map (9 levels of 9 aliases: 9**9 strings from under 1 kB) in ``height``:
    refused at the first anchor, in milliseconds, nothing expanded."""
    import time

    levels = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for prev, name in zip("abcdefgh", "bcdefghi"):
        levels.append(f"{name}: &{name} [" + ",".join([f"*{prev}"] * 9) + "]")
    bomb = "name: bomb\nheight: {" + ", ".join(levels) + "}\n" + GOOD.split("\n", 2)[2]
    path = tmp_path / "bomb.yaml"
    path.write_text(bomb)
    assert len(bomb.encode()) < 1000
    t0 = time.perf_counter()
    with pytest.raises(MapError, match=r"anchors \(&a\) are not allowed in a map file") as err:
        load_map(path)
    assert time.perf_counter() - t0 < 1.0
    assert len(str(err.value)) < 300


@pytest.mark.parametrize("text, match", [
    ("name: a\nname: b\n", r"duplicate key 'name' \(first at line 1\) \(line 2"),
    ("name: a\ncorridor: {loop: [[0, 0], [20, 0], [20, 10]], width: 3, width: 4}\nstarts: [{s: 1}]\n",
     "duplicate key 'width'"),
    ("name: a\nheight: &h 3.0\n", r"anchors \(&h\) are not allowed"),
    ("name: a\nc: &c {x: 1}\nd: *c\n", "not allowed"),
    ("name: a\ncorridor: {<<: {width: 3}, loop: []}\n", r"merge keys \(<<\) are not allowed"),
    ("name: !!python/object/apply:os.system ['touch /tmp/vertinav_pwned']\n", "not valid YAML"),
    ("name: a\nheight: " + "1" * 5000 + "\n", "not valid YAML"),
    ("[" * 20000 + "]" * 20000 + "\n", "not valid YAML"),
    ("name: broken\ncorridor: {loop: [[0, 0], [1, 0]\n  width: 3\n", "not valid YAML"),
])
def test_yaml_the_map_loader_refuses(tmp_path, text, match):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(MapError, match=match) as err:
        load_map(path)
    assert str(path) in str(err.value)
    assert len(str(err.value)) < 700  # a short prefix of the bad value, never the whole of it
    assert not Path("/tmp/vertinav_pwned").exists()


GOOD = """\
name: tiny
height: 3.0
corridor:
  loop: [[0, 0], [20, 0], [20, 10], [0, 10]]
  width: 3.0
obstacles:
  - {type: pillar, s: 5.0, d: 0.5, radius: 0.25}
  - {type: bar, s: 12.0, z: 0.675, thickness: 1.35}
starts:
  - {s: 1.0, z: 1.2}
"""


def _replace(old, new):
    assert old in GOOD
    return GOOD.replace(old, new)


PILLAR = "{type: pillar, s: 5.0, d: 0.5, radius: 0.25}"
BAR = "{type: bar, s: 12.0, z: 0.675, thickness: 1.35}"
START = "{s: 1.0, z: 1.2}"
LOOP = "[[0, 0], [20, 0], [20, 10], [0, 10]]"

BAD_MAPS = {
    # fields: presence, types, finiteness, ranges
    "missing-corridor": ("name: tiny\nstarts:\n  - {s: 1.0}\n", "corridor"),
    "loop-too-short": (_replace(LOOP, "[[0, 0], [20, 0]]"), "corridor.loop"),
    "loop-not-list": (_replace(LOOP, "square"), "corridor.loop"),
    "loop-bad-point": (_replace("[20, 10]", "[20, 10, 3]"), "corridor.loop[2]"),
    "loop-string-point": (_replace("[20, 10]", "[a, b]"), "corridor.loop[2][0]"),
    "loop-nan-coordinate": (_replace("[20, 10]", "[20, .nan]"), "corridor.loop[2][1]"),
    "loop-huge-coordinate": (_replace("[20, 10]", "[1.0e+12, 10]"), "corridor.loop[2][0]"),
    "loop-repeated-point": (_replace("[20, 10], [0, 10]", "[20, 10], [20, 10], [0, 10]"), "corridor.loop"),
    "loop-too-many-points": (_replace(LOOP, str([[i, (i % 2) * 0.001] for i in range(300)])), "corridor.loop"),
    "corridor-unknown-key": (_replace("  width: 3.0", "  width: 3.0\n  length: 5"), "corridor.length"),
    "corridor-not-mapping": (_replace("corridor:\n  loop: " + LOOP + "\n  width: 3.0", "corridor: 5"), "corridor"),
    "negative-width": (_replace("width: 3.0", "width: -3.0"), "corridor.width"),
    "huge-width": (_replace("width: 3.0", "width: 1.0e+9"), "corridor.width"),
    "height-not-number": (_replace("height: 3.0", "height: tall"), "height"),
    "height-inf": (_replace("height: 3.0", "height: .inf"), "height"),
    "unknown-obstacle-type": (_replace("type: pillar", "type: tree"), "obstacles[0].type"),
    "obstacle-type-list": (_replace("type: pillar", "type: [pillar]"), "obstacles[0].type"),
    "obstacles-not-list": (_replace("obstacles:\n  - " + PILLAR + "\n  - " + BAR, "obstacles: 5"), "obstacles"),
    "obstacles-mapping": (_replace("obstacles:\n  - " + PILLAR + "\n  - " + BAR, "obstacles: {a: 1}"), "obstacles"),
    "too-many-obstacles": (_replace("  - " + PILLAR, "\n".join(["  - " + PILLAR] * 1001)), "obstacles"),
    "bar-without-z": (_replace(BAR, "{type: bar, s: 12.0}"), "obstacles[1].z"),
    "non-number-radius": (_replace("radius: 0.25", "radius: wide"), "obstacles[0].radius"),
    "negative-radius": (_replace("radius: 0.25", "radius: -0.25"), "obstacles[0].radius"),
    "bool-radius": (_replace("radius: 0.25", "radius: true"), "obstacles[0].radius"),
    "huge-radius": (_replace("radius: 0.25", "radius: 1.0e+300"), "obstacles[0].radius"),
    "obstacle-unknown-field": (_replace("radius: 0.25", "radius: 0.25, colour: red"), "obstacles[0].colour"),
    "obstacle-no-placement": (_replace(PILLAR, "{type: pillar}"), "obstacles[0]"),
    "obstacle-not-mapping": (_replace(PILLAR, "pillar"), "obstacles[0]"),
    "obstacle-bad-pos": (_replace(PILLAR, "{type: pillar, pos: [1]}"), "obstacles[0].pos"),
    "obstacle-pos-and-s": (_replace(PILLAR, "{type: pillar, pos: [5, 0], s: 5}"), "obstacles[0]"),
    "obstacle-integer-key": (_replace(PILLAR, "{type: pillar, s: 5, 3: 4}"), "obstacles[0]"),
    "start-above-ceiling": (_replace(START, "{s: 1.0, z: 3.5}"), "starts[0].z"),
    "start-at-ceiling": (_replace(START, "{s: 1.0, z: 3.0}"), "starts[0].z"),
    "start-below-floor": (_replace(START, "{s: 1.0, z: -1.0}"), "starts[0].z"),
    "start-no-placement": (_replace(START, "{z: 1.2}"), "starts[0]"),
    "start-unknown-field": (_replace(START, "{s: 1.0, z: 1.2, roll: 3}"), "starts[0].roll"),
    "start-nan-yaw": (_replace(START, "{s: 1.0, z: 1.2, yaw: .nan}"), "starts[0].yaw"),
    "no-starts": (_replace("starts:\n  - " + START + "\n", "starts: []\n"), "starts"),
    "starts-mapping": (_replace("starts:\n  - " + START + "\n", "starts: {s: 1}\n"), "starts"),
    "unknown-top-level": (GOOD + "weather: rain\n", "weather"),
    "name-not-string": (_replace("name: tiny", "name: [tiny]"), "name"),
    "name-empty": (_replace("name: tiny", "name: ''"), "name"),
    "name-too-long": (_replace("name: tiny", "name: " + "n" * 101), "name"),
    # geometry: the corridor
    "loop-turns-back": (_replace(LOOP, "[[0, 0], [20, 0], [10, 0], [10, 10]]"), "corridor.loop"),
    "loop-figure-eight": (_replace(LOOP, "[[0, 0], [20, 10], [20, 0], [0, 10]]"), "corridor.loop"),
    "loop-arms-too-close": (_replace(LOOP, "[[0, 0], [30, 0], [30, 16], [16, 16], [16, 6], [13, 6], [13, 16], "
                                           "[0, 16]]"), "corridor.loop"),
    "loop-short-segment": (_replace(LOOP, "[[0, 0], [20, 0], [20, 2], [0, 2]]"), "corridor.loop"),
    # geometry: obstacles and starts
    "obstacle-outside": (_replace(PILLAR, "{type: pillar, s: 5.0, d: 5.0}"), "obstacles[0]"),
    "obstacle-far-away": (_replace(PILLAR, "{type: pillar, pos: [100, 100]}"), "obstacles[0]"),
    "obstacle-in-wall": (_replace(PILLAR, "{type: pillar, s: 5.0, d: 1.4, radius: 0.25}"), "obstacles[0]"),
    "panel-through-wall": (_replace(PILLAR, "{type: panel, s: 5.0, d: 1.0, length: 1.4, yaw: 90}"),
                           "obstacles[0]"),
    "obstacles-overlap": (_replace(PILLAR, PILLAR + "\n  - {type: column, s: 5.2, d: 0.5}"), "obstacles[1]"),
    "pillar-through-bar": (_replace(PILLAR, "{type: pillar, s: 12.0, d: 0.5}"), "obstacles[1]"),
    "human-too-tall": (_replace(PILLAR, "{type: human, s: 5.0, height: 3.5}"), "obstacles[0].height"),
    "obstacle-on-start": (_replace(PILLAR, "{type: pillar, s: 1.2, d: 0.1}"), "starts[0]"),
    "start-inside-bar": (_replace(START, START + "\n  - {s: 12.0, z: 0.6}"), "starts[1]"),
    "start-outside": (_replace(START, "{s: 1.0, d: -4.0, z: 1.2}"), "starts[0]"),
    "start-at-wall": (_replace(START, "{s: 8.0, d: 1.4, z: 1.2}"), "starts[0]"),
    "start-far-away": (_replace(START, "{pos: [50, 50], z: 1.2}"), "starts[0]"),
    # geometry: every bar leaves a passage of at least MIN_PASSAGE over or under it
    "bar-closes-corridor": (_replace(BAR, "{type: bar, s: 12.0, z: 1.5, thickness: 3.0}"), "obstacles[1].thickness"),
    "bar-5cm-gaps": (_replace(BAR, "{type: bar, s: 12.0, z: 1.5, thickness: 2.9}"), "obstacles[1]"),
    "bar-narrow-passage": (_replace(BAR, "{type: bar, s: 12.0, z: 1.1, thickness: 2.2}"), "obstacles[1]"),
    "bar-fills-the-room": (_replace(BAR, "{type: bar, s: 12.0, z: 1.5, thickness: 2.95}"), "obstacles[1]"),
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
    assert len(msg) < len(str(path)) + 500, msg  # quotes at most a short prefix of the bad value
    # through the simulator config as well
    with pytest.raises(MapError, match=case):
        NavSimulator({"map": str(path)})


@pytest.mark.parametrize("obstacles, starts", [
    (["{type: bar, s: 12.0, z: 1.5, thickness: 0.2}"], [START]),  # two passages of 1.4 m
    (["{type: bar, s: 12.0, z: 0.75}"], [START]),  # a free-floating bar: 0.6 m under it, 2.1 m over it
    (["{type: bar, s: 12.0, z: 2.0, thickness: 1.9}"], [START]),  # 1.05 m under it (5 cm over it: closed)
    (["{type: bar, s: 12.0, z: 2.075, thickness: 1.85}"], [START]),  # a high bar: duck under (1.15 m)
    (["{type: panel, s: 5.0, d: 0.8, length: 1.4, yaw: 90}"], [START]),  # a panel that touches the wall
    ([BAR], [START, "{s: 12.0, z: 2.0}"]),  # a start above a low bar
    (["{type: cylinder, s: 12.0, d: 0.5, height: 1.0}", "{type: bar, s: 12.0, z: 2.075, thickness: 1.85}"],
     [START]),  # a drum under a high bar: no overlap in height
])
def test_maps_the_checks_accept(obstacles, starts):
    text = _replace("obstacles:\n  - " + PILLAR + "\n  - " + BAR, "obstacles:\n" + "".join(
        f"  - {o}\n" for o in obstacles).rstrip("\n")).replace("starts:\n  - " + START, "starts:\n" + "".join(
            f"  - {s}\n" for s in starts).rstrip("\n"))
    import yaml

    m = parse_map(yaml.safe_load(text))
    assert len(m.obstacles) == len(obstacles) and len(m.starts) == len(starts)


def test_min_passage_is_the_hull_plus_the_paper_clearance():
    from vertinav.envs.quadrotor import QuadrotorParams
    from vertinav.envs.rewards import ProposedRewardConfig

    hull, clearance = 2 * QuadrotorParams().body_size[2], ProposedRewardConfig().vertical_clearance
    assert MIN_PASSAGE == pytest.approx(hull + 2 * clearance)


def test_bad_value_is_quoted_short():
    huge = "x" * 100_000
    with pytest.raises(MapError) as err:
        parse_map({"name": "x", "height": huge, "corridor": {}, "starts": []})
    assert len(str(err.value)) < 200
    with pytest.raises(MapError) as err:
        load_map("y" * 100_000)
    assert len(str(err.value)) < 400


def test_top_level_not_mapping(tmp_path):
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(MapError, match="mapping at the top level") as err:
        load_map(path)
    assert str(path) in str(err.value)


def test_bad_map_dict_names_dict_source():
    with pytest.raises(MapError, match=r"<dict>: field 'corridor'"):
        parse_map({"name": "x", "starts": [{"s": 0}]})


@pytest.mark.parametrize("text", ["procedural:abc", "procedural:-5", "procedural:--5", "procedural:" + "9" * 5000,
                                  "procedural:4294967296", "procedural:1.5", "procedural: 7", "procedural:",
                                  "procedural:0x10", "procedural:\u0661"])
def test_bad_procedural_seed(text):
    with pytest.raises(MapError, match=r"the seed must be an integer 0 <= seed < 2\*\*32") as err:
        load_map(text)
    assert len(str(err.value)) < 200


def test_procedural_seed_range_edges():
    assert load_map("procedural:0").name == "procedural_0"
    assert load_map("procedural:4294967295").name == "procedural_4294967295"


@pytest.mark.parametrize("kwargs, match", [
    ({"seed": -1}, "seed"), ({"seed": 2**32}, "seed"), ({"seed": 1.5}, "seed"), ({"seed": True}, "seed"),
    ({"seed": 1, "mix": {"tree": 1.0}}, "unknown obstacle kind 'tree'"),
    ({"seed": 1, "mix": {"pillar": -1.0}}, r"mix\[pillar\]"), ({"seed": 1, "mix": {"pillar": 0.0}}, "weight > 0"),
    ({"seed": 1, "spacing": 0.0}, "spacing"), ({"seed": 1, "spacing": float("nan")}, "spacing"),
    ({"seed": 1, "width": 0.5}, "width"), ({"seed": 1, "n_starts": 0}, "n_starts"),
])
def test_bad_procedural_arguments(kwargs, match):
    with pytest.raises(MapError, match=match):
        generate_map(**kwargs)


@pytest.mark.parametrize("index", [10, -1])
def test_reset_bad_start_index(sim, index):
    with pytest.raises(ValueError, match="start"):
        sim.reset(index)


# ------------------------------------------------------------------ command lines


def _script(path):
    return load_script(path)


ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("argv, match", [
    (["trials=-3"], r"trials must be in \[1"),
    (["maps=['']"], "maps must be a non-empty list of map names"),
    (["maps=[map_a,'']"], "maps must be a non-empty list of map names"),
    (["quick=maybe"], "quick must be true or false"),
    (["--trials", "3"], "--trials is not an option of evaluate.py: settings are keys, e.g. quick=true, trials=N"),
    (["trails=3"], r"trails is not a setting of this recipe \(did you mean trials\?\)"),
    (["flight_time_cap=-5"], r"flight_time_cap must be in \(0"),
    (["flight_time_cap=nan"], "flight_time_cap must be a finite number"),
    (["flight_time_cap=.nan"], "flight_time_cap must be a number"),
    (["trials=abc"], "trials must be an integer"),
    (["trials=0"], r"trials must be in \[1"),
    (["seed=-1"], r"seed must be in \[0, 4294967295\]"),
    (["jobs=0"], r"jobs must be in \[1"),
    (["epsilon=2"], r"epsilon must be in \[0, 1\]"),
    (["generalisation.trials=0"], r"generalisation.trials must be in \[1"),
    (["maps=[]"], "maps must be a non-empty list"),
    (["seed_table={name: t, group: x}"], r"seed_table must be null or \{name: NAME"),
    (["seed_table={groups: {baseline: b}}"], "the rows must include baseline and proposed"),
    (["seed_table={groups: {baseline: b, proposed: p, random: r}}"], "row name 'random'"),
    (["seed_table={groups: {baseline: b, proposed: b}}"], "two rows read the same group"),
    (["seed_table={groups: {baseline: b, proposed: p, paper: x}}"], "row name 'paper'"),
    (["seed_table={groups: 5}"], "the rows must be a mapping row -> group"),
    (["seed_table={}"], r"seed_table must be null or \{name: NAME"),
    (["seed_table={out_dir: 5}"], "out_dir must be null or a non-empty string"),
    (["~methods", "+methods={baseline_s0: null, proposed_s0: null}", "seed_table={groups: {baseline: baseline, "
      "proposed: proposed, literal: litral}}"], "seed_table row literal: no method is named litral_s<seed>"),
    (["seed_table={name: t}"], "seed_table row baseline: no method is named baseline_s<seed>"),
    (["record.trials=1", "record.dir=null"], r"record.dir=None: record.trials=1 needs the folder"),
    (["record.trials=2", "record.dir=' '"], r"record.dir=' ': record.trials=2 needs the folder"),
])
def test_evaluate_arguments_refused_before_flying(argv, match, tmp_path):
    evaluate = _script("recipes/evaluate.py")
    with pytest.raises(SystemExit, match=match):
        evaluate.main([*argv, f"out_dir={tmp_path}"])


@pytest.mark.parametrize("argv, match", [
    (["maps=[nowhere]"], "evaluate: unknown map 'nowhere'"),
    (["maps=[procedural:-5]"], "evaluate: procedural map 'procedural:-5': the seed must be"),
    (["methods.proposed=/nonexistent/x.pt"], "evaluate: checkpoint /nonexistent/x.pt does not exist"),
    (["flight_time_cap=-5"], "flight_time_cap must be in"),
])
def test_evaluate_script_ends_bad_input_with_one_message(argv, match, tmp_path, monkeypatch):
    """Run as a script, the library's errors become SystemExit(message): Python prints that one line."""
    import runpy
    import sys

    monkeypatch.setattr(sys, "argv", ["evaluate.py", *argv, f"out_dir={tmp_path}"])
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    with pytest.raises(SystemExit) as err:
        runpy.run_path(str(ROOT / "recipes" / "evaluate.py"), run_name="__main__")
    assert isinstance(err.value.code, str) and "\n" not in err.value.code
    assert __import__("re").search(match, err.value.code), err.value.code


def test_evaluate_bad_map_from_the_shell_has_no_traceback(tmp_path):
    import subprocess
    import sys

    out = subprocess.run([sys.executable, str(ROOT / "recipes" / "evaluate.py"), "maps=[../../etc/passwd]",
                          f"out_dir={tmp_path}"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 1
    assert out.stderr.strip().splitlines() == [out.stderr.strip()] and "Traceback" not in out.stderr
    assert "unknown map '../../etc/passwd'" in out.stderr


@pytest.mark.parametrize("path, argv, match", [
    ("benchmarks/deploy_latency.py", ["--frames", "0"], None),
    ("benchmarks/deploy_latency.py", ["--threads", "-1"], None),
    ("benchmarks/deploy_latency.py", ["--checkpoint", "/nonexistent/x.pt"], "does not exist"),
    ("benchmarks/env_throughput.py", ["--steps", "0"], None),
    ("benchmarks/env_throughput.py", ["--map", "../x"], None),
    ("benchmarks/learner_micro.py", ["--batch", "0"], None),
    ("benchmarks/learner_micro.py", ["--rounds", "-2"], None),
    ("benchmarks/learner_grouped.py", ["--seeds", "1"], None),
    ("benchmarks/train_throughput.py", ["--frames", "0"], "--frames"),
    ("benchmarks/train_throughput.py", ["env.frames=0"], r"train_throughput: env.frames=0: must be in \[1, 64\]"),
    ("benchmarks/train_throughput.py", ["--here", "network.geometry=patch4"], "--here applies with --against only"),
    ("benchmarks/recipe_throughput.py", ["--frames", "100"], None),
    ("benchmarks/recipe_throughput.py", ["--variant", "no name"], None),
    ("benchmarks/recipe_throughput.py", ["--against-overrides", "threads=1"], None),
    ("benchmarks/recipe_throughput.py", ["--learner", "conv"], None),
    ("benchmarks/learner_profile.py", ["--variants", "torchrl,fast"], None),
    ("benchmarks/learner_profile.py", ["--steps", "0"], None),
    ("benchmarks/recipe_throughput.py", ["--against", "no-such-revision-xyz", "--frames", "400", "--rounds", "1"],
     "--against no-such-revision-xyz"),
    ("benchmarks/recipe_throughput.py", ["--against", "HEAD", "--variant", "HEAD=threads=1"],
     None),
    ("benchmarks/train_throughput.py", ["network.geometry=patch8"], r"network.geometry='patch8': must be"),
    ("benchmarks/train_throughput.py", ["--against", "no-such-revision-xyz", "--frames", "16", "--rounds", "1"],
     "train_throughput: --against no-such-revision-xyz"),
])
def test_benchmark_arguments(path, argv, match, monkeypatch, capsys):
    """A bad argument ends in one message and a non-zero exit (argparse's usage error: code 2)."""
    import sys

    module = _script(path)
    monkeypatch.setattr(sys, "argv", [path, *argv])
    with pytest.raises(SystemExit) as err:
        module.main()
    code = err.value.code
    assert code != 0 and code is not None
    if match is not None:
        assert __import__("re").search(match, str(code)), code
    else:
        assert code == 2 and "error:" in capsys.readouterr().err


def test_the_recipe_benchmark_reads_the_whole_run_s_logged_rate_and_refuses_two_ratios(monkeypatch, tmp_path):
    """A recipe run's rate is the frames/s it logged for the whole run (unrounded; a revision's closing line
    rounds its seconds), the closing line's otherwise; variants of two update-to-data ratios give no ratio."""
    bench = _script("benchmarks/recipe_throughput.py")

    class Done:
        returncode, stderr = 0, ""
        stdout = "done: 400 frames, 104 updates, 3 episodes; collect 1s, learn 3s; checkpoint x\n"

    monkeypatch.setattr(bench.subprocess, "run", lambda *a, **k: Done())
    assert bench.run([], 400, tmp_path) == (100.0, 104 / 400)  # no log: 400 frames over 1 + 3 s
    (tmp_path / "logs" / "scalars").mkdir(parents=True)
    (tmp_path / "logs" / "scalars" / "frames_per_s.csv").write_text("200,90.5\n400,97.25\n")
    assert bench.run([], 400, tmp_path) == (97.25, 104 / 400)
    bench.same_ratio({"fbf9df7": 0.5, "fast": 0.5})
    with pytest.raises(SystemExit, match=r"fast took 0\.2500 gradient steps a frame and fbf9df7 0\.5000"):
        bench.same_ratio({"fbf9df7": 0.5, "fast": 0.25})


def test_the_training_benchmark_refuses_a_ratio_of_two_update_to_data_ratios(monkeypatch, capsys):
    """``--against REV``: frames/s of two revisions compare at one update-to-data ratio only; a REV that takes
    8 gradient steps per 16 frames against a checkout that takes 4 stops before any ratio is printed."""
    bench = _script("benchmarks/train_throughput.py")
    bench.same_ratio(0.5, 0.5, "fbf9df7")  # the same ratio passes
    with pytest.raises(SystemExit, match=r"0\.2500 gradient steps a frame and fbf9df7 0\.5000.*--here "
                                         r"optim\.updates_per_batch=N"):
        bench.same_ratio(0.25, 0.5, "fbf9df7")
    printed = "config=d3qn overrides=['optim.updates_per_batch=4'] envs=4 frames=1008 updates=248 net_params=1\n" \
              "frames_per_s=105.0 updates_per_s=26.2\n"

    class Done:
        returncode, stdout, stderr = 0, printed, ""

    monkeypatch.setattr(bench.subprocess, "run", lambda *a, **k: Done())
    assert bench._frames_per_s(ROOT, []) == (105.0, 248 / 1008)
    assert "frames_per_s=105.0" in capsys.readouterr().out


def test_a_revision_tree_is_removed_after_an_error_in_it():
    """``benchmarks/revision.py``: the benchmarks' ``--against REV`` tree holds REV's files and is gone (from disk
    and from ``git worktree list``) once the ``with`` is left, also when an error leaves it."""
    import subprocess

    revision = _script("benchmarks/revision.py")
    with pytest.raises(RuntimeError, match="inside"):
        with revision.revision_tree("HEAD", "test") as tree:
            assert (tree / "pyproject.toml").read_text() == subprocess.run(
                ["git", "show", "HEAD:pyproject.toml"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
            raise RuntimeError("inside")
    assert not tree.exists()
    listed = subprocess.run(["git", "worktree", "list"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert str(tree) not in listed
