"""``make_env``: the training env with its observation pipeline composed."""

from __future__ import annotations

import inspect
from functools import partial

import numpy as np
from torchrl.envs import CatFrames, Compose, EnvBase, ParallelEnv, SerialEnv, TransformedEnv

from vertinav.envs.config import (
    check_bool,
    check_choice,
    check_mapping,
    check_number,
    env_config,
    merge_config,
)
from vertinav.envs.drone_env import DroneNavEnv
from vertinav.envs.transforms import (
    DEPTH_MODES,
    MAX_DEPTH,
    MIN_DEPTH,
    DepthNoise,
    DepthToImage,
    check_depth_range,
    check_image_size,
)

DEFAULT_PIPELINE = {
    "sim": {},  # the simulator's settings, see vertinav.envs.config.DEFAULT_ENV_CONFIG
    "frames": 6,  # §IV-A: a sequence of six observations
    "image": {"mode": DEPTH_MODES[0], "min_depth": MIN_DEPTH, "max_depth": MAX_DEPTH, "size": None},  # DepthToImage
    "depth_noise": None,  # a dict of DepthNoise arguments turns the noise model on
    "num_envs": None,  # drones flown in one DroneNavEnv: None -> one drone, batch []; N -> batch [N]
    "num_workers": 1,  # > 1: that many processes (ParallelEnv) or SerialEnv copies, each with num_envs drones
    "parallel": True,  # ParallelEnv (processes) or SerialEnv for num_workers > 1
}


DEPTH_NOISE_STREAM = 1  # DepthNoise's random stream beside the simulator's, both from the env's seed


class NavEnv(TransformedEnv):
    """The training env: a ``TransformedEnv`` whose ``set_seed`` also seeds its ``DepthNoise``.

    TorchRL's ``TransformedEnv.set_seed`` seeds the base env only, so without this a noisy env's corruption
    would come from an unseeded generator and the same seed would give other frames on every run. A
    ``DepthNoise`` built with a ``seed`` of its own keeps it."""

    def set_seed(self, seed: int | None = None, static_seed: bool = False) -> int | None:
        out = super().set_seed(seed, static_seed=static_seed)
        for t in self.transform:
            if isinstance(t, DepthNoise) and not t.fixed_seed:
                t.set_seed(None if seed is None else np.random.SeedSequence([int(seed), DEPTH_NOISE_STREAM]))
        return out


MAX_FRAMES = 64  # frames stacked
MAX_DRONES = 1024  # num_envs
MAX_WORKERS = 64  # num_workers
# DepthNoise's arguments, read from its signature (the transform owns them)
DEPTH_NOISE_KEYS = tuple(k for k in inspect.signature(DepthNoise).parameters if k not in ("in_key", "where"))


def check_image(where: str, image) -> dict:
    """The DepthToImage settings, checked by the transform's own rules (without building one), for a
    config that is read but not built (a checkpoint's): mode, the depth range, size null or [h, w]."""
    check_mapping(where, image, DEFAULT_PIPELINE["image"])
    check_choice(f"{where}.mode", image["mode"], DEPTH_MODES)
    lo, hi = check_depth_range(where, image["min_depth"], image["max_depth"])
    size = check_image_size(f"{where}.size", image["size"])
    return {"mode": image["mode"], "min_depth": lo, "max_depth": hi, "size": None if size is None else list(size)}


def depth_noise(where: str, noise) -> DepthNoise | None:
    """The DepthNoise transform of a config: null or {} (off) or a mapping of its arguments, each checked once,
    by :class:`DepthNoise` itself (its rules, this config's names)."""
    if noise is None or noise is False:
        return None
    check_mapping(where, noise, DEPTH_NOISE_KEYS)
    if not noise:  # {}: off, as it has always been read here
        return None
    return DepthNoise(**dict(noise), where=where)


def check_pipeline(cfg: dict) -> dict:
    """Check the keys of a merged ``make_env`` config besides the transforms' (``ConfigError`` names the key);
    the simulator's keys too. The transforms check theirs as :func:`make_transforms` builds them."""
    w = "make_env"
    if cfg["num_envs"] is not None:
        cfg["num_envs"] = check_number(f"{w}.num_envs", cfg["num_envs"], low=1, high=MAX_DRONES, integer=True)
    cfg["num_workers"] = check_number(f"{w}.num_workers", cfg["num_workers"], low=1, high=MAX_WORKERS, integer=True)
    check_bool(f"{w}.parallel", cfg["parallel"])
    env_config(cfg["sim"])  # the simulator's keys, before any process or world is made
    return cfg


def make_base_env(env_cfg: dict | None = None, num_envs: int | None = None, num_workers: int = 1,
                  parallel: bool = True) -> EnvBase:
    make_one = partial(DroneNavEnv, env_cfg, None if num_envs is None else int(num_envs))
    if num_workers <= 1:
        return make_one()
    batched = ParallelEnv if parallel else SerialEnv
    return batched(num_workers, make_one)


def make_transforms(cfg: dict) -> Compose:
    """DepthNoise (optional), DepthToImage and CatFrames from a ``make_env`` config, each key checked once:
    ``frames`` here, ``image`` by :class:`DepthToImage` and ``depth_noise`` by :class:`DepthNoise` (their rules,
    this config's names)."""
    cfg = merge_config(DEFAULT_PIPELINE, cfg, where="make_env")
    frames = check_number("make_env.frames", cfg["frames"], low=1, high=MAX_FRAMES, integer=True)
    image = check_mapping("make_env.image", cfg["image"], DEFAULT_PIPELINE["image"])
    image = DepthToImage(min_depth=image["min_depth"], max_depth=image["max_depth"], mode=image["mode"],
                         size=image["size"], where="make_env.image")
    noise = depth_noise("make_env.depth_noise", cfg["depth_noise"])
    transforms = [noise] if noise is not None else []
    transforms += [image, CatFrames(N=frames, dim=-3, in_keys=["pixels"])]
    return Compose(*transforms)


def make_env(cfg: dict | None = None) -> TransformedEnv:
    """The default training env: ``pixels`` holds the 6-frame uint8 depth stack [6, H, W].

    ``cfg`` follows ``DEFAULT_PIPELINE``; an unknown key or a bad value raises ``ConfigError``
    naming it (unknown keys: ``UnknownKeyError``, also a ``KeyError``) before anything is built.
    """
    cfg = merge_config(DEFAULT_PIPELINE, cfg, where="make_env")
    transforms = make_transforms(cfg)  # checks frames, image and depth_noise; builds nothing costly
    cfg = check_pipeline(cfg)
    base = make_base_env(cfg["sim"], cfg["num_envs"], int(cfg["num_workers"]), bool(cfg["parallel"]))
    return NavEnv(base, transforms)
