"""Rewards: the paper's equations (:mod:`.paper`) and the named readings that fill its gaps (:mod:`.readings`).

``make_reward(name, params, readings)`` builds one from the env config keys ``reward``,
``reward_params`` (the paper's parameters) and ``reward_readings``.
"""

from __future__ import annotations

from dataclasses import fields

from vertinav.envs.rewards.paper import (
    ZONE_COLLISION,
    ZONE_DOWN,
    ZONE_HIGH_SPEED,
    ZONE_NAMES,
    ZONE_TURNING,
    ZONE_UP,
    BaselineReward,
    BaselineRewardConfig,
    ProposedReward,
    ProposedRewardConfig,
)
from vertinav.envs.rewards.readings import READINGS, Reading, make_readings

# The readings each reward flies with when the config names none (``reward_readings: null``).
# The proposed reward's are those of the committed agent (checkpoints/d3qn_proposed.pt);
# ``reward_readings: []`` is the paper literally.
DEFAULT_READINGS = {"proposed": ["clearance_gating", "cruise_altitude"], "baseline": []}

REWARDS = {"proposed": (ProposedReward, ProposedRewardConfig), "baseline": (BaselineReward, BaselineRewardConfig)}


def make_reward(name: str, params: dict | None = None, readings=None):
    """The reward ``name`` with the paper's ``params`` and the named ``readings`` (None: its defaults)."""
    if name not in REWARDS:
        raise ValueError(f"unknown reward {name!r}; known: {sorted(REWARDS)}")
    cls, cfg_cls = REWARDS[name]
    params = dict(params or {})
    known = {f.name for f in fields(cfg_cls)}
    unknown = set(params) - known
    if unknown:
        hint = ""
        if unknown & {"zone_gating", "cruise_altitude", "altitude_weight", "turning_path_half_width",
                      "off_level_face", "flight_level_band", "face_min_span_deg"}:
            hint = " (readings are chosen under reward_readings, e.g. [clearance_gating, {cruise_altitude: {weight: 0.1}}]: " \
                   "docs/interpretations.md)"
        raise ValueError(f"unknown {name} reward parameter(s) {sorted(unknown)}; known: {sorted(known)}{hint}")
    chosen = make_readings(DEFAULT_READINGS[name] if readings is None else readings)
    if cls is BaselineReward:
        if chosen:
            raise ValueError(f"the baseline reward (Eq. 10) takes no readings, got {[r.name for r in chosen]}")
        return cls(cfg_cls(**params))
    return cls(cfg_cls(**params), chosen)


__all__ = ["make_reward", "make_readings", "DEFAULT_READINGS", "READINGS", "REWARDS", "Reading", "ProposedReward",
           "ProposedRewardConfig", "BaselineReward", "BaselineRewardConfig", "ZONE_NAMES", "ZONE_HIGH_SPEED",
           "ZONE_TURNING", "ZONE_UP", "ZONE_DOWN", "ZONE_COLLISION"]
