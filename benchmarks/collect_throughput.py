"""Collection throughput: the recipe's local collector against TorchRL's Ray collector with 1 and 2 remote collectors.

    python benchmarks/collect_throughput.py [--config-name d3qn] [--frames 960] [--repeats 3] [--collectors 1 2]
                                            [--cpus N] [--worker-niceness N]

Every collector runs the recipe's training env and its epsilon-greedy policy through
``make_collector`` and only collects (no learner). One local Ray serves every Ray variant:
``--collectors`` remote collectors in sync mode with ``update_policy_weights_()`` after every batch
(as the training recipe calls it), and one remote collector with no pushes. Rounds alternate the variants (``--repeats``); medians are printed
with the min and max, as frames/s and as ratios to the local collector. For one 16-frame batch it
prints where the Ray collector's extra time goes: the same env steps in this process and in a Ray
worker, the batch's round trip through Ray (a task returning a copy of a real batch, and its
pickling) and the weight push. Ray starts its worker processes at
niceness 15 (``RAY_worker_niceness``): on a machine whose CPUs other work also wants, the remote
collectors get less CPU than this process; ``--worker-niceness 0`` measures without that.

Last line: ``local_fps=... ray1_fps=... ray2_fps=... ray1_nopush_fps=... ray1_ratio=...``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import torch

from vertinav.training.builders import make_policy
from vertinav.training.collectors import make_collector, train_env_fn
from vertinav.training.config import compose_recipe


def recipe_cfg(name: str, **collector):
    cfg = compose_recipe(name, resolve=True)
    cfg.collector.merge_with(collector)
    return cfg


def build(cfg):
    make_env = train_env_fn(cfg.env)
    env = make_env()
    return (make_env, env, make_policy(cfg, env)[2])


def timed(collector, fpb: int, push: bool = False) -> tuple[float, float, int, int, object]:
    """(seconds to the first batch, steady frames/s after it, frames after it, payload bytes of a batch, the batch).

    ``push``: ``update_policy_weights_()`` after every batch, as the training recipe calls it.
    """
    t0 = time.perf_counter()
    it = iter(collector)
    first = next(it)
    t_first = time.perf_counter() - t0
    nbytes = sum(v.numel() * v.element_size() for v in first.values(True, True) if isinstance(v, torch.Tensor))
    frames, t1 = 0, time.perf_counter()
    for data in it:
        frames += data.numel()
        if push:
            collector.update_policy_weights_()
    dt = time.perf_counter() - t1
    collector.shutdown()
    return t_first, frames / dt, frames, nbytes, first


def local_rate(name: str, frames: int) -> dict:
    cfg = recipe_cfg(name, total_frames=frames + recipe_cfg(name).collector.frames_per_batch, init_random_frames=0)
    t0 = time.perf_counter()
    make_env, env, policy = build(cfg)
    env.set_seed(0)
    collector = make_collector(cfg, make_env, policy, env=env)
    t_built = time.perf_counter() - t0
    t_first, fps, n, nbytes, first = timed(collector, cfg.collector.frames_per_batch)
    return {"start_s": t_built + t_first, "fps": fps, "frames": n, "bytes": nbytes, "batch": first}


def collect_seconds(name: str, steps: int) -> float:
    """Local seconds for ``steps`` env steps of the batched env with the policy (one remote batch's work)."""
    cfg = recipe_cfg(name)
    _, env, policy = build(cfg)
    env.set_seed(0)
    env.rollout(steps, policy, break_when_any_done=False)  # warm-up
    t0 = time.perf_counter()
    reps = 10
    for _ in range(reps):
        env.rollout(steps, policy, break_when_any_done=False)
    return (time.perf_counter() - t0) / reps


def ray_rate(name: str, frames: int, k: int, push: bool) -> dict:
    """Ray collector with ``k`` remote collectors, weights pushed after every batch or never (Ray is running)."""
    fpb = int(recipe_cfg(name).collector.frames_per_batch)
    cfg = recipe_cfg(name, backend="ray", num_collectors=k, sync=True, weight_update_interval=1,
                     total_frames=frames + fpb, init_random_frames=0)
    make_env, _, policy = build(cfg)
    t0 = time.perf_counter()
    collector = make_collector(cfg, make_env, policy, seed=0)
    t_built = time.perf_counter() - t0
    t_first, fps, n, nbytes, _ = timed(collector, fpb, push)
    return {"start_s": t_built + t_first, "fps": fps, "frames": n, "bytes": nbytes}


def transport_seconds(batch, consolidate: bool, reps: int = 20) -> float:
    """One Ray task that returns a copy of a real batch: the call, the pickling of its tensors, the object store.

    ``consolidate``: the copy packed into one storage first, as the remote collectors send their batches.
    """
    import ray

    @ray.remote(num_cpus=1)
    def copy_of(td, pack):
        return td.clone().consolidate() if pack else td.clone()

    ref = ray.put(batch)
    ray.get(copy_of.remote(ref, consolidate))
    t0 = time.perf_counter()
    for _ in range(reps):
        ray.get(copy_of.remote(ref, consolidate))
    return (time.perf_counter() - t0) / reps


def pickle_seconds(batch, consolidate: bool, reps: int = 20) -> float:
    """pickle.dumps + loads of a batch in this process (what its round trip through Ray serialises)."""
    import pickle

    td = batch.consolidate() if consolidate else batch
    t0 = time.perf_counter()
    for _ in range(reps):
        pickle.loads(pickle.dumps(td))
    return (time.perf_counter() - t0) / reps


def remote_collect_seconds(name: str, steps: int) -> float:
    """``collect_seconds`` inside a Ray worker (its niceness, its share of the CPUs)."""
    import ray

    return ray.get(ray.remote(num_cpus=1)(collect_seconds).remote(name, steps))


def worker_niceness() -> int:
    import ray

    return ray.get(ray.remote(num_cpus=0)(lambda: os.nice(0)).remote())


def main(argv=None):
    import ray

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config-name", default="d3qn", help="a training recipe of recipes/config (default d3qn)")
    ap.add_argument("--frames", type=int, default=960, help="frames timed after the first batch")
    ap.add_argument("--collectors", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=3, help="rounds of every measurement (medians are printed)")
    ap.add_argument("--cpus", type=int, default=None, help="CPUs of the local Ray (default: all)")
    ap.add_argument("--worker-niceness", type=int, default=None,
                    help="niceness of Ray's worker processes (RAY_worker_niceness; Ray's default: 15)")
    args = ap.parse_args(argv)
    if args.frames < 1 or args.repeats < 1 or any(k < 1 for k in args.collectors) or \
            (args.cpus is not None and args.cpus < 1):
        raise SystemExit("--frames, --repeats, --collectors and --cpus must be >= 1")
    if args.worker_niceness is not None:
        os.environ["RAY_worker_niceness"] = str(args.worker_niceness)
    torch.set_num_threads(1)  # as a remote collector (Ray sets one thread for a 1-CPU actor)
    cfg = recipe_cfg(args.config_name)
    fpb, drones = int(cfg.collector.frames_per_batch), int(cfg.env.num_envs) * int(cfg.env.num_workers)
    print(f"{args.config_name}: {drones} drones per env, {fpb} frames per batch, {args.frames} frames timed, "
          f"{args.repeats} rounds; {os.cpu_count()} CPUs here, Ray gets {args.cpus or 'all'}", flush=True)
    t0 = time.perf_counter()
    ray.init(address="local", num_cpus=args.cpus, include_dashboard=False, log_to_driver=False)
    t_init = time.perf_counter() - t0
    variants = [("local", None, None)] + [(f"ray{k}", k, True) for k in args.collectors]
    if 1 in args.collectors:
        variants.append(("ray1_nopush", 1, False))
    runs = {name: [] for name, _, _ in variants}
    for _ in range(args.repeats):  # rounds alternate the variants, so a busy spell of the machine hits them all
        for name, k, push in variants:
            runs[name].append(local_rate(args.config_name, args.frames) if k is None else
                              ray_rate(args.config_name, args.frames, k, push))
    med = {name: float(np.median([r["fps"] for r in rs])) for name, rs in runs.items()}
    spread = {name: (min(r["fps"] for r in rs), max(r["fps"] for r in rs)) for name, rs in runs.items()}
    start = {name: float(np.median([r["start_s"] for r in rs])) for name, rs in runs.items()}
    nbytes = runs["local"][0]["bytes"]
    labels = {"local": "local collector", "ray1_nopush": "Ray, 1 collector, no push"}
    print(f"ray.init (a local Ray): {t_init:.1f} s; its workers run at niceness {worker_niceness()} "
          f"(this process: {os.nice(0)})")
    for name in runs:
        label = labels.get(name, f"Ray, {name[3:]} collector{'s' if name != 'ray1' else ''}, push every batch")
        print(f"{label:34s}: {med[name]:7.1f} frames/s (min {spread[name][0]:.1f}, max {spread[name][1]:.1f})   "
              f"ratio {med[name] / med['local']:.2f}   first batch {start[name]:.1f} s after the collector is "
              "asked for",
              flush=True)
    if "ray1_nopush" in med:
        per = {n: fpb / med[n] * 1e3 for n in ("local", "ray1", "ray1_nopush")}
        batch = runs["local"][0]["batch"]
        packed, loose = (transport_seconds(batch, True) * 1e3, transport_seconds(batch, False) * 1e3)
        pickled = {c: pickle_seconds(batch, c) * 1e3 for c in (True, False)}
        weights = sum(p.numel() * p.element_size() for p in build(cfg)[2].state_dict().values())
        leaves = len(list(batch.keys(True, True)))
        steps = fpb // drones
        here = collect_seconds(args.config_name, steps) * 1e3
        there = remote_collect_seconds(args.config_name, steps) * 1e3
        print(f"{steps} env steps with the policy ({fpb} frames): {here:.1f} ms in this process, {there:.1f} ms in a "
              f"Ray worker")
        print(f"one {fpb}-frame batch: local {per['local']:.1f} ms; Ray, 1 collector {per['ray1_nopush']:.1f} ms "
              f"without pushes (+{per['ray1_nopush'] - per['local']:.1f} ms), {per['ray1']:.1f} ms with a push of "
              f"{weights / 1e3:.0f} kB of weights after each (+{per['ray1'] - per['ray1_nopush']:.1f} ms)")
        print(f"a Ray task returning a copy of one batch ({nbytes / 1e3:.0f} kB in {leaves} tensors): "
              f"{packed:.1f} ms packed into one storage (as the collectors send it), {loose:.1f} ms as {leaves} "
              f"tensors; pickle + unpickle here: {pickled[True]:.1f} ms packed, {pickled[False]:.1f} ms as tensors")
    print(" ".join(f"{k}_fps={v:.1f}" for k, v in med.items()) + " " +
          " ".join(f"{k}_ratio={v / med['local']:.2f}" for k, v in med.items() if k != "local"))
    ray.shutdown()


if __name__ == "__main__":
    sys.exit(main())
