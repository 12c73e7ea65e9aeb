"""Greedy flights of a Q policy: travel distance TD and flight time T per trial."""

from __future__ import annotations

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type


@torch.no_grad()
def fly_greedy(env, policy, episodes: int, seed: int | None = None) -> list[dict]:
    """Fly ``episodes`` greedy trials; each ends at contact (or Lidar rule) or the step cap."""
    results = []
    if seed is not None:
        env.set_seed(seed)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(episodes):
            roll = env.rollout(max_steps=10**7, policy=policy, break_when_any_done=True, auto_reset=True)
            last = roll[-1]["next"]
            actions = roll["action"].float().argmax(-1)
            results.append({
                "travel_distance": float(last["travel_distance"]),
                "flight_time": float(last["flight_time"]),
                "return": float(roll["next", "reward"].sum()),
                "collided": bool(last["terminated"]),
                "steps": int(roll.shape[0]),
                "action_counts": np.bincount(actions.numpy(), minlength=env.action_spec.space.n).tolist(),
            })
    return results
