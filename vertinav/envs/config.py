"""Env configuration: defaults, a strict merge that names unknown keys, and typed checks.

``env_config`` merges overrides into ``DEFAULT_ENV_CONFIG`` and checks every value
(type, range, finiteness) before anything is built; a bad value raises
:class:`ConfigError` (a ``ValueError``) naming the key and the rule. Maps are checked
by ``load_map`` (``MapError``), rewards by ``rewards.make_reward``.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

from vertinav.checks import (  # noqa: F401 - the library's checks, re-exported where they were
    ConfigError,
    UnknownKeyError,
    check_bool,
    check_choice,
    check_mapping,
    check_number,
    is_list,
    short,
)

# Ten single-axis actions derived from the paper's baseline caps (Eq. 10): forward
# reward <= 0.8, turn/climb rewards <= 0.6 -> |omega| <= 0.5 rad/s, |v_z| <= 0.4 m/s.
DEFAULT_ACTIONS = [
    {"name": "forward_fast", "vx": 0.8},
    {"name": "forward_slow", "vx": 0.4},
    {"name": "yaw_left_fast", "wz": 0.5},
    {"name": "yaw_right_fast", "wz": -0.5},
    {"name": "yaw_left_slow", "wz": 0.25},
    {"name": "yaw_right_slow", "wz": -0.25},
    {"name": "climb_fast", "vz": 0.4},
    {"name": "descend_fast", "vz": -0.4},
    {"name": "climb_slow", "vz": 0.2},
    {"name": "descend_slow", "vz": -0.2},
]

DEFAULT_ENV_CONFIG: dict[str, Any] = {
    "map": "train",  # a name under vertinav/maps, a .yaml path, or "procedural:<seed>"
    "control_hz": 5.0,  # one env step = one control period (the lineage's 5 Hz)
    "physics_dt": 0.005,
    "controller_decimation": 2,  # controller runs every 2 physics steps (100 Hz)
    "dynamics": "quadrotor",  # or "kinematic" (teleporting point, for comparison only)
    "max_steps": 500,  # §V-A: training episodes end at 500 steps
    "actions": DEFAULT_ACTIONS,
    "camera": {"height": 36, "width": 48, "hfov_deg": 80.0, "vfov_deg": 50.0, "max_range": 6.0},
    "lidar": {},  # overrides of sensors.LidarConfig
    "reward": "proposed",  # or "baseline"
    "reward_params": {},  # the paper's parameters: rewards.ProposedRewardConfig / BaselineRewardConfig
    # named readings that fill the paper's gaps (rewards/readings.py): a list of names or
    # {name: params}; None: the reward's defaults (rewards.DEFAULT_READINGS); []: the paper literally
    "reward_readings": None,
    "terminate_on_lidar": True,  # training episodes end on the Lidar collision thresholds
    # True: a flight only (evaluation): the Lidars are not read and no reward is computed (obs "lidar" NaN,
    # reward 0). The policy sees depth alone and a trial ends at real contact, so the flight is the same
    "flight_only": False,
    "start_indices": None,  # subset of the map's start poses (None: all)
    "start_noise": {"xy": 0.15, "z": 0.1, "yaw_deg": 8.0},
    "velocity_source": "command",  # rewards from commanded ("command") or measured velocities
    # In-flight air disturbance on the drone (disturbance.AirDisturbance): None (off, a deterministic
    # flight) or {force_std: N, time_constant: s}, a seeded random force at the centre of mass
    "disturbance": None,
}


# Limits on what a config may ask for (checked before anything is allocated).
MAX_CAMERA_SIDE = 1024  # pixels, camera height and width (and the image size of the pipeline)
MAX_PHYSICS_STEPS = 100_000  # physics steps in one control period
MAX_ACTIONS = 64
MAX_LIDAR_RAYS_PER_FAN = 64  # entries of an azimuth / elevation list
MAX_RANGE = 1000.0  # m, any sensor range
MAX_EPISODE_STEPS = 10**9


def merge_config(defaults: dict, overrides: dict | None, where: str = "env") -> dict:
    """Deep-merge ``overrides`` into a copy of ``defaults``; unknown keys are errors.

    Dict-valued defaults that are empty (``lidar``, ``reward_params``) accept any
    keys here; their owners validate them. An unknown key raises :class:`UnknownKeyError`
    (a ``ConfigError`` and a ``KeyError``).
    """
    out = copy.deepcopy(defaults)
    if overrides is None:
        return out
    check_mapping(where, overrides)
    for key, value in overrides.items():
        if key not in defaults:
            raise UnknownKeyError(f"unknown config key '{where}.{short(key)[1:-1]}'; known keys: {sorted(defaults)}")
        if isinstance(defaults[key], dict) and defaults[key] and isinstance(value, Mapping):
            out[key] = merge_config(defaults[key], value, f"{where}.{key}")
        else:
            out[key] = copy.deepcopy(value)
    return out


def env_config(overrides: dict | None = None) -> dict:
    """``DEFAULT_ENV_CONFIG`` with ``overrides`` merged in, every value checked (:func:`validate_env_config`)."""
    return validate_env_config(merge_config(DEFAULT_ENV_CONFIG, overrides))


def _check_map_value(where: str, value):
    if isinstance(value, (str, Path)) or isinstance(value, Mapping):
        return
    if is_list(value):
        if not value:
            raise ConfigError(f"{where}: an empty list; give a map name or a list of map names")
        if len(value) > 1024:
            raise ConfigError(f"{where}: at most 1024 maps, got {len(value)}")
        for i, item in enumerate(value):
            if not isinstance(item, (str, Path, Mapping)):
                raise ConfigError(f"{where}[{i}] must be a map name, a .yaml path or 'procedural:<seed>', "
                                  f"got {short(item)}")
        return
    raise ConfigError(f"{where} must be a map name, a .yaml path, 'procedural:<seed>' or a list of them, "
                      f"got {short(value)}")


def check_actions(where: str, items) -> list[dict]:
    """The action list: 1..MAX_ACTIONS mappings {name, vx, wz, vz}, finite speeds, one axis each (§IV-C)."""
    if not is_list(items):
        raise ConfigError(f"{where} must be a list of actions like [{{name: forward, vx: 0.8}}], got {short(items)}")
    if not items:
        raise ConfigError(f"{where}: at least one action is needed")
    if len(items) > MAX_ACTIONS:
        raise ConfigError(f"{where}: at most {MAX_ACTIONS} actions, got {len(items)}")
    for i, item in enumerate(items):
        if not isinstance(item, Mapping):
            raise ConfigError(f"{where}[{i}]: expected a mapping like {{name: forward, vx: 0.8}}, got {short(item)}")
        unknown = [k for k in item if k not in ("name", "vx", "wz", "vz")]
        if unknown:
            raise ConfigError(f"{where}[{i}]: unknown field(s) {short(sorted(map(str, unknown)))} "
                              "(known: name, vx, wz, vz)")
        if "name" in item and (not isinstance(item["name"], str) or not item["name"] or len(item["name"]) > 64):
            raise ConfigError(f"{where}[{i}].name must be a non-empty string of at most 64 characters, "
                              f"got {short(item['name'])}")
        speeds = [check_number(f"{where}[{i}].{k}", item[k], low=-10.0, high=10.0, unit="m/s or rad/s")
                  for k in ("vx", "wz", "vz") if k in item]
        if sum(v != 0.0 for v in speeds) > 1:
            raise ConfigError(f"{where}[{i}] ({item.get('name', f'action{i}')}): each action moves along one axis "
                              "only (§IV-C)")
    return list(items)


def check_lidar(where: str, overrides) -> dict:
    """Overrides of ``sensors.LidarConfig``: known fields, angle lists and ranges in bounds."""
    from vertinav.envs.sensors import LidarConfig

    known = [f.name for f in fields(LidarConfig)]
    check_mapping(where, overrides, known)
    out = {}
    for key, value in overrides.items():
        w = f"{where}.{key}"
        if key.endswith("_deg") and key != "l45_half_angle_deg":
            if not is_list(value) or not 1 <= len(value) <= MAX_LIDAR_RAYS_PER_FAN:
                raise ConfigError(f"{w} must be a list of 1 to {MAX_LIDAR_RAYS_PER_FAN} angles (deg), "
                                  f"got {short(value)}")
            bound = 180.0 if "azimuth" in key else 90.0
            out[key] = [check_number(f"{w}[{i}]", v, low=-bound, high=bound, unit="deg") for i, v in enumerate(value)]
        elif key.endswith("_range"):
            out[key] = check_number(w, value, low=0.0, high=MAX_RANGE, low_open=True, unit="m")
        elif key == "l45_half_angle_deg":
            out[key] = check_number(w, value, low=0.0, high=90.0, low_open=True, high_open=True, unit="deg")
        elif key == "l45_ring":
            out[key] = check_number(w, value, low=1, high=360, integer=True)
        else:  # a field added to LidarConfig without a rule here: passed on as given
            out[key] = value
    return out


def validate_env_config(cfg: dict) -> dict:
    """Check every simulator key of a merged env config; returns it, or raises ``ConfigError``."""
    w = "env"
    _check_map_value(f"{w}.map", cfg["map"])
    control_hz = check_number(f"{w}.control_hz", cfg["control_hz"], low=0.0, high=1000.0, low_open=True, unit="Hz")
    dt = check_number(f"{w}.physics_dt", cfg["physics_dt"], low=0.0, high=0.1, low_open=True, unit="s")
    cfg["controller_decimation"] = decimation = check_number(
        f"{w}.controller_decimation", cfg["controller_decimation"], low=1, high=1000, integer=True)
    per_step = max(1, round(1.0 / control_hz / dt))
    if per_step > MAX_PHYSICS_STEPS:
        raise ConfigError(f"{w}.control_hz {control_hz:g} with physics_dt {dt:g} s makes {per_step} physics steps "
                          f"per control period (at most {MAX_PHYSICS_STEPS})")
    if per_step % decimation:
        raise ConfigError(f"{w}: physics steps per control period ({per_step} = 1 / control_hz / physics_dt) must "
                          f"be a multiple of controller_decimation ({decimation})")
    check_choice(f"{w}.dynamics", cfg["dynamics"], ("quadrotor", "kinematic"))
    cfg["max_steps"] = check_number(f"{w}.max_steps", cfg["max_steps"], low=1, high=MAX_EPISODE_STEPS, integer=True)
    check_actions(f"{w}.actions", cfg["actions"])
    cam = check_mapping(f"{w}.camera", cfg["camera"], DEFAULT_ENV_CONFIG["camera"])
    for key in ("height", "width"):
        cam[key] = check_number(f"{w}.camera.{key}", cam[key], low=1, high=MAX_CAMERA_SIDE, integer=True,
                                unit="pixels")
    for key in ("hfov_deg", "vfov_deg"):
        check_number(f"{w}.camera.{key}", cam[key], low=0.0, high=180.0, low_open=True, high_open=True, unit="deg")
    check_number(f"{w}.camera.max_range", cam["max_range"], low=0.0, high=MAX_RANGE, low_open=True, unit="m")
    cfg["lidar"] = check_lidar(f"{w}.lidar", cfg["lidar"] if cfg["lidar"] is not None else {})
    if not isinstance(cfg["reward"], str):
        raise ConfigError(f"{w}.reward must be a reward name ('proposed' or 'baseline'), got {short(cfg['reward'])}")
    if cfg["reward_params"] is None:
        cfg["reward_params"] = {}
    check_mapping(f"{w}.reward_params", cfg["reward_params"])
    readings = cfg["reward_readings"]
    if readings is not None and not (is_list(readings) or isinstance(readings, Mapping)):
        raise ConfigError(f"{w}.reward_readings must be null, a list of reading names or a mapping "
                          f"name -> params, got {short(readings)}")
    check_bool(f"{w}.terminate_on_lidar", cfg["terminate_on_lidar"])
    check_bool(f"{w}.flight_only", cfg["flight_only"])
    if cfg["flight_only"] and cfg["terminate_on_lidar"]:
        raise ConfigError(f"{w}.flight_only reads no Lidar, so episodes cannot end on it: set terminate_on_lidar "
                          "false (evaluation ends a trial at real contact)")
    idx = cfg["start_indices"]
    if idx is not None:
        if not is_list(idx) or not idx or len(idx) > 10_000:
            raise ConfigError(f"{w}.start_indices must be null or a non-empty list of start indices, "
                              f"got {short(idx)}")
        for i, v in enumerate(idx):
            if isinstance(v, bool) or not isinstance(v, int):
                raise ConfigError(f"{w}.start_indices[{i}] must be an integer, got {short(v)}")
    noise = check_mapping(f"{w}.start_noise", cfg["start_noise"], DEFAULT_ENV_CONFIG["start_noise"])
    check_number(f"{w}.start_noise.xy", noise["xy"], low=0.0, high=10.0, unit="m")
    check_number(f"{w}.start_noise.z", noise["z"], low=0.0, high=10.0, unit="m")
    check_number(f"{w}.start_noise.yaw_deg", noise["yaw_deg"], low=0.0, high=180.0, unit="deg")
    check_choice(f"{w}.velocity_source", cfg["velocity_source"], ("command", "measured"))
    from vertinav.envs.disturbance import AirDisturbance

    try:
        AirDisturbance.from_config(cfg["disturbance"])
    except ValueError as err:
        raise ConfigError(str(err)) from None
    if cfg["disturbance"] is not None and cfg["dynamics"] == "kinematic":
        raise ConfigError(f"{w}.disturbance needs dynamics 'quadrotor': a kinematic point has no forces to disturb")
    return cfg
