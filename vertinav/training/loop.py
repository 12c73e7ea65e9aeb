"""The training loop's bookkeeping, kept out of ``recipes/d3qn.py`` so that its loop reads at a glance.

The metrics window (episode returns and travel distances, losses, reward terms between two log
lines; it is saved in the checkpoint), the schedules (a multiple of an interval crossed by the frame
count; a checkpoint by frames or by wall time), the clock of collection and learning time, the
periodic greedy evaluation and the run's last line.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from vertinav.errors import TrainingError

# the metrics window's keys as the logger names them
LOGGED_AS = {"return": "episode_return", "td": "episode_travel_distance"}


def crossed(before: int, now: int, every: int) -> bool:
    """True when a multiple of ``every`` lies in (before, now]: the schedule is a function of the frame count."""
    return every > 0 and now // every > before // every


# -------------------------------------------------------------------------------- metrics window
def new_window(term_keys) -> dict[str, list]:
    """An empty metrics window: episode returns, travel distances, losses and each reward term's mean."""
    return {k: [] for k in ["return", "td", "loss", *(f"term_{k}" for k in term_keys)]}


def record_batch(window: dict, data, term_keys) -> int:
    """The episodes that ended in a flat collector batch, and its reward terms, into ``window``;
    returns how many episodes ended."""
    done = data["next", "done"].squeeze(-1)
    window["return"] += data["next", "episode_reward"][done].squeeze(-1).tolist()
    window["td"] += data["next", "travel_distance"][done].squeeze(-1).tolist()
    for k in term_keys:
        window[f"term_{k}"].append(float(data["next", "reward_terms", k].mean()))
    return int(done.sum())


def log_window(logger, window: dict, frames: int, scalars: dict) -> dict:
    """Log ``scalars`` and the means of the window's non-empty entries at ``frames``; returns what was logged."""
    metrics = dict(scalars)
    for key, values in window.items():
        if values:
            metrics[LOGGED_AS.get(key, key)] = float(np.mean(values))
    for key, value in metrics.items():
        logger.log_scalar(key, value, step=frames)
    return metrics


def check_loss(loss: torch.Tensor, counters: dict, optim_cfg):
    """A non-finite loss stops the run before anything is written (the last checkpoint stays)."""
    if not torch.isfinite(loss):
        raise TrainingError(
            f"non-finite loss ({float(loss)}) at update {counters['updates']}, {counters['frames']} "
            f"frames: stopped before writing anything (the last checkpoint stays); lower optim.lr "
            f"({optim_cfg.lr}) or optim.max_grad_norm ({optim_cfg.max_grad_norm})")


# ------------------------------------------------------------------------------------ schedules
class Clock:
    """Collection and learning time of this process, and its rates (a resumed run starts mid-way)."""

    def __init__(self, counters: dict):
        self.start = dict(counters)
        self.collect = self.learn = 0.0
        self.t_last = self.t0 = time.perf_counter()

    def collected(self):
        self.t0 = time.perf_counter()
        self.collect += self.t0 - self.t_last

    def learned(self):
        self.t_last = time.perf_counter()
        self.learn += self.t_last - self.t0

    def rates(self, counters: dict) -> dict:
        elapsed = max(self.collect + self.learn, 1e-9)
        return {"updates_per_s": (counters["updates"] - self.start["updates"]) / elapsed,
                "frames_per_s": (counters["frames"] - self.start["frames"]) / elapsed}


class SaveSchedule:
    """A checkpoint every ``checkpoint.interval`` frames, every ``checkpoint.interval_minutes``, at the end."""

    def __init__(self, checkpoint_cfg, total: int):
        self.every, self.seconds = int(checkpoint_cfg.interval), 60.0 * float(checkpoint_cfg.interval_minutes)
        self.total = total
        self.last = time.perf_counter()

    def by_frames(self, before: int, frames: int) -> bool:
        return crossed(before, frames, self.every) or frames >= self.total

    def by_time(self) -> bool:
        return time.perf_counter() - self.last >= self.seconds

    def saved(self):
        self.last = time.perf_counter()


# ------------------------------------------------------------------------------------ evaluation
class GreedyEvaluation:
    """Greedy flights on ``logger.eval_map`` at ``logger.eval_interval``; they fly on the CPU: off the CPU,
    a CPU copy of the network takes the weights before each one."""

    def __init__(self, cfg, env, net, actor, device: torch.device, seed: int):
        from vertinav.training.builders import make_eval_env, make_model

        lc = cfg.logger
        self.map, self.trials, self.seed = lc.eval_map, int(lc.eval_episodes), seed + 10**6
        self.env = make_eval_env(cfg.env, lc.eval_map, lc.eval_max_steps, self.trials)
        self.net, self.actor = (net, actor) if device.type == "cpu" else make_model(cfg.network, env)

    def __call__(self, net, logger, frames: int) -> str:
        """Fly, log the mean travel distance and flight time; returns the progress bar's text."""
        from vertinav.training.evaluation import fly_greedy

        if self.net is not net:
            self.net.load_state_dict(net.state_dict())
        trials = fly_greedy(self.env, self.actor, self.trials, seed=self.seed)
        td = float(np.mean([t["travel_distance"] for t in trials]))
        logger.log_scalar("eval_travel_distance", td, step=frames)
        logger.log_scalar("eval_flight_time", float(np.mean([t["flight_time"] for t in trials])), step=frames)
        return f"{self.map} {td:.1f} m @ {frames}"


# ---------------------------------------------------------------------------------- the last line
def last_line(stopped: str | None, counters: dict, clock: Clock, checkpoint) -> str:
    """How the run ended: stopped by a signal (with the command that resumes it), or done."""
    if stopped:
        from vertinav.training.cli import resume_command

        return (f"{stopped}: stopped at {counters['frames']} frames; checkpoint {checkpoint}; "
                f"resume with: {resume_command()}")
    return (f"done: {counters['frames']} frames, {counters['updates']} updates, {counters['episodes']} episodes; "
            f"collect {clock.collect:.1f}s, learn {clock.learn:.1f}s; checkpoint {checkpoint}")
