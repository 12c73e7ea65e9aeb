"""Train the D3QN agent (paper §III-B, §IV): ``python recipes/d3qn.py [--config-name baseline] [key=value ...]``.

Reads like TorchRL's sota-implementations/dqn: build env, model, loss, collector and replay
buffer, then alternate collection and gradient steps. Settings are typed and range-checked before
anything is built (``--help`` lists them). A run writes to ``run_dir``; started again, it resumes
from ``run_dir/checkpoint.pt`` exactly where the checkpoint was (docs/training.md), after checking
every value of it against this run and the training maps against their stored hashes. The
``run_dir`` is locked while a run trains there: a second run on it is refused with the first one's
pid. Ctrl-C writes a checkpoint and stops; a failed checkpoint write (a full disk) ends the run with
one line and keeps the previous checkpoint.
"""

from __future__ import annotations

import random
import sys
import time
import warnings

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torchrl.envs import RewardSum

from vertinav.policy import FORMAT, CheckpointError, export_policy, load_checkpoint, save_atomic
from vertinav.training.builders import (make_eval_env, make_learner, make_logger, make_loss_fn, make_model,
                                        make_replay, make_train_env)
from vertinav.training.checkpoint import (TrainingError, check_finite, check_learner_state, check_rollout_state,
                                          checkpoint_write, collector_state, env_state, load_collector_state,
                                          load_env_state, load_multistep_state, load_plain_state, multistep_state,
                                          plain_state, rng_state, set_rng_state, to_cpu)
from vertinav.training.cli import check_command_line, one_line_errors, resume_command
from vertinav.training.collectors import READ_KEYS, STORED_KEYS, make_collector, train_env_fn
from vertinav.training.config import validate
from vertinav.training.evaluation import fly_greedy
from vertinav.training.interrupt import StopRequest
from vertinav.training.learner import gradient_step
from vertinav.training.progress import Progress, quiet_library_logs
from vertinav.training.replay import dump_buffer, load_buffer, prune_dumps
from vertinav.training.resets import shrink_and_perturb
from vertinav.training.rundir import RunDir


def load_weights(module: torch.nn.Module, state: dict, what: str, path):
    try:
        module.load_state_dict(state)
    except RuntimeError as err:  # torch lists every mismatch on its own line: the first one, and how many
        lines = [ln.strip() for ln in str(err).splitlines()[1:] if ln.strip()] or [str(err)]
        more = f" (and {len(lines) - 1} more)" if len(lines) > 1 else ""
        raise CheckpointError(f"checkpoint {path}: {what} does not fit this config: {lines[0]}{more}") from err


def crossed(before: int, now: int, every: int) -> bool:
    """True when a multiple of ``every`` lies in (before, now]: the schedule is a function of the frame count."""
    return every > 0 and now // every > before // every


def store(buffer, n_step, data):
    """A collector batch [drones, time] into the replay buffer, through the n-step transform."""
    stored = data.select(*STORED_KEYS)
    if n_step is not None:  # works along the last (time) dimension of [drones, time]
        stored = n_step.inv(stored if stored.ndim > 1 else stored.unsqueeze(0))
    if stored is not None and stored.numel():
        stored = stored.reshape(-1)
        if "steps_to_next_obs" in stored.keys():  # [N] -> [N, 1], the shape of the reward
            stored["steps_to_next_obs"] = stored["steps_to_next_obs"].reshape(-1, 1)
        buffer.extend(stored)


def main(cfg: DictConfig):
    with StopRequest() as stop:  # Ctrl-C / SIGTERM: checkpoint after the batch, then return
        return train(cfg, stop)


def train(cfg: DictConfig, stop: StopRequest):
    validate(cfg)  # ranges and cross-key rules (the schema checked the types), before anything is built
    quiet_library_logs()
    torch.set_num_threads(int(cfg.threads))
    seed = int(cfg.seed)
    torch.manual_seed(seed)
    np.random.seed(seed)
    random.seed(seed)
    with RunDir(cfg.run_dir) as run:  # locked until the run returns: one writer per run_dir
        # the checkpoint to resume from; refuses a changed config or map, or an unasked overwrite
        ckpt = run.open(cfg)
        return run_training(cfg, stop, run, ckpt, seed)


def run_training(cfg: DictConfig, stop: StopRequest, run: RunDir, ckpt: dict | None, seed: int):
    """Build, resume (``ckpt``) and train into the locked ``run``; returns the counters."""
    env = make_train_env(cfg.env)
    env.append_transform(RewardSum())
    device = torch.device(cfg.device)  # the learner and inference; env, replay buffer and checkpoints stay on the CPU
    # the Q network, its greedy actor, epsilon-greedy exploration, DQNLoss with its target updater, Adam
    net, actor, policy, loss_module, target_updater, optimizer = make_learner(cfg, env, device)
    buffer, n_step = make_replay(cfg.buffer, cfg.optim.batch_size, cfg.loss, cfg.augment)

    counters = {"frames": 0, "updates": 0, "episodes": 0}
    learn_from = int(cfg.collector.init_random_frames)  # frames collected before the first gradient step
    reset_every = int(cfg.optim.reset_interval)
    term_keys = list(env.observation_spec["reward_terms"].keys())
    window = {k: [] for k in ["return", "td", "loss", *(f"term_{k}" for k in term_keys)]}
    if ckpt is None and cfg.checkpoint.init_from:  # fine-tuning: another run's weights, a fresh run otherwise
        src = load_checkpoint(cfg.checkpoint.init_from)
        if "loss" in src:
            load_weights(loss_module, src["loss"], "the loss module", cfg.checkpoint.init_from)
        else:  # a slim policy file: the online network; the target starts as its copy
            load_weights(net, src["model"], "the network", cfg.checkpoint.init_from)
            with warnings.catch_warnings():  # TorchRL warns that the updater was initialised: copy again, on purpose
                warnings.simplefilter("ignore", UserWarning)
                target_updater.init_()
        check_finite(loss_module, f"checkpoint {cfg.checkpoint.init_from}")
    if ckpt is not None:  # every value checked against what consumes it, then loaded
        check_learner_state(ckpt, run.checkpoint, net=net, loss_module=loss_module, exploration=policy[-1],
                            optimizer=optimizer, target_updater=target_updater, window=window)
        load_weights(loss_module, ckpt["loss"], "the loss module (online + target network)", run.checkpoint)
        load_weights(policy[-1], ckpt["exploration"], "the exploration module", run.checkpoint)
        optimizer.load_state_dict(ckpt["optimizer"])
        load_plain_state(target_updater, ckpt.get("target_updater", {}))
        counters.update(ckpt["counters"])
        window = ckpt.get("window", window)
        if ckpt.get("buffer"):  # only a dump this checkpoint names, checked against its hashes
            load_buffer(buffer, run.path, ckpt["buffer"])
        else:  # refill the empty buffer (with the current policy) before learning again
            learn_from = counters["frames"] + int(cfg.collector.init_random_frames)
    loss_fn = make_loss_fn(cfg.loss, loss_module, net)  # DQNLoss, or the same loss from its tensors (loss.impl)
    # a resume without the drones' states re-seeds the env from its progress (still a function of the seed)
    env.set_seed(seed if ckpt is None or ckpt.get("env") else seed + counters["frames"])

    total = int(cfg.collector.total_frames)
    if counters["frames"] >= total:
        print(f"run already complete ({counters['frames']} frames)")
        return counters
    remote = cfg.collector.backend == "ray"  # remote collectors, each with envs of its own (docs/scale-out.md)
    collector = make_collector(cfg, train_env_fn(cfg.env), policy, env=None if remote else env,
                               frames_done=counters["frames"], seed=seed + counters["frames"] if remote else None,
                               policy_device=device, keys=READ_KEYS)
    if not remote and ckpt is not None and ckpt.get("env") is not None:  # the drones, frame stacks, n-step window
        check_rollout_state(ckpt, run.checkpoint, env=env, collector=collector, n_step=n_step, policy=policy,
                            device=device)
        load_env_state(env, ckpt["env"])
        load_collector_state(collector, ckpt["collector"])
        load_multistep_state(n_step, ckpt.get("n_step"))
    logger = make_logger(cfg.logger, run.path)
    eval_env = make_eval_env(cfg.env, cfg.logger.eval_map, cfg.logger.eval_max_steps, int(cfg.logger.eval_episodes)) \
        if cfg.logger.eval_interval else None
    # greedy evaluations fly on the CPU: off the CPU, a CPU copy of the network takes the weights before each one
    eval_net, eval_actor = (net, actor) if device.type == "cpu" or eval_env is None else make_model(cfg.network, env)
    if ckpt is not None:
        set_rng_state(ckpt["rng"])  # last: building the collector draws from torch's generator

    def save(frames: int):
        check_finite(loss_module, f"weights at {frames} frames (nothing written)")
        with checkpoint_write(run.checkpoint):  # a full disk: one line, the previous checkpoint kept
            write(frames)

    def write(frames: int):
        dump = dump_buffer(buffer, run.path, frames) if cfg.checkpoint.save_buffer else None
        save_atomic({
            "format": FORMAT,
            "config": OmegaConf.to_yaml(cfg, resolve=True),
            "model": to_cpu(net.state_dict()),  # learner state on the CPU, whatever device trained it
            "loss": to_cpu(loss_module.state_dict()),
            "exploration": to_cpu(policy[-1].state_dict()),
            "optimizer": to_cpu(optimizer.state_dict()),
            "target_updater": plain_state(target_updater),
            "counters": dict(counters),
            "rng": rng_state(),
            "env": None if remote else env_state(env),  # None for env.num_workers > 1 or remote collectors
            "collector": None if remote else collector_state(collector),
            "n_step": multistep_state(n_step),
            "window": window,
            "buffer": dump,
            "maps": run.maps,  # the training maps' content hashes: a resume refuses a changed map file
        }, run.checkpoint)
        prune_dumps(run.path, keep=dump and dump["dir"])  # the dumps older checkpoints named

    timers = {"collect": 0.0, "learn": 0.0}
    # the loop's settings read once: an OmegaConf lookup costs more than a Python attribute, every batch
    updates_per_batch, max_grad_norm = int(cfg.optim.updates_per_batch), float(cfg.optim.max_grad_norm)
    log_every, eval_every = int(cfg.logger.log_interval), int(cfg.logger.eval_interval)
    save_every, save_seconds = int(cfg.checkpoint.interval), 60.0 * float(cfg.checkpoint.interval_minutes)
    progress = Progress(total, counters["frames"], counters["updates"], learn_from)
    for note in run.notes:
        progress.write(note)
    if ckpt is not None:
        how = ("exactly" if ckpt.get("env") else "new episodes: the drones of env.num_workers > 1 are not saved") \
            if ckpt.get("buffer") else f"the replay buffer refills until {learn_from} frames"
        progress.write(f"resumed from {run.checkpoint} at {counters['frames']} frames, "
                       f"{counters['updates']} updates ({how})")
    start = dict(counters)  # rates count this process's work only (a resumed run starts mid-way)
    stop.armed = True
    try:  # the bar ends its line on any exit: an error prints on a line of its own
        t_last = last_save = time.perf_counter()
        for data in collector:
            t0 = time.perf_counter()
            timers["collect"] += t0 - t_last
            before = counters["frames"]
            counters["frames"] += data.numel()
            store(buffer, n_step, data)
            data = data.reshape(-1)
            done = data["next", "done"].squeeze(-1)
            counters["episodes"] += int(done.sum())
            window["return"] += data["next", "episode_reward"][done].squeeze(-1).tolist()
            window["td"] += data["next", "travel_distance"][done].squeeze(-1).tolist()
            for k in term_keys:
                window[f"term_{k}"].append(float(data["next", "reward_terms", k].mean()))

            if counters["frames"] >= learn_from and len(buffer):
                for _ in range(updates_per_batch):
                    batch = buffer.sample()
                    batch = batch if device.type == "cpu" else batch.to(device, non_blocking=True)
                    loss = gradient_step(loss_fn, optimizer, target_updater, batch, max_grad_norm)
                    counters["updates"] += 1
                    if reset_every and counters["updates"] % reset_every == 0:  # BBF's shrink-and-perturb
                        shrink_and_perturb(net, float(cfg.optim.reset_shrink))
                    if not torch.isfinite(loss):
                        raise TrainingError(
                            f"non-finite loss ({float(loss)}) at update {counters['updates']}, {counters['frames']} "
                            f"frames: stopped before writing anything (the last checkpoint stays); lower optim.lr "
                            f"({cfg.optim.lr}) or optim.max_grad_norm ({cfg.optim.max_grad_norm})")
                    window["loss"].append(float(loss))
                policy[-1].step(data.numel())
                if remote:
                    collector.update_policy_weights_()  # the remote collectors take them at their interval
            t_last = time.perf_counter()
            timers["learn"] += t_last - t0

            frames = counters["frames"]
            if crossed(before, frames, log_every):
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
                progress.set(eps=f"{metrics['eps']:.2f}")
                if "episode_return" in metrics:  # episodes ended in this window
                    progress.set(ret=f"{metrics['episode_return']:.1f}",
                                 td=f"{metrics['episode_travel_distance']:.1f} m")
                window = {k: [] for k in window}
            if eval_env is not None and crossed(before, frames, eval_every):
                if eval_net is not net:
                    eval_net.load_state_dict(net.state_dict())
                trials = fly_greedy(eval_env, eval_actor, int(cfg.logger.eval_episodes), seed=seed + 10**6)
                eval_td = float(np.mean([t["travel_distance"] for t in trials]))
                logger.log_scalar("eval_travel_distance", eval_td, step=frames)
                logger.log_scalar("eval_flight_time", float(np.mean([t["flight_time"] for t in trials])), step=frames)
                progress.set(eval=f"{cfg.logger.eval_map} {eval_td:.1f} m @ {frames}")
            progress.update(frames, counters["updates"])

            by_frames = crossed(before, frames, save_every) or frames >= total
            by_time = time.perf_counter() - last_save >= save_seconds
            if by_frames or by_time or stop.requested:
                save(frames)
                last_save = time.perf_counter()
                if by_frames and cfg.checkpoint.snapshots:  # slim weights per interval, to compare stages of a run
                    with checkpoint_write(run.snapshots / f"frames_{frames:07d}.pt"):
                        export_policy(run.checkpoint, run.snapshots / f"frames_{frames:07d}.pt")
            if stop.requested:
                break
    finally:
        progress.close()
    collector.shutdown()
    if stop.requested:
        print(f"{stop.requested}: stopped at {counters['frames']} frames; checkpoint {run.checkpoint}; "
              f"resume with: {resume_command()}")
    else:
        print(f"done: {counters['frames']} frames, {counters['updates']} updates, {counters['episodes']} episodes; "
              f"collect {timers['collect']:.1f}s, learn {timers['learn']:.1f}s; checkpoint {run.checkpoint}")
    return counters


@hydra.main(config_path="config", config_name="d3qn", version_base="1.3")
def hydra_main(cfg: DictConfig):
    with one_line_errors("d3qn"):  # the library's errors as one line (HYDRA_FULL_ERROR=1: the traceback)
        main(cfg)


if __name__ == "__main__":
    check_command_line(sys.argv[1:])  # unknown recipe or key ("did you mean"), wrong types: before Hydra
    hydra_main()
