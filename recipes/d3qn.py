"""Train the D3QN agent (paper §III-B, §IV): ``python recipes/d3qn.py [--config-name baseline] [key=value ...]``.

Reads like TorchRL's sota-implementations/dqn: build env, model, loss, collector
and replay buffer, then alternate collection and gradient steps. Checkpoints are
atomic; a killed run resumes from ``run_dir/checkpoint.pt``.
"""

from __future__ import annotations

import math
import random
import time
from pathlib import Path

import hydra
import numpy as np
import torch
import tqdm
from omegaconf import DictConfig, OmegaConf
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import MultiStepTransform, RewardSum
from torchrl.record.loggers import get_logger

from vertinav.training.builders import make_eval_env, make_exploration, make_loss, make_model, make_train_env
from vertinav.policy import FORMAT, CheckpointError, export_policy, load_checkpoint, save_atomic
from vertinav.training.checkpoint import rng_state, set_rng_state
from vertinav.training.evaluation import fly_greedy
from vertinav.training.learner import gradient_step

STORED_KEYS = ["pixels", "action", ("next", "pixels"), ("next", "reward"), ("next", "done"), ("next", "terminated"),
               ("next", "truncated")]


def load_weights(module: torch.nn.Module, state: dict, what: str, path):
    try:
        module.load_state_dict(state)
    except RuntimeError as err:
        raise CheckpointError(f"checkpoint {path}: {what} does not fit this config: {err}") from err


def main(cfg: DictConfig):
    torch.set_num_threads(int(cfg.threads))
    seed = int(cfg.seed)
    torch.manual_seed(seed)
    np.random.seed(seed)
    random.seed(seed)
    run_dir = Path(cfg.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    ckpt_path = run_dir / "checkpoint.pt"

    env = make_train_env(cfg.env)
    env.append_transform(RewardSum())
    net, actor = make_model(cfg.network, env)
    policy = make_exploration(actor, env, cfg.collector.eps_init, cfg.collector.eps_end, cfg.collector.annealing_frames)
    loss_module, target_updater = make_loss(actor, cfg.loss)
    optimizer = torch.optim.Adam(loss_module.parameters(), lr=cfg.optim.lr)
    # n-step returns: TorchRL's MultiStepTransform on the buffer keeps the last n steps of every
    # drone across collector batches; DQNLoss then discounts by gamma ** steps_to_next_obs.
    n_steps = int(cfg.loss.n_steps)
    n_step = MultiStepTransform(n_steps, float(cfg.loss.gamma)) if n_steps > 1 else None
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(int(cfg.buffer.size)),
                                    batch_size=int(cfg.optim.batch_size))

    counters = {"frames": 0, "updates": 0, "episodes": 0}
    learn_from = int(cfg.collector.init_random_frames)  # frames collected before the first gradient step
    if cfg.checkpoint.init_from:
        load_weights(loss_module, load_checkpoint(cfg.checkpoint.init_from)["loss"], "the loss module",
                     cfg.checkpoint.init_from)
    if cfg.checkpoint.resume and ckpt_path.exists():
        ckpt = load_checkpoint(ckpt_path)
        load_weights(loss_module, ckpt["loss"], "the loss module (online + target network)", ckpt_path)
        load_weights(policy[-1], ckpt["exploration"], "the exploration module", ckpt_path)
        optimizer.load_state_dict(ckpt["optimizer"])
        counters.update(ckpt["counters"])
        set_rng_state(ckpt["rng"])
        if (run_dir / "buffer").exists():
            buffer.loads(run_dir / "buffer")
        else:  # refill the empty buffer (with the current policy) before learning again
            learn_from = counters["frames"] + int(cfg.collector.init_random_frames)
        print(f"resumed from {ckpt_path} at {counters['frames']} frames, {counters['updates']} updates")
    # a resumed run re-seeds the env from its progress, so it is still a function of the seed
    env.set_seed(seed + counters["frames"])

    total = int(cfg.collector.total_frames)
    if counters["frames"] >= total:
        print(f"run already complete ({counters['frames']} frames)")
        return counters
    collector = Collector(env, policy, frames_per_batch=int(cfg.collector.frames_per_batch),
                          total_frames=total - counters["frames"],
                          init_random_frames=max(0, int(cfg.collector.init_random_frames) - counters["frames"]),
                          device="cpu", auto_register_policy_transforms=False)
    logger = get_logger(cfg.logger.backend, logger_name=str(run_dir), experiment_name="logs")
    eval_env = make_eval_env(cfg.env, cfg.logger.eval_map, cfg.logger.eval_max_steps) \
        if cfg.logger.eval_interval else None

    timers = {"collect": 0.0, "learn": 0.0}
    window = {"return": [], "td": [], "loss": []}
    term_keys = list(env.observation_spec["reward_terms"].keys())
    window.update({f"term_{k}": [] for k in term_keys})
    next_log, next_eval, next_ckpt = (counters["frames"] // n * n + n for n in (
        int(cfg.logger.log_interval), int(cfg.logger.eval_interval) or 10**12, int(cfg.checkpoint.interval)))
    bar = tqdm.tqdm(total=total, initial=counters["frames"], unit="frame", dynamic_ncols=True)
    start = dict(counters)  # rates count this process's work only (a resumed run starts mid-way)
    t_last = time.perf_counter()
    for data in collector:
        t0 = time.perf_counter()
        timers["collect"] += t0 - t_last
        counters["frames"] += data.numel()
        bar.update(data.numel())
        stored = data.select(*STORED_KEYS)
        if n_step is not None:  # works along the last (time) dimension of [drones, time]
            stored = n_step.inv(stored if stored.ndim > 1 else stored.unsqueeze(0))
        if stored.numel():
            stored = stored.reshape(-1)
            if "steps_to_next_obs" in stored.keys():  # [N] -> [N, 1], the shape of the reward
                stored["steps_to_next_obs"] = stored["steps_to_next_obs"].reshape(-1, 1)
            buffer.extend(stored)
        data = data.reshape(-1)
        done = data["next", "done"].squeeze(-1)
        counters["episodes"] += int(done.sum())
        window["return"] += data["next", "episode_reward"][done].squeeze(-1).tolist()
        window["td"] += data["next", "travel_distance"][done].squeeze(-1).tolist()
        for k in term_keys:
            window[f"term_{k}"].append(float(data["next", "reward_terms", k].mean()))

        if counters["frames"] >= learn_from:
            for _ in range(int(cfg.optim.updates_per_batch)):
                loss = gradient_step(loss_module, optimizer, target_updater, buffer.sample(),
                                     cfg.optim.max_grad_norm)
                counters["updates"] += 1
                window["loss"].append(float(loss))
            policy[-1].step(data.numel())
        t_last = time.perf_counter()
        timers["learn"] += t_last - t0

        frames = counters["frames"]
        if frames >= next_log:
            next_log += int(cfg.logger.log_interval)
            elapsed = sum(timers.values())
            metrics = {"eps": float(policy[-1].eps), "episodes": counters["episodes"],
                       "updates": counters["updates"],
                       "updates_per_s": (counters["updates"] - start["updates"]) / max(elapsed, 1e-9),
                       "frames_per_s": (frames - start["frames"]) / max(elapsed, 1e-9)}
            for key, values in window.items():
                if values:
                    metrics[{"return": "episode_return", "td": "episode_travel_distance"}.get(key, key)] = \
                        float(np.mean(values))
            for key, value in metrics.items():
                logger.log_scalar(key, value, step=frames)
            bar.set_postfix(ret=f"{metrics.get('episode_return', math.nan):.1f}",
                            td=f"{metrics.get('episode_travel_distance', math.nan):.1f}",
                            eps=f"{metrics['eps']:.2f}", ups=f"{metrics['updates_per_s']:.0f}",
                            ep=counters["episodes"])
            window = {k: [] for k in window}
        if eval_env is not None and frames >= next_eval:
            next_eval += int(cfg.logger.eval_interval)
            trials = fly_greedy(eval_env, actor, int(cfg.logger.eval_episodes), seed=seed + 10**6)
            logger.log_scalar("eval_travel_distance", float(np.mean([t["travel_distance"] for t in trials])), step=frames)
            logger.log_scalar("eval_flight_time", float(np.mean([t["flight_time"] for t in trials])), step=frames)
        if frames >= next_ckpt or frames >= total:
            next_ckpt += int(cfg.checkpoint.interval)
            save_checkpoint(ckpt_path, cfg, net, loss_module, policy, optimizer, counters)
            if cfg.checkpoint.snapshots:  # slim weights per interval, to compare stages of a run afterwards
                export_policy(ckpt_path, run_dir / "snapshots" / f"frames_{frames:07d}.pt")
            if cfg.checkpoint.save_buffer:
                buffer.dumps(run_dir / "buffer")
    bar.close()
    collector.shutdown()
    print(f"done: {counters['frames']} frames, {counters['updates']} updates, {counters['episodes']} episodes; "
          f"collect {timers['collect']:.0f}s, learn {timers['learn']:.0f}s; checkpoint {ckpt_path}")
    return counters


def save_checkpoint(path, cfg, net, loss_module, policy, optimizer, counters):
    save_atomic({
        "format": FORMAT,
        "config": OmegaConf.to_yaml(cfg, resolve=True),
        "model": net.state_dict(),
        "loss": loss_module.state_dict(),
        "exploration": policy[-1].state_dict(),
        "optimizer": optimizer.state_dict(),
        "counters": dict(counters),
        "rng": rng_state(),
    }, path)


@hydra.main(config_path="config", config_name="d3qn", version_base="1.3")
def hydra_main(cfg: DictConfig):
    main(cfg)


if __name__ == "__main__":
    hydra_main()
