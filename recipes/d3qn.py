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

import hydra
import numpy as np
import torch
from omegaconf import DictConfig
from torchrl.envs import RewardSum

from vertinav.training.builders import make_learner, make_logger, make_loss_fn, make_replay, make_train_env
from vertinav.training.checkpoint import TrainState
from vertinav.training.cli import check_command_line, one_line_errors
from vertinav.training.collectors import READ_KEYS, STORED_KEYS, in_other_process, make_collector, train_env_fn
from vertinav.training.config import validate
from vertinav.training.interrupt import StopRequest
from vertinav.training.learner import gradient_step
from vertinav.training.loop import (Clock, GreedyEvaluation, SaveSchedule, check_loss, crossed, last_line,
                                    log_window, new_window, record_batch)
from vertinav.training.progress import Progress, quiet_library_logs
from vertinav.training.resets import shrink_and_perturb
from vertinav.training.rundir import RunDir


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


def learn(state: TrainState, loss_fn, device, optim_cfg, n: int, max_grad_norm: float, reset_every: int,
          reset_shrink: float):
    """``n`` gradient steps on replay samples (DQNLoss, clipped Adam step, target update), BBF's
    shrink-and-perturb every ``reset_every`` updates; a non-finite loss stops the run."""
    counters = state.counters
    for _ in range(n):
        batch = state.buffer.sample()
        batch = batch if device.type == "cpu" else batch.to(device, non_blocking=True)
        loss = gradient_step(loss_fn, state.optimizer, state.target_updater, batch, max_grad_norm)
        counters["updates"] += 1
        if reset_every and counters["updates"] % reset_every == 0:
            shrink_and_perturb(state.net, reset_shrink)
        check_loss(loss, counters, optim_cfg)
        state.window["loss"].append(float(loss))


def main(cfg: DictConfig):
    with StopRequest() as stop:  # Ctrl-C / SIGTERM: checkpoint after the batch, then return
        validate(cfg)  # ranges and cross-key rules (the schema checked the types), before anything is built
        quiet_library_logs()
        torch.set_num_threads(int(cfg.threads))
        torch.manual_seed(int(cfg.seed))
        np.random.seed(int(cfg.seed))
        random.seed(int(cfg.seed))
        with RunDir(cfg.run_dir) as run:  # locked until the run returns: one writer per run_dir
            # the checkpoint to resume from; refuses a changed config or map, or an unasked overwrite
            return train(cfg, stop, run, run.open(cfg))


def train(cfg: DictConfig, stop: StopRequest, run: RunDir, ckpt: dict | None):
    """Build, resume (``ckpt``) and train into the locked ``run``; returns the counters."""
    seed, device, total = int(cfg.seed), torch.device(cfg.device), int(cfg.collector.total_frames)
    env = make_train_env(cfg.env)  # env, replay buffer and checkpoints stay on the CPU
    env.append_transform(RewardSum())
    # the Q network, its greedy actor, epsilon-greedy exploration, DQNLoss with its target updater, Adam
    net, actor, policy, loss_module, target_updater, optimizer = make_learner(cfg, env, device)
    buffer, n_step = make_replay(cfg.buffer, cfg.optim.batch_size, cfg.loss, cfg.augment)
    term_keys = list(env.observation_spec["reward_terms"].keys())
    state = TrainState(cfg, run, env, net, loss_module, policy[-1], optimizer, target_updater, buffer, n_step,
                       window=new_window(term_keys))
    state.resume(ckpt)  # the learner, counters, metrics window, replay buffer (or checkpoint.init_from's weights)
    loss_fn = make_loss_fn(cfg.loss, loss_module, net)  # DQNLoss, or the same loss from its tensors (loss.impl)
    env.set_seed(state.env_seed(seed))
    counters = state.counters
    if counters["frames"] >= total:
        print(f"run already complete ({counters['frames']} frames)")
        return counters
    # the drones step in other processes (Ray collectors, or the local prefetching one), each with envs of its own
    remote = in_other_process(cfg.collector)
    collector = make_collector(cfg, train_env_fn(cfg.env), policy, env=None if remote else env,
                               frames_done=counters["frames"], seed=seed + counters["frames"] if remote else None,
                               policy_device=device, keys=READ_KEYS, prefetch_state=state.prefetch_state())
    try:  # a failure before the loop ends the collector's processes and actors too (the loop's `finally` after)
        logger = make_logger(cfg.logger, run.path)
        evaluate = GreedyEvaluation(cfg, env, net, actor, device, seed) if cfg.logger.eval_interval else None
        state.resume_rollout(collector, policy, device, remote)  # the drones, the collector, then the RNG states
    except BaseException:
        collector.shutdown()
        raise

    # the loop's settings read once: an OmegaConf lookup costs more than a Python attribute, every batch
    updates = (int(cfg.optim.updates_per_batch), float(cfg.optim.max_grad_norm), int(cfg.optim.reset_interval),
               float(cfg.optim.reset_shrink))
    log_every, eval_every = int(cfg.logger.log_interval), int(cfg.logger.eval_interval)
    progress = Progress(total, counters["frames"], counters["updates"], state.learn_from)
    for note in [*run.notes, *filter(None, [state.describe_resume()])]:
        progress.write(note)
    stop.armed = True
    try:  # the bar ends its line on any exit: an error prints on a line of its own
        clock, saving = Clock(counters), SaveSchedule(cfg.checkpoint, total)
        for data in collector:
            clock.collected()
            before = counters["frames"]
            counters["frames"] += data.numel()
            store(buffer, n_step, data)
            counters["episodes"] += record_batch(state.window, data.reshape(-1), term_keys)
            if counters["frames"] >= state.learn_from and len(buffer):
                learn(state, loss_fn, device, cfg.optim, *updates)
                policy[-1].step(data.numel())
                if remote:
                    collector.update_policy_weights_()  # the remote collectors take them at their interval
            clock.learned()

            frames = counters["frames"]
            if crossed(before, frames, log_every):
                progress.show(log_window(logger, state.window, frames, {
                    "eps": float(policy[-1].eps), "episodes": counters["episodes"], "updates": counters["updates"],
                    **clock.rates(counters)}))
                state.window = {k: [] for k in state.window}
            if evaluate is not None and crossed(before, frames, eval_every):
                progress.set(eval=evaluate(net, logger, frames))
            progress.update(frames, counters["updates"])
            by_frames = saving.by_frames(before, frames)
            if by_frames or saving.by_time() or stop.requested:
                state.save(snapshot=by_frames and cfg.checkpoint.snapshots)  # snapshot: slim weights per interval
                saving.saved()
            if stop.requested:
                break
    finally:  # the collector's processes and actors end with the run, on any exit
        progress.close()
        collector.shutdown()
    print(last_line(stop.requested, counters, clock, run.checkpoint))
    return counters


@hydra.main(config_path="config", config_name="d3qn", version_base="1.3")
def hydra_main(cfg: DictConfig):
    with one_line_errors("d3qn"):  # the library's errors as one line (HYDRA_FULL_ERROR=1: the traceback)
        main(cfg)


if __name__ == "__main__":
    check_command_line(sys.argv[1:])  # unknown recipe or key ("did you mean"), wrong types: before Hydra
    hydra_main()
