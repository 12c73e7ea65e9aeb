"""Builders for the recipes (TorchRL sota style ``make_env`` / ``make_model``).

An env that cannot be built from its config (unknown key, bad value, bad map) is a
:class:`~vertinav.training.config.ConfigError` naming the config section.
"""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import MultiStepTransform
from torchrl.record.loggers import get_logger

from vertinav.envs import make_env
from vertinav.modules import make_egreedy, make_q_network, make_qvalue_actor
from vertinav.objectives import make_d3qn_loss
from vertinav.objectives.direct import LOSS_IMPLS, DirectDQNLoss
from vertinav.training.augment import RandomShift
from vertinav.training.errors import ConfigError


def to_dict(cfg) -> dict:
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)
    return dict(cfg)


def _build_env(cfg: dict, where: str):
    try:
        return make_env(cfg)
    except (KeyError, ValueError, TypeError) as err:  # MapError is a ValueError
        text = err.args[0] if isinstance(err, KeyError) and err.args else str(err)
        raise ConfigError(f"{where}: {text}") from err


def make_train_env(env_cfg) -> torch.nn.Module:
    return _build_env(to_dict(env_cfg), "env")


def make_eval_env(env_cfg, map_name: str, max_steps: int, trials: int = 1):
    """Greedy-evaluation env: the training pipeline on another map, one drone per trial, trial i from
    the map's start pose i mod n (the evaluation protocol's rule); ends on real contact only."""
    from vertinav.eval.protocol import assign_trial_starts

    cfg = to_dict(env_cfg)
    sim = dict(cfg.get("sim", {}))
    sim.update(map=map_name, max_steps=int(max_steps), terminate_on_lidar=False, start_indices=None)
    cfg["sim"] = sim
    cfg["num_envs"] = int(trials)
    cfg["num_workers"] = 1
    env = _build_env(cfg, f"logger.eval_map={map_name!r}")
    assign_trial_starts(env, map_name, int(trials))
    return env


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
        raise ValueError(f"network.num_actions={want_actions} but the env has {n_actions} actions (env.sim.actions)")
    net = make_q_network(cfg, num_actions=n_actions, frames=frames, height=height, width=width)
    actor = make_qvalue_actor(net, env.action_spec)
    return net, actor


def make_exploration(actor, env, eps_init, eps_end, annealing_frames):
    return make_egreedy(actor, env.action_spec, eps_init, eps_end, annealing_frames)


def make_policy(cfg, env):
    """``(net, actor, exploration policy)`` of a recipe config for ``env``: the network and the
    epsilon-greedy policy the recipe collects with."""
    net, actor = make_model(cfg.network, env)
    c = cfg.collector
    return net, actor, make_exploration(actor, env, c.eps_init, c.eps_end, c.annealing_frames)


def make_loss(actor, loss_cfg):
    c = to_dict(loss_cfg)
    return make_d3qn_loss(actor, gamma=c["gamma"], tau=c["tau"], target_update=c["target_update"],
                          hard_update_period=c["hard_update_period"], loss_function=c["loss_function"])


def make_loss_fn(loss_cfg, loss_module, net):
    """What the learner calls for the loss: ``loss_module`` itself (``loss.impl=torchrl``, TorchRL's
    ``DQNLoss``) or :class:`~vertinav.objectives.direct.DirectDQNLoss` over its parameters
    (``loss.impl=direct``: the same loss to float rounding, fewer calls). Either way the parameters, the
    target updater, the optimiser and the checkpoints are ``loss_module``'s."""
    impl = str(to_dict(loss_cfg).get("impl", "torchrl"))
    if impl == "torchrl":
        return loss_module
    if impl == "direct":
        return DirectDQNLoss(loss_module, net)
    raise ValueError(f"loss.impl={impl!r}: must be one of {', '.join(LOSS_IMPLS)}")


def make_optimizer(loss_module, optim_cfg) -> torch.optim.Adam:
    """Adam over the loss module's trainable (online network) parameters, ``optim.lr``.

    ``fused=True``: one kernel updates every parameter (torch's fused Adam, on CPU and CUDA) instead
    of a Python loop of ~10 element-wise calls per tensor; the same algorithm, equal to the loop to
    float rounding (tests/test_learner_options.py). The loop took 2.8 ms of a 29.6 ms update of the
    default network (docs/training.md, "Throughput").
    """
    return torch.optim.Adam(loss_module.parameters(), lr=float(optim_cfg.lr), fused=True)


def make_learner(cfg, env, device: torch.device | str = "cpu"):
    """Everything that learns, on ``device``: ``(net, actor, policy, loss_module, target_updater, optimizer)``.

    The recipe's network and epsilon-greedy policy (:func:`make_policy`), moved to ``device`` before the
    loss copies its target network from them; the loss module and its buffers on ``device`` too (the
    online parameters keep their identity); Adam over them (:func:`make_optimizer`).
    """
    net, actor, policy = make_policy(cfg, env)
    policy.to(device)
    loss_module, target_updater = make_loss(actor, cfg.loss)
    loss_module.to(device)
    return net, actor, policy, loss_module, target_updater, make_optimizer(loss_module, cfg.optim)


def make_replay(buffer_cfg, batch_size: int, loss_cfg, augment_cfg=None):
    """Uniform replay (``LazyTensorStorage``) and, for ``loss.n_steps > 1``, TorchRL's ``MultiStepTransform``.

    The n-step transform keeps the last n steps of every drone across collector batches; DQNLoss
    then discounts by ``gamma ** steps_to_next_obs``. With ``augment.random_shift > 0`` every
    sampled batch goes through DrQ's :class:`~vertinav.training.augment.RandomShift`.
    """
    pad = int(augment_cfg.random_shift) if augment_cfg is not None else 0
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(int(buffer_cfg.size)), batch_size=int(batch_size),
                                    transform=RandomShift(pad) if pad else None)
    n_steps = int(loss_cfg.n_steps)
    n_step = MultiStepTransform(n_steps, float(loss_cfg.gamma)) if n_steps > 1 else None
    return buffer, n_step


def make_logger(logger_cfg, run_dir):
    """TorchRL's CSV (or TensorBoard) logger under ``run_dir/logs``, without its empty texts/videos folders."""
    logger = get_logger(logger_cfg.backend, logger_name=str(run_dir), experiment_name="logs")
    for empty in ("texts", "videos"):
        folder = Path(run_dir) / "logs" / empty
        if folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()  # the logger makes it again before writing a text or a video
    return logger
