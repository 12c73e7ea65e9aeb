"""``DroneNavEnv``: the drone simulator as a TorchRL ``EnvBase``.

Observations: ``depth`` (z-depth in m, [H, W]), ``lidar`` (d1, min_x2, min_x3,
up, down; for analysis, policies never see it), ``pose`` (x, y, z, yaw),
``velocity`` (measured forward, left, up speed and yaw rate), ``travel_distance``
(path length so far, the paper's TD), ``flight_time`` (simulated seconds, T),
``zone`` (reward zone id), ``contact`` and ``reward_terms`` (one entry per term).
Actions are one-hot over the YAML action list.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, OneHot, Unbounded
from torchrl.envs import EnvBase

from vertinav.envs.simulator import NavSimulator


class DroneNavEnv(EnvBase):
    """One quadrotor in one map; batch with ``SerialEnv`` / ``ParallelEnv``."""

    batch_locked = True

    def __init__(self, cfg: dict | None = None, device: str | torch.device = "cpu"):
        super().__init__(device=device, batch_size=torch.Size([]))
        self.sim = NavSimulator(cfg)
        cam = self.sim.camera
        f32 = torch.float32
        terms = Composite({k: Unbounded((1,), dtype=f32) for k in self.sim.reward_fn.TERMS})
        self.observation_spec = Composite(
            depth=Bounded(0.0, cam.max_range, (cam.height, cam.width), dtype=f32),
            lidar=Unbounded((5,), dtype=f32),
            pose=Unbounded((4,), dtype=f32),
            velocity=Unbounded((4,), dtype=f32),
            travel_distance=Unbounded((1,), dtype=f32),
            flight_time=Unbounded((1,), dtype=f32),
            zone=Bounded(-1, 4, (1,), dtype=torch.int64),
            contact=Categorical(2, (1,), dtype=torch.bool),
            reward_terms=terms,
        )
        self.action_spec = OneHot(self.sim.num_actions)
        self.reward_spec = Unbounded((1,), dtype=f32)
        self.full_done_spec = Composite(
            done=Categorical(2, (1,), dtype=torch.bool),
            terminated=Categorical(2, (1,), dtype=torch.bool),
            truncated=Categorical(2, (1,), dtype=torch.bool),
        )

    @property
    def action_names(self) -> list[str]:
        return [a.name for a in self.sim.actions]

    def _to_tensordict(self, obs: dict) -> TensorDict:
        def t(x, dtype=torch.float32):
            return torch.tensor([x], dtype=dtype)

        terms = TensorDict({k: t(v) for k, v in obs["terms"].items()}, batch_size=[])
        done = obs["terminated"] or obs["truncated"]
        return TensorDict(
            {
                "depth": torch.from_numpy(obs["depth"]),
                "lidar": torch.from_numpy(obs["lidar"]),
                "pose": torch.from_numpy(obs["pose"]),
                "velocity": torch.from_numpy(obs["velocity"]),
                "travel_distance": t(obs["travel_distance"]),
                "flight_time": t(obs["flight_time"]),
                "zone": t(obs["zone"], torch.int64),
                "contact": t(obs["contact"], torch.bool),
                "reward_terms": terms,
                "reward": t(obs["reward"]),
                "done": t(done, torch.bool),
                "terminated": t(obs["terminated"], torch.bool),
                "truncated": t(obs["truncated"], torch.bool),
            },
            batch_size=[],
        )

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        td = self._to_tensordict(self.sim.reset())
        del td["reward"]
        return td

    def action_index(self, action: torch.Tensor) -> int:
        """Index of a one-hot action; anything else is a ValueError naming the problem."""
        n = self.sim.num_actions
        if action.shape != (n,):
            raise ValueError(f"invalid action: expected a one-hot tensor of shape ({n},), got shape {tuple(action.shape)}")
        a = action.detach().to("cpu")
        ones = a != 0
        if int(ones.sum()) != 1 or (a[ones] != 1).any():
            raise ValueError(f"invalid action {a.tolist()}: expected exactly one entry equal to 1 (one-hot over {n} actions)")
        return int(ones.nonzero()[0, 0])

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._to_tensordict(self.sim.step(self.action_index(tensordict["action"])))

    def _set_seed(self, seed: int | None) -> None:
        self.sim.seed(seed)
