"""Collection overlapped with learning on one machine, without Ray: one collector process, one batch ahead.

:class:`LocalPrefetchCollector` runs TorchRL's ``Collector`` in a process of its own (``collector.backend:
local`` with ``collector.prefetch: true``), over a batched env built there, and keeps one batch in flight: it
asks for batch k+1 as soon as batch k has arrived, before handing batch k to the learner, so the drones step on
one core while the learner takes its gradient steps on the other.

It is :class:`~vertinav.training.prefetch.PrefetchingRayCollector` with a pipe where Ray has an actor, and the
same fixed weight lag. The process serves its requests in the order they were sent, and the learner's
``update_policy_weights_()`` (after learning from batch k) is sent after the request for batch k+1 and before
the request for batch k+2: batch k+2 is collected with the weights learnt from batches 0..k, every batch with
the weights of one batch earlier than without prefetching (batches 0 and 1 with the initial ones). The process's
env and torch generator are seeded as the Ray collector's (``make_collector`` passes such an env constructor), its ``Collector`` takes
the Ray collector's arguments, so the same seed gives the same batches, and the same weights, as
``collector.backend=ray`` with one collector (``tests/test_local_prefetch.py``).

A checkpoint keeps the collection too (:meth:`LocalPrefetchCollector.state_dict`): the batch in flight (the
process keeps one in flight after the last batch as well) and the process's drones, carrier and RNG states once
it has loaded every push sent; a resumed process checks and loads them and gives that batch first, so a resume
with the replay buffer is the run that was not stopped, bit for bit (``tests/test_training_resume.py``).

TorchRL's own multi-process collectors overlap collection too (``MultiaSyncCollector``, or
``MultiSyncCollector`` between batches), but their weights reach the workers through shared memory or a
background thread, at a point that depends on timing: the same seed would not give the same run.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import pickle
import queue
import signal
import threading
import traceback
from collections.abc import Callable, Iterator

import torch
from tensordict import TensorDictBase

__all__ = ["LocalPrefetchCollector"]

_CONTEXT = "spawn"  # a fresh interpreter: no forked torch thread pool or OpenMP state in the child
_START_TIMEOUT_S = 300.0  # building the env and the first batch (the child imports torch, MuJoCo and builds worlds)


def _send(conn, message):
    """``message`` over the pipe by value. ``Connection.send`` pickles with multiprocessing's ForkingPickler, for
    which torch moves every tensor into shared memory: the learner's parameters would then be the child's, and
    every in-place optimiser step would reach the drones mid-batch, at a point that depends on timing."""
    conn.send_bytes(pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL))


def _recv(conn):
    return pickle.loads(conn.recv_bytes())


def _read_commands(conn, commands: queue.SimpleQueue):
    """The child's reader: every request into ``commands`` as it arrives, so that the learner's send of its
    weights never waits for the child's send of a batch (both ends writing a full pipe would wait forever);
    ``("close", None)`` when the learner has gone."""
    try:
        while True:
            message = _recv(conn)
            commands.put(message)
            if message[0] == "close":
                return
    except (EOFError, OSError):
        commands.put(("close", None))


def _rollout_state(collector, policy) -> dict:
    """What the process's collector steps next: every drone and the env's transforms, the collector's carrier and
    frame stacks, the process's RNG states (its epsilon-greedy and random-action draws) and the weights it acts
    with (with ``weight_update_interval > 1`` not the learner's)."""
    from vertinav.training.state import collector_state, env_state, rng_state

    from vertinav.training.state import to_cpu

    return {"env": env_state(collector.env), "collector": collector_state(collector), "rng": rng_state(),
            "policy": to_cpu(dict(policy.state_dict()))}


def _serve(conn, make_env_fn: Callable, policy: bytes, collector_kwargs: dict, threads: int,
           resume: dict | None = None, load_state: Callable | None = None):
    """The collector process: builds TorchRL's ``Collector`` over ``make_env_fn()`` (and has ``load_state(collector,
    policy, resume)`` check and load ``resume``, a checkpoint's :func:`_rollout_state`, into it) and answers the
    pipe's requests in order: ``("next", None)`` -> the next batch, ``("weights", state)`` -> loaded into the
    policy, ``("state", None)`` -> its :func:`_rollout_state`, ``("close", None)`` -> returns. A checkpoint that does not fit is sent back as its
    message, any other exception as its traceback."""
    from torchrl.collectors import Collector

    from vertinav.policy import CheckpointError

    torch.set_num_threads(threads)
    policy = pickle.loads(policy)
    try:
        collector = Collector(make_env_fn, policy, total_frames=-1, **collector_kwargs)
        if resume is not None:
            load_state(collector, policy, resume)
            _send(conn, ("ready", None))
        batches = iter(collector)
    except CheckpointError as err:
        _send(conn, ("checkpoint", str(err)))
        conn.close()
        return
    except BaseException:  # noqa: BLE001 - reported to the learner, which raises it
        _send(conn, ("error", traceback.format_exc()))
        conn.close()
        return
    commands = queue.SimpleQueue()  # the requests in the order sent, read as they arrive (see _read_commands)
    threading.Thread(target=_read_commands, args=(conn, commands), daemon=True).start()
    try:
        while True:
            cmd, arg = commands.get()
            if cmd == "close":
                break
            if cmd == "weights":
                policy.load_state_dict(arg)
            elif cmd == "next":
                _send(conn, ("batch", next(batches)))
            elif cmd == "state":
                _send(conn, ("state", _rollout_state(collector, policy)))
    except BaseException:  # noqa: BLE001
        _send(conn, ("error", traceback.format_exc()))
    finally:
        collector.shutdown()
        conn.close()


class LocalPrefetchCollector:
    """TorchRL's ``Collector`` in a child process, one batch ahead of the learner.

    ``make_env_fn``: builds (and seeds) the batched env in the child; picklable. ``policy``: the exploration
    policy the learner updates; the child acts with a CPU copy. ``collector_kwargs``: TorchRL ``Collector``
    arguments besides the env, the policy and ``total_frames``. ``total_frames``: the frames this collector
    gives before it stops. ``weight_update_interval``: ``update_policy_weights_()`` calls per push, as the Ray
    collector's. ``threads``: the child's torch threads. ``resume``: a checkpoint's :meth:`state_dict`, its
    ``held`` batch as a tensordict: the batch that was in flight is the first this collector gives, and
    ``load_state(collector, policy, resume["process"])`` (picklable; it checks before it loads) puts the child's
    drones, carrier and RNG states of the stop into the child's collector, so the run goes on as if not stopped."""

    def __init__(self, make_env_fn: Callable, policy, *, total_frames: int, collector_kwargs: dict,
                 weight_update_interval: int = 1, threads: int = 1, resume: dict | None = None,
                 load_state: Callable | None = None):
        self.policy = policy
        self.total_frames = int(total_frames)
        self.collected_frames = 0
        self.interval = int(weight_update_interval)
        self._pending = False
        self._held = None if resume is None else resume["held"]  # given before anything is asked
        self._calls = 0 if resume is None else int(resume["calls"])  # where the push schedule stood
        ctx = multiprocessing.get_context(_CONTEXT)
        self._conn, child = ctx.Pipe()
        # by value (see _send): the child's policy is a copy, which takes the learner's weights only when sent
        cpu_policy = pickle.dumps(_cpu_copy(policy), protocol=pickle.HIGHEST_PROTOCOL)
        self._proc = ctx.Process(target=_serve, args=(child, make_env_fn, cpu_policy, dict(collector_kwargs),
                                                      int(threads), resume and resume["process"], load_state),
                                 daemon=True, name="vertinav-collector")
        with _signals_ignored():  # the learner stops the run: a terminal's Ctrl-C to the group must not kill the child
            self._proc.start()
        child.close()
        if resume is not None:  # the child checked and loaded the checkpoint's part before anything is learnt
            self._receive(_START_TIMEOUT_S, want="ready")

    # ------------------------------------------------------------------------------------ the pipe
    def _request(self):
        _send(self._conn, ("next", None))
        self._pending = True

    def _receive(self, timeout: float | None = None, want: str = "batch"):
        if timeout is not None and not self._conn.poll(timeout):
            raise RuntimeError(f"the collector process sent no {want} within {timeout:.0f} s")
        try:
            kind, value = _recv(self._conn)
        except EOFError as err:
            code = self._proc.exitcode
            raise RuntimeError(f"the collector process ended (exit code {code}) before sending its {want}") from err
        if kind == "batch":
            self._pending = False
        if kind == "checkpoint":
            from vertinav.policy import CheckpointError

            raise CheckpointError(value)
        if kind == "error":
            raise RuntimeError(f"the collector process failed:\n{value}")
        if kind != want:
            raise RuntimeError(f"the collector process sent a {kind} where a {want} was due")
        return value

    # ------------------------------------------------------------------------------ the collector API
    def __iter__(self) -> Iterator[TensorDictBase]:
        first = True
        while self.collected_frames < self.total_frames:
            if self._held is not None:  # taken off the pipe by state_dict, or the one a checkpoint kept
                out, self._held = self._held, None
            else:
                if not self._pending:  # the first batch, or the first after a break: nothing was asked for yet
                    self._request()
                out = self._receive(_START_TIMEOUT_S if first else None)
            first = False
            self.collected_frames += out.numel()
            # collected while the learner learns from `out`; after the last batch too, so that a checkpoint of the
            # end holds the batch that follows it, with the weight lag of every other batch (state_dict)
            self._request()
            yield out

    def update_policy_weights_(self):
        """Every ``weight_update_interval``-th call sends the learner's current weights (the exploration
        module's epsilon with them); the child loads them after the batch it is collecting."""
        self._calls += 1
        if self._calls % self.interval:
            return
        _send(self._conn, ("weights", {k: v.detach().cpu() for k, v in self.policy.state_dict().items()}))

    def state_dict(self) -> dict:
        """What a checkpoint keeps of the collection, for an exact resume: the batch in flight (taken off the pipe
        and given next, as it would have been) and the child's :func:`_rollout_state` once it has loaded every
        weight push sent so far, i.e. the drones as they stand before the next batch is asked for."""
        from vertinav.training.state import _td_state

        if self._pending:
            self._held = self._receive(_START_TIMEOUT_S)
        _send(self._conn, ("state", None))
        return {"held": _td_state(self._held), "calls": self._calls,
                "process": self._receive(_START_TIMEOUT_S, want="state")}

    def shutdown(self):
        """Ends the child; a batch in flight is dropped (a checkpoint written before has it: :meth:`state_dict`)."""
        if self._proc.is_alive():
            try:
                if self._pending and self._conn.poll(_START_TIMEOUT_S):  # the child may be writing it: take it
                    self._conn.recv_bytes()
                self._pending = False
                _send(self._conn, ("close", None))
            except (BrokenPipeError, EOFError, OSError):
                pass
            self._proc.join(timeout=30)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(timeout=10)
        self._conn.close()

    def __del__(self):
        proc = getattr(self, "_proc", None)
        if proc is not None and proc.is_alive():
            proc.terminate()


@contextlib.contextmanager
def _signals_ignored():
    """SIGINT and SIGTERM ignored while the child starts: a spawned interpreter keeps an ignored signal ignored, so
    a Ctrl-C or SIGTERM sent to the whole process group reaches the learner (which checkpoints and stops the child)
    and not the child. Outside the main thread (no signal handlers there) nothing changes."""
    try:
        saved = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread
        saved = {}
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def _cpu_copy(policy):
    """The policy as the child acts with it: itself on the CPU, a CPU copy otherwise."""
    params = list(policy.parameters()) + list(policy.buffers())
    if all(p.device.type == "cpu" for p in params):
        return policy
    import copy

    return copy.deepcopy(policy).cpu()
