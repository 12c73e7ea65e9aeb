"""``DroneNavEnv``: the drone simulator as a TorchRL ``EnvBase``.

Observations: ``depth`` (z-depth in m, [H, W]), ``lidar`` (d1, min_x2, min_x3,
up, down; for analysis, policies never see it), ``pose`` (x, y, z, yaw),
``velocity`` (measured forward, left, up speed and yaw rate), ``travel_distance``
(path length so far, the paper's TD), ``flight_time`` (simulated seconds, T),
``zone`` (reward zone id), ``contact`` and ``reward_terms`` (one entry per term).
Actions are one-hot over the YAML action list.

``DroneNavEnv(cfg, num_envs=N)`` flies N drones in one env (batch size [N], one
TensorDict per step for all of them, partial resets through ``"_reset"``): far
less TorchRL overhead per drone than ``SerialEnv`` of N single envs.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, OneHot, Unbounded
from torchrl.envs import EnvBase

from vertinav.envs.simulator import NavSimulator


class DroneNavEnv(EnvBase):
    """Quadrotor(s) in one map. ``num_envs=None``: one drone, batch size [].

    ``cfg["map"]`` may be a list of maps: drone ``i`` then flies ``map[i % len(map)]``
    (e.g. the training maze plus procedural maps), all with the same specs.
    """

    batch_locked = True

    def __init__(self, cfg: dict | None = None, num_envs: int | None = None, device: str | torch.device = "cpu"):
        batch = torch.Size([]) if num_envs is None else torch.Size([int(num_envs)])
        super().__init__(device=device, batch_size=batch)
        n = 1 if num_envs is None else int(num_envs)
        if n < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        maps = (cfg or {}).get("map")
        if isinstance(maps, (list, tuple)):  # one map per drone, cycled: training over several worlds
            if not maps:
                raise ValueError("env.map: an empty list; give a map name or a list of map names")
            self.sims = [NavSimulator({**cfg, "map": maps[i % len(maps)]}) for i in range(n)]
        else:
            self.sims = [NavSimulator(cfg) for _ in range(n)]
        self.sim = self.sims[0]
        self._last: list[dict | None] = [None] * n
        cam = self.sim.camera
        f32 = torch.float32
        b = tuple(batch)
        terms = Composite({k: Unbounded((*b, 1), dtype=f32) for k in self.sim.reward_fn.TERMS}, shape=batch)
        self.observation_spec = Composite(
            depth=Bounded(0.0, cam.max_range, (*b, cam.height, cam.width), dtype=f32),
            lidar=Unbounded((*b, 5), dtype=f32),
            pose=Unbounded((*b, 4), dtype=f32),
            velocity=Unbounded((*b, 4), dtype=f32),
            travel_distance=Unbounded((*b, 1), dtype=f32),
            flight_time=Unbounded((*b, 1), dtype=f32),
            zone=Bounded(-1, 4, (*b, 1), dtype=torch.int64),
            contact=Categorical(2, (*b, 1), dtype=torch.bool),
            reward_terms=terms,
            shape=batch,
        )
        self.action_spec = OneHot(self.sim.num_actions, shape=(*b, self.sim.num_actions))
        self.reward_spec = Unbounded((*b, 1), dtype=f32)
        self.full_done_spec = Composite(
            done=Categorical(2, (*b, 1), dtype=torch.bool),
            terminated=Categorical(2, (*b, 1), dtype=torch.bool),
            truncated=Categorical(2, (*b, 1), dtype=torch.bool),
            shape=batch,
        )

    @property
    def action_names(self) -> list[str]:
        return [a.name for a in self.sim.actions]

    def _to_tensordict(self, obs: list[dict]) -> TensorDict:
        def col(key, dtype=torch.float32):
            return torch.tensor([[o[key]] for o in obs], dtype=dtype)

        def arr(key):
            return torch.from_numpy(np.stack([o[key] for o in obs]))

        terms = {k: torch.tensor([[o["terms"][k]] for o in obs], dtype=torch.float32) for k in obs[0]["terms"]}
        td = TensorDict(
            {
                "depth": arr("depth"), "lidar": arr("lidar"), "pose": arr("pose"), "velocity": arr("velocity"),
                "travel_distance": col("travel_distance"), "flight_time": col("flight_time"),
                "zone": col("zone", torch.int64), "contact": col("contact", torch.bool),
                "reward_terms": TensorDict(terms, batch_size=[len(obs)]),
                "reward": col("reward"),
                "done": torch.tensor([[o["terminated"] or o["truncated"]] for o in obs]),
                "terminated": col("terminated", torch.bool), "truncated": col("truncated", torch.bool),
            },
            batch_size=[len(obs)],
        )
        return td if self.batch_size else td[0]

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None and self.batch_size and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(-1).tolist()
        for i, sim in enumerate(self.sims):
            if mask is None or mask[i] or self._last[i] is None:
                self._last[i] = sim.reset()
        td = self._to_tensordict(self._last)
        del td["reward"]
        return td

    def action_index(self, action: torch.Tensor) -> int:
        """Index of one one-hot action; anything else is a ValueError naming the problem."""
        n = self.sim.num_actions
        if action.shape != (n,):
            raise ValueError(f"invalid action: expected a one-hot tensor of shape ({n},), got shape {tuple(action.shape)}")
        return self.action_indices(action.unsqueeze(0))[0]

    def action_indices(self, actions: torch.Tensor) -> list[int]:
        """Indices of a ``[drones, num_actions]`` batch of one-hot actions, checked in one pass.

        A row that is not one-hot is a ValueError naming the first such row's values.
        """
        n = self.sim.num_actions
        a = actions.detach().to("cpu")
        ones = a != 0
        bad = (ones.sum(-1) != 1) | (ones & (a != 1)).any(-1)
        if bool(bad.any()):
            row = a[int(bad.nonzero()[0, 0])]
            raise ValueError(f"invalid action {row.tolist()}: expected exactly one entry equal to 1 "
                             f"(one-hot over {n} actions)")
        return ones.to(torch.uint8).argmax(-1).tolist()

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict["action"]
        n = self.sim.num_actions
        if actions.dim() == 0 or actions.shape[-1] != n:
            raise ValueError(f"invalid action: expected a one-hot tensor of shape ({n},) per drone, "
                             f"got shape {tuple(actions.shape)}")
        if not self.batch_size:
            if actions.shape != (n,):
                raise ValueError(f"invalid action: expected a one-hot tensor of shape ({n},), "
                                 f"got shape {tuple(actions.shape)}")
            actions = actions.unsqueeze(0)
        elif actions.shape[:-1] != self.batch_size:
            raise ValueError(f"invalid action batch: expected shape {(*self.batch_size, self.sim.num_actions)}, "
                             f"got {tuple(actions.shape)}")
        for i, (sim, index) in enumerate(zip(self.sims, self.action_indices(actions))):
            self._last[i] = sim.step(index)
        return self._to_tensordict(self._last)

    def assign_starts(self, start_indices: list[int]):
        """Pin drone ``i`` to the map's start pose ``start_indices[i]`` (evaluation trials)."""
        if len(start_indices) != len(self.sims):
            raise ValueError(f"assign_starts needs {len(self.sims)} indices, got {len(start_indices)}")
        for sim, idx in zip(self.sims, start_indices):
            if not 0 <= idx < len(sim.map.starts):
                raise ValueError(f"start index {idx} out of range: map {sim.map.name} has {len(sim.map.starts)} starts")
            sim.starts = [sim.map.starts[idx]]

    def _set_seed(self, seed: int | None) -> None:
        for i, sim in enumerate(self.sims):
            sim.seed(None if seed is None else seed + i)
