"""Gymnasium front end: ``gymnasium.make("vertinav/DroneNav-v0")``.

Observation: the metric depth image [H, W] (float32, metres). Everything else
(pose, travel distance, flight time, Lidar summaries, per-term rewards) is in
``info``, as Gymnasium's MuJoCo envs report reward terms.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from vertinav.envs.simulator import NavSimulator


class DroneNavGymEnv(gym.Env):
    metadata = {"render_modes": ["depth_array"], "render_fps": 5}

    def __init__(self, cfg: dict | None = None, render_mode: str | None = None):
        self.sim = NavSimulator(cfg)
        cam = self.sim.camera
        self.observation_space = spaces.Box(0.0, cam.max_range, (cam.height, cam.width), dtype=np.float32)
        self.action_space = spaces.Discrete(self.sim.num_actions)
        self.render_mode = render_mode
        self._last = None

    def _info(self, obs):
        info = {k: obs[k] for k in ("pose", "velocity", "lidar", "travel_distance", "flight_time", "zone", "contact")}
        info.update({f"reward_{k}": v for k, v in obs["terms"].items()})
        return info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.sim.seed(seed)
        obs = self.sim.reset((options or {}).get("start_index"))
        self._last = obs
        return obs["depth"], self._info(obs)

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"invalid action {action!r} for {self.action_space}")
        obs = self.sim.step(int(action))
        self._last = obs
        return obs["depth"], obs["reward"], obs["terminated"], obs["truncated"], self._info(obs)

    def render(self):
        if self.render_mode == "depth_array" and self._last is not None:
            return self._last["depth"]
        return None


def register():
    if "vertinav/DroneNav-v0" not in gym.registry:
        gym.register(id="vertinav/DroneNav-v0", entry_point="vertinav.envs.gym_env:DroneNavGymEnv",
                     max_episode_steps=None)
