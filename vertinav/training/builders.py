"""Builders for the recipes (TorchRL sota style ``make_env`` / ``make_model``)."""

from __future__ import annotations

import torch
from omegaconf import DictConfig, OmegaConf

from vertinav.envs import make_env
from vertinav.modules import make_egreedy, make_q_network, make_qvalue_actor
from vertinav.objectives import make_d3qn_loss


def to_dict(cfg) -> dict:
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)
    return dict(cfg)


def make_train_env(env_cfg) -> torch.nn.Module:
    return make_env(to_dict(env_cfg))


def make_eval_env(env_cfg, map_name: str, max_steps: int):
    """Greedy-evaluation env: same pipeline, another map, ends on real contact only."""
    cfg = to_dict(env_cfg)
    sim = dict(cfg.get("env", {}))
    sim.update(map=map_name, max_steps=int(max_steps), terminate_on_lidar=False, start_indices=None)
    cfg["env"] = sim
    cfg["num_envs"] = None
    cfg["num_workers"] = 1
    return make_env(cfg)


def make_model(net_cfg, env) -> tuple[torch.nn.Module, torch.nn.Module]:
    """(Q network, QValueActor) sized from the env's specs.

    A ``frames`` or ``num_actions`` in ``net_cfg`` that disagrees with the env is
    a ValueError naming both numbers.
    """
    cfg = to_dict(net_cfg)
    pixels = env.observation_spec["pixels"]
    frames, height, width = pixels.shape[-3:]
    n_actions = env.action_spec.space.n
    want_frames = cfg.pop("frames", None)
    if want_frames is not None and int(want_frames) != frames:
        raise ValueError(f"network.frames={want_frames} but the env stacks {frames} frames (env.frames)")
    want_actions = cfg.pop("num_actions", None)
    if want_actions is not None and int(want_actions) != n_actions:
        raise ValueError(f"network.num_actions={want_actions} but the env has {n_actions} actions (env.env.actions)")
    net = make_q_network(cfg, num_actions=n_actions, frames=frames, height=height, width=width)
    actor = make_qvalue_actor(net, env.action_spec)
    return net, actor


def make_exploration(actor, env, eps_init, eps_end, annealing_frames):
    return make_egreedy(actor, env.action_spec, eps_init, eps_end, annealing_frames)


def make_loss(actor, loss_cfg):
    c = to_dict(loss_cfg)
    return make_d3qn_loss(actor, gamma=c["gamma"], tau=c["tau"], target_update=c["target_update"],
                          hard_update_period=c["hard_update_period"], loss_function=c["loss_function"])
