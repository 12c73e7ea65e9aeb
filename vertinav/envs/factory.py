"""``make_env``: the training env with its observation pipeline composed."""

from __future__ import annotations

from functools import partial

from torchrl.envs import CatFrames, Compose, EnvBase, ParallelEnv, SerialEnv, TransformedEnv

from vertinav.envs.config import merge_config
from vertinav.envs.drone_env import DroneNavEnv
from vertinav.envs.transforms import DepthNoise, DepthToImage

DEFAULT_PIPELINE = {
    "env": {},  # simulator settings, see vertinav.envs.config.DEFAULT_ENV_CONFIG
    "frames": 6,  # §IV-A: a sequence of six observations
    "image": {"mode": "scale", "min_depth": 0.1, "max_depth": 6.0, "size": None},
    "depth_noise": None,  # a dict of DepthNoise arguments turns the noise model on
    "num_envs": None,  # drones flown in one DroneNavEnv: None -> one drone, batch []; N -> batch [N]
    "num_workers": 1,  # > 1: that many processes (ParallelEnv) or SerialEnv copies, each with num_envs drones
    "parallel": True,  # ParallelEnv (processes) or SerialEnv for num_workers > 1
}


def make_base_env(env_cfg: dict | None = None, num_envs: int | None = None, num_workers: int = 1,
                  parallel: bool = True) -> EnvBase:
    make_one = partial(DroneNavEnv, env_cfg, None if num_envs is None else int(num_envs))
    if num_workers <= 1:
        return make_one()
    batched = ParallelEnv if parallel else SerialEnv
    return batched(num_workers, make_one)


def make_transforms(cfg: dict) -> Compose:
    transforms = []
    if cfg["depth_noise"]:
        transforms.append(DepthNoise(**cfg["depth_noise"]))
    image = cfg["image"]
    transforms.append(DepthToImage(min_depth=image["min_depth"], max_depth=image["max_depth"], mode=image["mode"],
                                   size=image["size"]))
    transforms.append(CatFrames(N=int(cfg["frames"]), dim=-3, in_keys=["pixels"]))
    return Compose(*transforms)


def make_env(cfg: dict | None = None) -> TransformedEnv:
    """The default training env: ``pixels`` holds the 6-frame uint8 depth stack [6, H, W].

    ``cfg`` follows ``DEFAULT_PIPELINE``; unknown keys raise ``KeyError``.
    """
    cfg = merge_config(DEFAULT_PIPELINE, cfg, where="make_env")
    base = make_base_env(cfg["env"], cfg["num_envs"], int(cfg["num_workers"]), bool(cfg["parallel"]))
    return TransformedEnv(base, make_transforms(cfg))
