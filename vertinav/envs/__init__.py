"""MuJoCo drone worlds as TorchRL and Gymnasium environments."""

from vertinav.envs.config import DEFAULT_ACTIONS, DEFAULT_ENV_CONFIG, ConfigError, env_config
from vertinav.envs.drone_env import DroneNavEnv
from vertinav.envs.factory import DEFAULT_PIPELINE, make_env, make_transforms
from vertinav.envs.maps import MapError, available_maps, load_map
from vertinav.envs.simulator import NavSimulator
from vertinav.envs.transforms import DepthNoise, DepthToImage

__all__ = ["DEFAULT_ACTIONS", "DEFAULT_ENV_CONFIG", "DEFAULT_PIPELINE", "ConfigError", "DepthNoise", "DepthToImage",
           "DroneNavEnv", "MapError", "NavSimulator", "available_maps", "env_config", "load_map", "make_env",
           "make_transforms"]

from vertinav.envs.gym_env import register as _register_gym

_register_gym()
