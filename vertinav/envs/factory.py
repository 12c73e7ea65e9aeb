"""``make_env``: the training env with its observation pipeline composed."""

from __future__ import annotations

from functools import partial

from torchrl.envs import CatFrames, Compose, EnvBase, ParallelEnv, SerialEnv, TransformedEnv

from vertinav.envs.config import (
    MAX_CAMERA_SIDE,
    ConfigError,
    check_bool,
    check_choice,
    check_mapping,
    check_number,
    env_config,
    is_list,
    merge_config,
)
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


MAX_FRAMES = 64  # frames stacked
MAX_DRONES = 1024  # num_envs
MAX_WORKERS = 64  # num_workers
DEPTH_NOISE_KEYS = ("scale_error", "edge_blur", "edge_threshold", "noise_std", "hole_prob", "hole_value", "seed")


def check_image(where: str, image) -> dict:
    """The DepthToImage settings: mode, 0 <= min_depth < max_depth (finite), size null or [h, w] in pixels."""
    check_mapping(where, image, DEFAULT_PIPELINE["image"])
    check_choice(f"{where}.mode", image["mode"], ("scale", "invert"))
    lo = check_number(f"{where}.min_depth", image["min_depth"], low=0.0, high=1000.0, unit="m")
    hi = check_number(f"{where}.max_depth", image["max_depth"], low=0.0, high=1000.0, low_open=True, unit="m")
    if not lo < hi:
        raise ConfigError(f"{where} needs min_depth < max_depth, got {lo:g} and {hi:g}")
    size = image["size"]
    if size is not None:
        if not is_list(size) or len(size) != 2:
            raise ConfigError(f"{where}.size must be null or [height, width], got {size!r:.60}")
        size = [check_number(f"{where}.size[{i}]", v, low=1, high=MAX_CAMERA_SIDE, integer=True, unit="pixels")
                for i, v in enumerate(size)]
    return {"mode": image["mode"], "min_depth": lo, "max_depth": hi, "size": size}


def check_depth_noise(where: str, noise) -> dict | None:
    """DepthNoise arguments: null (off) or a mapping of its known keys, each in range."""
    if noise is None or noise is False:
        return None
    check_mapping(where, noise, DEPTH_NOISE_KEYS)
    out = dict(noise)
    for key, (lo, hi) in {"scale_error": (0.0, 0.99), "edge_threshold": (0.0, 1000.0), "noise_std": (0.0, 10.0),
                          "hole_prob": (0.0, 1.0), "hole_value": (0.0, 1000.0)}.items():
        if key in noise:
            out[key] = check_number(f"{where}.{key}", noise[key], low=lo, high=hi)
    if "edge_blur" in noise:
        blur = out["edge_blur"] = check_number(f"{where}.edge_blur", noise["edge_blur"], low=0, high=101,
                                               integer=True)
        if blur and blur % 2 == 0:
            raise ConfigError(f"{where}.edge_blur must be 0 (off) or odd (an OpenCV kernel size), got {blur}")
    if noise.get("seed") is not None:
        out["seed"] = check_number(f"{where}.seed", noise["seed"], low=0, high=2**63 - 1, integer=True)
    return out


def check_pipeline(cfg: dict) -> dict:
    """Check every key of a merged ``make_env`` config (``ConfigError`` names it); the simulator's keys too."""
    w = "make_env"
    cfg["frames"] = check_number(f"{w}.frames", cfg["frames"], low=1, high=MAX_FRAMES, integer=True)
    cfg["image"] = check_image(f"{w}.image", cfg["image"])
    cfg["depth_noise"] = check_depth_noise(f"{w}.depth_noise", cfg["depth_noise"])
    if cfg["num_envs"] is not None:
        cfg["num_envs"] = check_number(f"{w}.num_envs", cfg["num_envs"], low=1, high=MAX_DRONES, integer=True)
    cfg["num_workers"] = check_number(f"{w}.num_workers", cfg["num_workers"], low=1, high=MAX_WORKERS, integer=True)
    check_bool(f"{w}.parallel", cfg["parallel"])
    env_config(cfg["env"])  # the simulator's keys, before any process or world is made
    return cfg


def make_base_env(env_cfg: dict | None = None, num_envs: int | None = None, num_workers: int = 1,
                  parallel: bool = True) -> EnvBase:
    make_one = partial(DroneNavEnv, env_cfg, None if num_envs is None else int(num_envs))
    if num_workers <= 1:
        return make_one()
    batched = ParallelEnv if parallel else SerialEnv
    return batched(num_workers, make_one)


def make_transforms(cfg: dict) -> Compose:
    """DepthNoise (optional), DepthToImage and CatFrames from a ``make_env`` config (checked first)."""
    cfg = merge_config(DEFAULT_PIPELINE, cfg, where="make_env")
    cfg["frames"] = check_number("make_env.frames", cfg["frames"], low=1, high=MAX_FRAMES, integer=True)
    cfg["image"] = check_image("make_env.image", cfg["image"])
    cfg["depth_noise"] = check_depth_noise("make_env.depth_noise", cfg["depth_noise"])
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

    ``cfg`` follows ``DEFAULT_PIPELINE``; an unknown key or a bad value raises ``ConfigError``
    naming it (unknown keys: ``UnknownKeyError``, also a ``KeyError``) before anything is built.
    """
    cfg = check_pipeline(merge_config(DEFAULT_PIPELINE, cfg, where="make_env"))
    base = make_base_env(cfg["env"], cfg["num_envs"], int(cfg["num_workers"]), bool(cfg["parallel"]))
    return TransformedEnv(base, make_transforms(cfg))
