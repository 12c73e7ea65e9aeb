"""Training checkpoints: :class:`TrainState`, what a run saves and restores, and the atomic write.

A checkpoint is the policy file of :mod:`vertinav.policy` (atomic ``save_atomic``, ``weights_only``
``load_checkpoint``, a content hash) with the training state added: target network, optimizer,
exploration, target updater, counters, the RNG states (torch, numpy, python), the collector's rollout
state, the state of every simulated drone, the n-step window of the replay pipeline, the metrics
window of the logger, the record of a buffer dump and the training maps' hashes (format
``vertinav-d3qn-1``: the keys of :meth:`TrainState.state_dict`). Nothing is pickled beyond what
``torch.load(weights_only=True)`` accepts: tensors, numbers, strings, lists and dicts.

The pieces live apart: :mod:`vertinav.training.state` turns RNGs, drones and the collector into
tensors and back, :mod:`vertinav.training.resume_checks` checks every stored value against this run
before anything is loaded, :mod:`vertinav.training.rundir` hashes the maps; their public names are
importable from here as well.
"""

from __future__ import annotations

import contextlib
import warnings
from dataclasses import dataclass, field
from typing import Any

import torch

from vertinav.errors import TrainingError, describe_os_error
from vertinav.training.local_prefetch import LocalPrefetchCollector
from vertinav.policy import FORMAT, CheckpointError, export_policy, load_checkpoint, save_atomic
from vertinav.training.replay import dump_buffer, load_buffer, prune_dumps
# what a checkpoint holds, and the checks before a resume loads it (imported from here too)
from vertinav.training.resume_checks import (COUNTERS, MAX_COUNT, check_counters, check_learner_state,  # noqa: F401
                                             check_held_n_step, check_like, check_plain_state, check_rng_state,
                                             check_rollout_state)
from vertinav.training.rundir import changed_maps, map_file, map_hashes  # noqa: F401
from vertinav.training.state import (collector_state, env_state, load_collector_state, load_env_state,  # noqa: F401
                                     load_multistep_state, load_plain_state, load_simulator_state, multistep_state,
                                     plain_state, rng_state, set_rng_state, simulator_state, to_cpu)


# ------------------------------------------------------------------- the local prefetching collector
def load_process_rollout(collector, policy, state: dict, path: str = ""):
    """Runs in the local prefetching collector's process (:class:`LocalPrefetchCollector`): a checkpoint's drones,
    carrier and frame stacks, RNG states and weights of that process into its freshly built collector and policy,
    each part checked
    against it first (the same drones, worlds, keys, dtypes and shapes); the RNG states last (the check draws)."""
    from vertinav.training.resume_checks import _error

    if not isinstance(state, dict) or state.get("env") is None or set(state) != {"env", "collector", "rng", "policy"}:
        raise _error(path, "prefetch.process", "not a collector process's drones, carrier, RNG states and weights")
    check_like(state["policy"], dict(policy.state_dict()), "prefetch.process.policy", path)
    check_rollout_state({"env": state["env"], "collector": state["collector"]}, path, env=collector.env,
                        collector=collector, n_step=None, policy=policy)
    check_rng_state(state["rng"], path)
    policy.load_state_dict(state["policy"])
    load_env_state(collector.env, state["env"])
    load_collector_state(collector, state["collector"])
    set_rng_state(state["rng"])


# ----------------------------------------------------------------------------------- finiteness
def check_finite(module: torch.nn.Module, what: str):
    """A :class:`TrainingError` naming the first parameter or buffer that holds NaN or inf."""
    for name, tensor in [*module.named_parameters(), *module.named_buffers()]:
        if tensor.is_floating_point() and not torch.isfinite(tensor).all():
            raise TrainingError(f"{what}: {name} holds NaN or inf values")


# ------------------------------------------------------------------------------------- writing
def describe_write_error(err: BaseException, path) -> str:
    """Why writing ``path`` failed, in a few words: the OS error, or torch's writer with the free space left."""
    import shutil
    from pathlib import Path

    if isinstance(err, OSError):
        return describe_os_error(err)
    first = (str(err).strip().splitlines() or [type(err).__name__])[0]
    first = first[:160] + ("..." if len(first) > 160 else "")
    try:
        free = shutil.disk_usage(Path(path).parent).free
        room = f"; {free} bytes free on its file system" + (" (the disk is full?)" if free < (64 << 20) else "")
    except OSError:
        room = ""
    return f"torch's writer failed ({first}){room}"


@contextlib.contextmanager
def checkpoint_write(path):
    """Around writing a checkpoint: a failed write (full disk, read-only or vanished folder, torch's writer)
    becomes a :class:`TrainingError` naming the file and the cause. The write is atomic
    (:func:`vertinav.policy.save_atomic`): the previous checkpoint, if any, is left as it was."""
    from pathlib import Path

    from vertinav.policy import CheckpointError

    try:
        yield
    except (TrainingError, CheckpointError):
        raise
    except (OSError, RuntimeError) as err:
        kept = "the previous checkpoint is unchanged" if Path(path).exists() else "no checkpoint was written"
        raise TrainingError(f"could not write checkpoint {path}: {describe_write_error(err, path)}; {kept} "
                            "(make room or fix the folder, then run the same command again to resume)") from err


# ------------------------------------------------------------------------------ the training state
def load_weights(module: torch.nn.Module, state: dict, what: str, path):
    """``module.load_state_dict(state)``; a mismatch is a :class:`CheckpointError` naming the first one."""
    try:
        module.load_state_dict(state)
    except RuntimeError as err:  # torch lists every mismatch on its own line: the first one, and how many
        lines = [ln.strip() for ln in str(err).splitlines()[1:] if ln.strip()] or [str(err)]
        more = f" (and {len(lines) - 1} more)" if len(lines) > 1 else ""
        raise CheckpointError(f"checkpoint {path}: {what} does not fit this config: {lines[0]}{more}") from err


@dataclass
class TrainState:
    """What a training run saves and restores: one object, one :meth:`save`, one :meth:`resume`.

    It holds the learner (online and target network in ``loss_module``, the exploration module,
    Adam, the target updater), the replay buffer and its n-step window, the env and the collector
    (the drones and the rollout), the counters, the logger's metrics window, and where the run
    writes (``run``: a :class:`~vertinav.training.rundir.RunDir`). The checkpoint file keeps its
    format (``vertinav.policy.FORMAT``, the keys of :meth:`state_dict`).

    TorchRL's collector resets the env and takes the policy's weights when it is built, so a resume
    comes in two steps around building it: :meth:`resume` (the learner, counters, window, buffer)
    before, :meth:`resume_rollout` (drones, carrier, n-step window, then the RNG states) after.
    """

    cfg: Any
    run: Any
    env: Any
    net: torch.nn.Module
    loss_module: torch.nn.Module
    exploration: torch.nn.Module
    optimizer: torch.optim.Optimizer
    target_updater: Any
    buffer: Any
    n_step: Any
    window: dict
    counters: dict = field(default_factory=lambda: dict.fromkeys(COUNTERS, 0))
    collector: Any = None
    remote: bool = False  # collectors in other processes: the drones' state is not saved
    ckpt: dict | None = None
    learn_from: int = -1  # frames collected before the first gradient step
    _prefetch: dict | None = None  # prefetch_state's, once checked

    def __post_init__(self):
        if self.learn_from < 0:
            self.learn_from = int(self.cfg.collector.init_random_frames)

    # ------------------------------------------------------------------------------- resuming
    def resume(self, ckpt: dict | None):
        """The learner's part of ``ckpt`` (``RunDir.open``'s), each value checked before it is loaded;
        ``None``: a fresh run, from ``checkpoint.init_from``'s weights if it names a file."""
        self.ckpt = ckpt
        if ckpt is None:
            if self.cfg.checkpoint.init_from:
                self._init_from(self.cfg.checkpoint.init_from)
            return
        path = self.run.checkpoint
        check_learner_state(ckpt, path, net=self.net, loss_module=self.loss_module, exploration=self.exploration,
                            optimizer=self.optimizer, target_updater=self.target_updater, window=self.window)
        load_weights(self.loss_module, ckpt["loss"], "the loss module (online + target network)", path)
        load_weights(self.exploration, ckpt["exploration"], "the exploration module", path)
        self.optimizer.load_state_dict(ckpt["optimizer"])
        load_plain_state(self.target_updater, ckpt.get("target_updater", {}))
        self.counters.update(ckpt["counters"])
        self.window = ckpt.get("window", self.window)
        if ckpt.get("buffer"):  # only a dump this checkpoint names, checked against its hashes
            load_buffer(self.buffer, self.run.path, ckpt["buffer"])
        else:  # refill the empty buffer (with the current policy) before learning again
            self.learn_from = self.counters["frames"] + int(self.cfg.collector.init_random_frames)

    def _init_from(self, path):
        """Fine-tuning: another run's weights (a training checkpoint's loss module, or a slim policy file's
        online network, the target its copy); everything else starts fresh."""
        src = load_checkpoint(path)
        if "loss" in src:
            load_weights(self.loss_module, src["loss"], "the loss module", path)
        else:
            load_weights(self.net, src["model"], "the network", path)
            with warnings.catch_warnings():  # TorchRL warns that the updater was initialised: copy again, on purpose
                warnings.simplefilter("ignore", UserWarning)
                self.target_updater.init_()
        check_finite(self.loss_module, f"checkpoint {path}")

    def env_seed(self, seed: int) -> int:
        """The train env's seed: a resume without the drones' states re-seeds it from its progress."""
        return seed if self.ckpt is None or self.ckpt.get("env") else seed + self.counters["frames"]

    def resume_rollout(self, collector, policy, device, remote: bool):
        """After the collector is built (and before the loop): the drones, the collector's carrier and
        frame stacks and the n-step window of the checkpoint, then its RNG states (last: building the
        collector and the evaluation model draws from torch's generator)."""
        self.collector, self.remote = collector, remote
        ckpt = self.ckpt
        if ckpt is None:
            return
        if not remote and ckpt.get("env") is not None:
            check_rollout_state(ckpt, self.run.checkpoint, env=self.env, collector=collector, n_step=self.n_step,
                                policy=policy, device=device)
            load_env_state(self.env, ckpt["env"])
            load_collector_state(collector, ckpt["collector"])
            load_multistep_state(self.n_step, ckpt.get("n_step"))
        elif self.prefetch_state() is not None and collector._held is not None:
            # the drones resumed in the collector process (make_collector); the n-step window here, checked
            # against the batch in flight (a checkpoint always holds one, an edited file may not: then it starts empty)
            check_held_n_step(ckpt.get("n_step"), self.n_step, collector._held, self.run.checkpoint)
            load_multistep_state(self.n_step, ckpt.get("n_step"))
        set_rng_state(ckpt["rng"])

    def prefetch_state(self) -> dict | None:
        """The local prefetching collector's part of the checkpoint, checked, for ``make_collector(prefetch_state=)``:
        the batch that was in flight (a tensordict, or ``None``), the collector process's state and the function
        that checks and loads it there. ``None`` when this run does not collect so or the checkpoint has none
        (the drones then start new episodes)."""
        from functools import partial

        from vertinav.training.collectors import collector_settings
        from vertinav.training.resume_checks import _check_td_state, _error
        from vertinav.training.state import _td_from_state

        if self._prefetch is not None:
            return self._prefetch
        saved = None if self.ckpt is None else self.ckpt.get("prefetch")
        c = collector_settings(self.cfg.collector)
        if saved is None or not (c["backend"] == "local" and c["prefetch"]):
            return None
        path = self.run.checkpoint
        if not isinstance(saved, dict) or set(saved) != {"held", "calls", "process"}:
            raise _error(path, "prefetch", "not a collector process's state (held, calls, process)")
        calls = saved["calls"]
        if isinstance(calls, bool) or not isinstance(calls, int) or calls < 0:
            raise _error(path, "prefetch.calls", f"{calls!r} where this run needs a count of weight pushes")
        held = None
        if saved["held"] is not None:
            _check_td_state(saved["held"], "prefetch.held", path)
            try:
                held = _td_from_state(saved["held"])
            except Exception as err:  # noqa: BLE001 - any malformed content is the checkpoint's
                raise _error(path, "prefetch.held", f"not a batch ({type(err).__name__}: {err})") from None
        self._prefetch = {"held": held, "calls": calls, "process": saved["process"],
                          "load_state": partial(load_process_rollout, path=str(path))}
        return self._prefetch

    def describe_resume(self) -> str | None:
        """One line for the user on how this run resumed (``None``: a fresh run)."""
        ckpt = self.ckpt
        if ckpt is None:
            return None
        how = ("exactly" if ckpt.get("env") or ckpt.get("prefetch") else
               "new episodes: the drones of env.num_workers > 1 or of remote collectors are not saved") \
            if ckpt.get("buffer") else f"the replay buffer refills until {self.learn_from} frames"
        return (f"resumed from {self.run.checkpoint} at {self.counters['frames']} frames, "
                f"{self.counters['updates']} updates ({how})")

    # --------------------------------------------------------------------------------- saving
    def state_dict(self, buffer_dump: dict | None = None) -> dict:
        """The checkpoint's content: plain tensors and numbers, the learner's on the CPU."""
        from omegaconf import OmegaConf

        remote = self.remote
        return {
            "format": FORMAT,
            "config": OmegaConf.to_yaml(self.cfg, resolve=True),
            "model": to_cpu(self.net.state_dict()),  # learner state on the CPU, whatever device trained it
            "loss": to_cpu(self.loss_module.state_dict()),
            "exploration": to_cpu(self.exploration.state_dict()),
            "optimizer": to_cpu(self.optimizer.state_dict()),
            "target_updater": plain_state(self.target_updater),
            "counters": dict(self.counters),
            "rng": rng_state(),
            "env": None if remote else env_state(self.env),  # None for env.num_workers > 1 or remote collectors
            "collector": None if remote else collector_state(self.collector),
            # the local prefetching collector's batch in flight and its process's drones and RNG states
            "prefetch": self.collector.state_dict() if isinstance(self.collector, LocalPrefetchCollector) else None,
            "n_step": multistep_state(self.n_step),
            "window": self.window,
            "buffer": buffer_dump,
            "maps": self.run.maps,  # the training maps' content hashes: a resume refuses a changed map file
        }

    def save(self, snapshot: bool = False):
        """Write ``run.checkpoint`` atomically (and the buffer dump of ``checkpoint.save_buffer``), after
        checking the weights are finite; a failed write is one :class:`TrainingError`, the previous file kept.
        ``snapshot``: then a slim policy file of it in ``snapshots/`` (:meth:`snapshot`)."""
        frames = self.counters["frames"]
        check_finite(self.loss_module, f"weights at {frames} frames (nothing written)")
        with checkpoint_write(self.run.checkpoint):  # a full disk: one line, the previous checkpoint kept
            dump = dump_buffer(self.buffer, self.run.path, frames) if self.cfg.checkpoint.save_buffer else None
            save_atomic(self.state_dict(dump), self.run.checkpoint)
            prune_dumps(self.run.path, keep=dump and dump["dir"])  # the dumps older checkpoints named
        if snapshot:
            self.snapshot()

    def snapshot(self):
        """A slim policy file of the checkpoint just written, ``snapshots/frames_<frames>.pt``."""
        path = self.run.snapshots / f"frames_{self.counters['frames']:07d}.pt"
        with checkpoint_write(path):
            export_policy(self.run.checkpoint, path)
