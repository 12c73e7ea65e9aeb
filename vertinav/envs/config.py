"""Env configuration: defaults, and a strict merge that names unknown keys."""

from __future__ import annotations

import copy
from typing import Any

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
    "start_indices": None,  # subset of the map's start poses (None: all)
    "start_noise": {"xy": 0.15, "z": 0.1, "yaw_deg": 8.0},
    "velocity_source": "command",  # rewards from commanded ("command") or measured velocities
    # In-flight air disturbance on the drone (disturbance.AirDisturbance): None (off, a deterministic
    # flight) or {force_std: N, time_constant: s}, a seeded random force at the centre of mass
    "disturbance": None,
}


def merge_config(defaults: dict, overrides: dict | None, where: str = "env") -> dict:
    """Deep-merge ``overrides`` into a copy of ``defaults``; unknown keys are errors.

    Dict-valued defaults that are empty (``lidar``, ``reward_params``) accept any
    keys here; their owners validate them.
    """
    out = copy.deepcopy(defaults)
    for key, value in (overrides or {}).items():
        if key not in defaults:
            raise KeyError(f"unknown config key '{where}.{key}'; known keys: {sorted(defaults)}")
        if isinstance(defaults[key], dict) and defaults[key] and isinstance(value, dict):
            out[key] = merge_config(defaults[key], value, f"{where}.{key}")
        else:
            out[key] = copy.deepcopy(value)
    return out


def env_config(overrides: dict | None = None) -> dict:
    return merge_config(DEFAULT_ENV_CONFIG, overrides)
