"""The training recipe's collector: TorchRL's single-process ``Collector``, or its Ray collector.

``make_collector(cfg, make_env_fn, policy, env=env, frames_done=n)`` reads ``cfg.collector``:

- ``backend: local`` (the default): ``torchrl.collectors.Collector`` over ``env`` in this
  process, the recipe's single-process collector.
- ``backend: ray``: ``Collector(..., backend="ray")`` (TorchRL's ``RayCollector``) with
  ``num_collectors`` remote collectors; each is a Ray actor that builds its own batched
  ``DroneNavEnv`` with ``make_env_fn`` and acts with a copy of ``policy``. The learner stays
  in this process and calls ``collector.update_policy_weights_()`` after each learning phase,
  as TorchRL's own training loops do (``recipes/d3qn.py`` too); every
  ``weight_update_interval``-th call hands each collector the learner's current weights (the
  epsilon of the exploration module is a buffer of the policy, so it travels with them).

Ray keys (all optional; defaults in ``RAY_DEFAULTS``):

``num_collectors``
    remote collectors (each one Ray actor, one batched env).
``sync``
    true: every batch holds ``frames_per_batch / num_collectors`` frames of each collector,
    stacked as ``[num_collectors * num_envs, time]``: row i is the same drone from batch to
    batch, which is what the recipe's n-step transform needs. false: each batch is one
    collector's ``frames_per_batch`` frames, first ready first served (collectors keep
    collecting while the learner learns); batches of different collectors interleave, so
    it is refused with ``loss.n_steps > 1``.
``prefetch`` (also with ``backend: local``)
    local: TorchRL's ``Collector`` in one process of its own, one batch ahead of the learner
    (:class:`~vertinav.training.local_prefetch.LocalPrefetchCollector`), with the weight lag below and
    the same batches as ``backend: ray`` with one collector; no Ray needed. Ray, with ``sync``: ask the collectors for the next batch before handing this one to the learner
    (:class:`PrefetchingRayCollector`), so that the envs step while the learner learns, on a
    core of their own. Every batch is then collected with the weights of one batch earlier (batch
    k+1 with the weights pushed after learning from batch k-1). A function of the seed, as without.
``weight_update_interval``
    ``update_policy_weights_()`` calls per push (1: every call pushes; called once a batch, as the
    recipe does, it is the number of batches a collector collects with one set of weights).
``num_cpus``, ``num_gpus``, ``memory``
    Ray resources reserved per remote collector (``memory`` in bytes; null: no reservation).
``address``
    the Ray the collectors run on, when Ray is not running in this process yet: null (the default):
    the cluster of ``RAY_ADDRESS``, or a new local Ray of this process's own (``address="local"``),
    never a ``ray start`` cluster it was not given; ``auto``, ``HOST:PORT``, ``ray://HOST:PORT``:
    join that cluster (``vertinav.distributed.cluster``).

Weights travel through Ray's object store (TorchRL's ``RayWeightUpdater``): TorchRL's default
``RayWeightSyncScheme`` sends them over a gloo process group, which refuses tensors that are
not contiguous, and the Q network keeps its convolution weights channels-last.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import torch
from omegaconf import DictConfig, OmegaConf

from vertinav.checks import at_least, optional
from vertinav.distributed.cluster import ADDRESS, ray_init_args

# what the recipe stores of a batch in its replay buffer
STORED_KEYS = ["pixels", "action", ("next", "pixels"), ("next", "reward"), ("next", "done"), ("next", "terminated"),
               ("next", "truncated")]
# what the recipe's loop reads of a batch: the stored keys and the logged episode ends and reward terms (a remote
# collector sends back only these: the raw depth, Lidar and pose would cost their deserialisation every batch)
READ_KEYS = [*STORED_KEYS, ("next", "episode_reward"), ("next", "travel_distance"), ("next", "reward_terms")]
# the collector's own settings: the training schema (training/config.py) takes its allowed backends and its
# defaults of the Ray keys from here
BACKENDS = ("local", "ray")
RAY_DEFAULTS = {"num_collectors": 2, "sync": True, "prefetch": False, "weight_update_interval": 1, "num_cpus": 1.0,
                "num_gpus": 0.0, "memory": None, "address": None}
# the Ray keys' ranges: collector_settings applies them, and the schema takes them as its fields' checks
RAY_RULES = {"num_collectors": at_least(1), "weight_update_interval": at_least(1), "num_cpus": at_least(0),
             "num_gpus": at_least(0), "address": optional(ADDRESS)}


def collector_settings(collector_cfg) -> dict:
    """``cfg.collector`` as a dict with the backend keys filled in and checked.

    A bad value is a ValueError naming the ``collector.<key>`` and the rule.
    """
    c = OmegaConf.to_container(collector_cfg, resolve=True) if isinstance(collector_cfg, DictConfig) \
        else dict(collector_cfg)
    c.setdefault("backend", "local")
    if c["backend"] not in BACKENDS:
        raise ValueError(f"collector.backend={c['backend']!r}: must be one of {', '.join(BACKENDS)}")
    for key, value in RAY_DEFAULTS.items():
        c.setdefault(key, value)
    if not isinstance(c["prefetch"], bool):
        raise ValueError(f"collector.prefetch={c['prefetch']!r}: must be true or false")
    if c["backend"] == "ray":
        for key in ("num_collectors", "weight_update_interval"):
            if not isinstance(c[key], int) or not RAY_RULES[key](c[key]):
                raise ValueError(f"collector.{key}={c[key]!r}: must be an integer {RAY_RULES[key].rule}")
        for key in ("sync", "prefetch"):
            if not isinstance(c[key], bool):
                raise ValueError(f"collector.{key}={c[key]!r}: must be true or false")
        if c["prefetch"] and not c["sync"]:
            raise ValueError("collector.prefetch=true needs collector.sync=true (asynchronous collectors collect "
                             "ahead already)")
        for key in ("num_cpus", "num_gpus"):
            if not RAY_RULES[key](c[key]):
                raise ValueError(f"collector.{key}={c[key]!r}: must be a number {RAY_RULES[key].rule}")
        if not RAY_RULES["address"](c["address"]):
            raise ValueError(f"collector.address={c['address']!r}: must be {RAY_RULES['address'].rule}")
        if c["sync"] and int(c["frames_per_batch"]) % int(c["num_collectors"]):
            raise ValueError(f"collector.frames_per_batch={c['frames_per_batch']} must be a multiple of "
                             f"collector.num_collectors={c['num_collectors']} with collector.sync=true "
                             "(each collector gives an equal share of every batch)")
    return c


def train_env(env_cfg: dict):
    """The recipe's training env: ``make_train_env(cfg.env)`` with ``RewardSum`` appended."""
    from torchrl.envs import RewardSum

    from vertinav.training.builders import make_train_env

    env = make_train_env(env_cfg)
    env.append_transform(RewardSum())
    return env


def train_env_fn(env_cfg) -> Callable:
    """A picklable constructor of the recipe's training env, for remote collectors."""
    from vertinav.training.builders import to_dict

    return functools.partial(train_env, to_dict(env_cfg))


def make_collector(cfg, make_env_fn: Callable, policy, *, env=None, frames_done: int = 0, seed: int | None = None,
                   ray_init_config: dict | None = None, policy_device: str | torch.device = "cpu",
                   keys: list | None = None, prefetch_state: dict | None = None):
    """The collector of a training run that has ``frames_done`` frames behind it.

    ``cfg``: the training config (reads ``cfg.collector`` and ``cfg.loss.n_steps``).
    ``make_env_fn``: builds one training env (``train_env_fn(cfg.env)``); the local backend
    calls it only when ``env`` is not given. ``policy``: the exploration policy the learner
    updates. ``seed``: seeds the collector's envs (remote collectors get consecutive seeds) and,
    for Ray, each remote collector's torch generator (its epsilon-greedy draws) with
    ``seed + 1000003 * (i + 1)``; None leaves them as they are. ``ray_init_config``: ``ray.init`` arguments, used only if
    Ray is not running yet (TorchRL starts it then); None: those of ``collector.address`` (``ray_init_args``: by
    default the cluster of ``RAY_ADDRESS`` or a new local Ray, never a plain ``ray.init()``). ``policy_device``:
    where ``policy`` lives (the recipe's ``device``); the local collector steps the env on the CPU, moves each
    observation there for the policy and stores the batch on the CPU. The Ray collectors act on CPU policies only. ``keys``: the entries a remote
    collector sends back (``TensorDict.select``; a nested key brings its whole sub-tree), None: every entry; the
    local collector's batches stay whole (nothing is serialised).
    """
    c = collector_settings(cfg.collector)
    total = int(c["total_frames"]) - int(frames_done)
    init_random = max(0, int(c["init_random_frames"]) - int(frames_done))
    if c["backend"] == "local" and c["prefetch"]:
        return _local_prefetch_collector(c, make_env_fn, policy, total, int(c["init_random_frames"]) - int(frames_done),
                                         seed, keys, prefetch_state)
    if c["backend"] == "local":
        from torchrl.collectors import Collector

        policy_device = torch.device(policy_device)
        # on the CPU one device for all; with a CUDA policy: env and batches on the CPU, inference on the GPU
        where = {"device": "cpu"} if policy_device.type == "cpu" else \
            {"policy_device": policy_device, "env_device": "cpu", "storing_device": "cpu"}
        collector = Collector(env if env is not None else make_env_fn(), policy,
                              frames_per_batch=int(c["frames_per_batch"]), total_frames=total,
                              init_random_frames=init_random, auto_register_policy_transforms=False, **where)
        if seed is not None:
            collector.set_seed(int(seed))
        return collector
    # remote envs are seeded as they are built (_seeded_env): seeding them again after their first reset would
    # restart each drone's generator, and its second start pose would repeat its first
    return _ray_collector(cfg, c, make_env_fn, policy, total, init_random, ray_init_config, seed, keys)


def in_other_process(collector_cfg) -> bool:
    """Whether the drones step in other processes (Ray collectors, or the local prefetching one): the recipe
    then pushes the learner's weights after each learning phase, and a checkpoint keeps no drone state (a
    resumed run re-seeds them with ``seed + frames``)."""
    c = collector_settings(collector_cfg)
    return c["backend"] == "ray" or bool(c["prefetch"])


def _local_prefetch_collector(c: dict, make_env_fn, policy, total: int, init_random: int, seed, keys,
                              resume: dict | None = None):
    """One collector process one batch ahead (:class:`LocalPrefetchCollector`), with the arguments and seeds of
    the Ray collector with one remote collector, so the two give the same batches. ``init_random``: random frames
    still to come of the learner's count; resumed with a batch in flight, the process has collected it already."""
    from vertinav.training.local_prefetch import LocalPrefetchCollector

    if resume is not None and resume["held"] is not None:
        init_random -= resume["held"].numel()
    init_random = max(0, init_random)

    kwargs = {"frames_per_batch": int(c["frames_per_batch"]), "init_random_frames": init_random, "device": "cpu",
              "max_frames_per_traj": -1, "reset_at_each_iter": False, "split_trajs": False,
              "auto_register_policy_transforms": False, "postproc": _packing(keys)}
    env_fn = make_env_fn if seed is None else _seeded_env_fn(make_env_fn, int(seed), 0, 0)  # as Ray's first
    return LocalPrefetchCollector(env_fn, policy, total_frames=total, collector_kwargs=kwargs,
                                  weight_update_interval=int(c["weight_update_interval"]),
                                  resume=None if resume is None else
                                  {"held": resume["held"], "calls": resume["calls"], "process": resume["process"]},
                                  load_state=None if resume is None else resume["load_state"])


def _ray_collector(cfg, c: dict, make_env_fn, policy, total: int, init_random: int, ray_init_config, seed,
                   keys: list | None = None):
    try:
        import ray  # noqa: F401
    except ImportError as err:
        raise ImportError("collector.backend=ray needs Ray: pip install -e '.[ray]'") from err
    from tensordict import TensorDict
    from torchrl.collectors import Collector
    from torchrl.collectors.weight_update import RayWeightUpdater

    from vertinav.training.prefetch import PrefetchingRayCollector

    n_steps = int(OmegaConf.select(cfg, "loss.n_steps", default=1) if isinstance(cfg, DictConfig)
                  else cfg.get("loss", {}).get("n_steps", 1))
    if not c["sync"] and n_steps > 1:
        raise ValueError(f"collector.sync=false interleaves the batches of {c['num_collectors']} collectors, "
                         f"which breaks the n-step transform (loss.n_steps={n_steps}) that joins each batch to "
                         "the previous one; use collector.sync=true or loss.n_steps=1")
    for p in list(policy.parameters()) + list(policy.buffers()):
        if p.device.type != "cpu":
            raise ValueError(f"collector.backend=ray: the collectors act on CPU; give make_collector a CPU policy "
                             f"(a parameter is on {p.device})")
    remote = {"num_cpus": c["num_cpus"], "num_gpus": c["num_gpus"] or None}
    if c["memory"]:
        remote["memory"] = int(c["memory"])
    # a placeholder keeps TorchRL from setting up its gloo scheme; the real updater needs the actors
    placeholder = RayWeightUpdater(policy_weights=TensorDict(), remote_collectors=[])
    k = int(c["num_collectors"])
    # consecutive env seeds, as TorchRL's chained set_seed gives them: collector i's drone j gets
    # seed + i * drones + j (a batched env seeds drone j with its seed + j), no two drones alike
    drones = _drones_per_env(cfg)
    env_fns = [make_env_fn if seed is None else _seeded_env_fn(make_env_fn, int(seed), i, drones) for i in range(k)]
    options = {
        "frames_per_batch": int(c["frames_per_batch"]), "total_frames": total, "init_random_frames": init_random,
        "device": "cpu",
        # a batch leaves its actor as one buffer: pickling 41 tensors one by one costs ten times more
        "collector_kwargs": {"auto_register_policy_transforms": False, "postproc": _packing(keys)},
        "remote_configs": remote,
        "ray_init_config": dict(ray_init_config) if ray_init_config is not None else
        ray_init_args(c["address"], "collector.address"),
        "weight_updater": placeholder,
        "max_weight_update_interval": -1,  # no pushes of its own: the learner's calls push
        "postproc": _flatten_collectors if c["sync"] else None,
    }
    if c["prefetch"]:
        collector = PrefetchingRayCollector(env_fns, policy, num_collectors=k, sync=True, **options)
    else:
        collector = Collector(env_fns, policy, backend="ray", num_collectors=k, sync=bool(c["sync"]), **options)
    collector.weight_updater = RayWeightUpdater(policy_weights=collector.policy_weights,
                                                remote_collectors=collector.remote_collectors,
                                                max_interval=int(c["weight_update_interval"]) - 1)
    return collector


def _drones_per_env(cfg) -> int:
    """The drones one training env flies: ``env.num_envs`` (each of ``env.num_workers`` processes)."""
    select = (lambda key: OmegaConf.select(cfg, key)) if isinstance(cfg, DictConfig) else \
        (lambda key: cfg.get("env", {}).get(key.split(".")[1]))
    return max(1, int(select("env.num_envs") or 1)) * max(1, int(select("env.num_workers") or 1))


def _seeded_env_fn(make_env_fn, seed: int, index: int, drones: int):
    """Collector ``index``'s env constructor: its torch generator seeded with ``seed + 1000003 * (index + 1)``,
    its drones with ``seed + index * drones`` onwards (``drones``: the drones of one collector's env)."""
    return functools.partial(_seeded_env, make_env_fn, seed + 1000003 * (index + 1), seed + index * drones)


def _seeded_env(make_env_fn, torch_seed: int, env_seed: int):
    """Runs in the remote collector: seed its torch generator, build its env and seed it.

    The env is seeded here, before the collector's first reset: ``RayCollector.set_seed`` reaches the
    remote collectors only after they have reset their envs, so without it the drones' first start
    poses would come from an unseeded generator (the actions and everything after would still differ
    from run to run)."""
    torch.manual_seed(torch_seed)
    env = make_env_fn()
    env.set_seed(env_seed)
    return env


def _packing(keys: list | None):
    """A collector process's postproc: the batch (only ``keys`` of it, when given) packed into one storage."""
    if keys is None:
        return _consolidate
    return functools.partial(_select_consolidate, [tuple(k) if isinstance(k, list) else k for k in keys])


def _consolidate(td):
    """Runs in the remote collector: the batch's tensors packed into one storage (``TensorDict.consolidate``)."""
    return td.consolidate()


def _select_consolidate(keys, td):
    """Runs in the remote collector: only ``keys`` of the batch, packed into one storage."""
    return td.select(*keys).consolidate()


def _flatten_collectors(td):
    """``[collectors, drones, time]`` -> ``[collectors * drones, time]`` (one drone per row, as locally)."""
    if td.ndim > 2:
        return td.reshape(-1, td.shape[-1])
    return td

