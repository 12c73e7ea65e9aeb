"""Training throughput of the default recipe: frames/s, updates/s and where the time goes.

    python benchmarks/train_throughput.py [--frames 3000] [--config-name d3qn] [key=value ...]
    python benchmarks/train_throughput.py --against fbf9df7 [--rounds 2]   # side by side with a git revision
    python benchmarks/train_throughput.py --against fbf9df7 --here network.geometry=patch4   # a key REV lacks
    python benchmarks/train_throughput.py --against fbf9df7 --here optim.updates_per_batch=8   # at REV's UTD 0.5

Runs the recipe's own pieces (env, model, exploration, loss, buffer) for a short stretch and times
env stepping, policy inference, replay sampling and learning separately (with the local collector; a
remote one below). Last line: ``frames_per_s=<n> updates_per_s=<n>``. With ``--against REV`` the same
measurement runs on the code of ``REV`` (a temporary ``git worktree``) and on this checkout in
alternating subprocesses, and the last line adds ``ratio=<this / REV>`` (median frames/s of the
rounds): a shared, noisy machine slows both alike. The two sides must take as many gradient steps a
frame (the update-to-data ratio), or it stops before printing a ratio. ``--here KEY=VALUE`` overrides
(repeatable) apply to this checkout's runs only: a setting the older revision does not have.

With ``collector.backend=ray`` the drones step in the recipe's remote collectors (``make_collector``,
the recipe's own, sending back the entries the recipe reads): with ``collector.prefetch=true`` they
collect batch k+1 on the other core while this process learns from batch k, as ``--config-name fast``
trains. The clock starts once the actors are built (their env builds and Ray's start-up are left out,
as the serial loop leaves out its env build) and, as in the serial loop, it covers every batch, the
first one cold, and the gradient steps from every batch. Its table has ``wait`` (the learner waiting
for a batch) and ``push`` (the recipe's ``update_policy_weights_()`` call, once a batch) in place of
``env`` and ``policy``, which run in the remote process. ``envs`` counts the drones of all collectors.

    python benchmarks/train_throughput.py --against fbf9df7 --rounds 3 --frames 1500 optim.updates_per_batch=8 \
        --here 'env.image.size=[12,16]' --here network.hidden=64 --here loss.impl=direct \
        --here collector.backend=ray --here collector.num_collectors=1 --here collector.prefetch=true --here threads=1
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from torchrl.envs import RewardSum

from vertinav.training.builders import make_learner, make_loss_fn, make_replay, make_train_env
from vertinav.training.collectors import collector_settings
from vertinav.training.config import validate
from vertinav.training.learner import gradient_step

sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/ (also when a test loads this file)
from revision import revision_tree  # noqa: E402

STORED = ["pixels", "action", ("next", "pixels"), ("next", "reward"), ("next", "done"), ("next", "terminated")]


ROOT = Path(__file__).resolve().parent.parent


def _frames_per_s(code_root: Path, argv: list[str]) -> tuple[float, float]:
    """Run this benchmark (the copy in ``code_root``) in a subprocess on the package in ``code_root``.

    Returns its frames/s and its gradient steps per frame (from the ``frames=`` and ``updates=`` it prints)."""
    env = dict(os.environ, PYTHONPATH=str(code_root))
    out = subprocess.run([sys.executable, str(code_root / "benchmarks" / "train_throughput.py"), *argv],
                         cwd=code_root, env=env, capture_output=True, text=True, timeout=3600)
    if out.returncode != 0:
        raise SystemExit(f"benchmark in {code_root} failed:\n{out.stderr[-2000:]}")
    print(out.stdout.strip().splitlines()[-1], f"({code_root.name})", flush=True)
    frames, updates = (int(re.search(rf" {k}=([0-9]+)", out.stdout).group(1)) for k in ("frames", "updates"))
    return float(re.search(r"frames_per_s=([0-9.]+)", out.stdout.strip().splitlines()[-1]).group(1)), updates / frames


def same_ratio(ours: float, theirs: float, rev: str) -> None:
    """Frames/s compare only at one update-to-data ratio: refuse a ratio of two different ones."""
    if abs(ours - theirs) > 1e-9:
        raise SystemExit(f"this checkout took {ours:.4f} gradient steps a frame and {rev} {theirs:.4f}: frames/s "
                         f"compare only at one update-to-data ratio; set optim.updates_per_batch (for both) or "
                         f"--here optim.updates_per_batch=N (for this checkout)")


def against(rev: str, rounds: int, argv: list[str], here: list[str] = ()):
    with revision_tree(rev, "train_throughput") as tree:
        ours, theirs = [], []
        for _ in range(rounds):
            rate, theirs_utd = _frames_per_s(tree, argv)
            theirs.append(rate)
            rate, ours_utd = _frames_per_s(ROOT, [*argv, *here])
            ours.append(rate)
            same_ratio(ours_utd, theirs_utd, rev)
    a, b = statistics.median(ours), statistics.median(theirs)
    print(f"frames_per_s={a:.1f} {rev}_frames_per_s={b:.1f} ratio={a / b:.2f}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--config-name", default="d3qn")
    ap.add_argument("--against", default=None, help="a git revision to measure side by side")
    ap.add_argument("--rounds", type=int, default=2, help="alternating rounds with --against")
    ap.add_argument("--here", action="append", default=[], metavar="KEY=VALUE",
                    help="with --against: an override for this checkout's runs only (repeatable)")
    args, overrides = ap.parse_known_args()
    if args.here and not args.against:
        raise SystemExit("--here applies with --against only; pass the override itself otherwise")
    if args.frames < 1 or args.rounds < 1:
        raise SystemExit("--frames and --rounds must be >= 1")
    if args.against:
        return against(args.against, args.rounds, ["--frames", str(args.frames), "--config-name", args.config_name,
                                                   *overrides], args.here)
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from vertinav.envs import ConfigError, MapError

    try:  # a bad config name, override or env value: one line, no traceback
        with initialize_config_dir(str(ROOT / "recipes" / "config"), version_base="1.3"):
            cfg = compose(args.config_name, overrides=overrides)
        validate(cfg)
        torch.set_num_threads(int(cfg.threads))
        env = make_train_env(cfg.env)
    except (HydraException, OmegaConfBaseException, ConfigError, MapError) as err:
        raise SystemExit(f"train_throughput: {err}") from None
    torch.manual_seed(0)
    env.append_transform(RewardSum())
    env.set_seed(0)
    device = torch.device(cfg.device)  # device=cuda: learner and inference on the GPU, env on the CPU (as the recipe)
    net, actor, policy, loss_module, updater, opt = make_learner(cfg, env, device)  # the recipe's learner
    loss_fn = make_loss_fn(cfg.loss, loss_module, net)  # DQNLoss, or the same loss from its tensors (loss.impl)
    policy[-1].eps.fill_(0.3)  # held at 0.3, greedy and random flight mixed as mid-run, in every revision measured
    # the recipe's buffer (with its sample transform, e.g. augment.random_shift), 20k transitions
    rb, _ = make_replay(OmegaConf.create({"size": 20000}), int(cfg.optim.batch_size), cfg.loss, cfg.augment)
    n_env = max(1, int(cfg.env.num_envs or 1)) * max(1, int(cfg.env.num_workers))
    if cfg.collector.backend == "ray":  # the local env gave the specs; the drones fly in the remote collectors
        env.close()
        n_env *= int(collector_settings(cfg.collector)["num_collectors"])
        frames, updates, t, wall = remote(cfg, policy, rb, loss_fn, opt, updater, args.frames)
    else:
        frames, updates, t, wall = serial(cfg, env, policy, rb, loss_fn, opt, updater, args.frames, n_env, device)
    params = sum(p.numel() for p in net.parameters())
    print(f"config={args.config_name} overrides={overrides} envs={n_env} frames={frames} updates={updates} "
          f"net_params={params} pixels={tuple(env.observation_spec['pixels'].shape)} "
          f"collector={cfg.collector.backend}{'+prefetch' if cfg.collector.get('prefetch') else ''}")
    for k, v in t.items():
        print(f"  {k:7s} {v:7.2f} s  {100 * v / wall:5.1f} %")
    per_frame = ", ".join(f"{k} {1e3 * t[k] / frames:.2f} ms" for k in ("env", "policy", "wait", "push") if k in t)
    print(f"  per frame: {per_frame}; "
          f"per update: sample {1e3 * t['sample'] / max(updates, 1):.2f} ms, learn {1e3 * t['learn'] / max(updates, 1):.2f} ms")
    print(f"frames_per_s={frames / wall:.1f} updates_per_s={updates / wall:.1f}")


def learn(rb, loss_fn, opt, updater, max_grad_norm, upb: int, t: dict, device) -> None:
    """``upb`` gradient steps from the buffer, timed as sampling and learning."""
    on_cpu = device.type == "cpu"
    for _ in range(upb):
        a = time.perf_counter()
        sample = rb.sample() if on_cpu else rb.sample().to(device)
        b = time.perf_counter()
        gradient_step(loss_fn, opt, updater, sample, max_grad_norm)
        c = time.perf_counter()
        t["sample"] += b - a
        t["learn"] += c - b


def remote(cfg, policy, rb, loss_fn, opt, updater, n_frames: int):
    """The recipe's Ray collectors (``make_collector``) feed the learner: ``(frames, updates, times, wall)``."""
    import ray

    from vertinav.training.collectors import READ_KEYS, make_collector, train_env_fn

    if torch.device(cfg.device).type != "cpu":
        raise SystemExit("train_throughput: collector.backend=ray acts with a CPU policy; time device=cuda with the "
                         "local collector")
    upb, max_grad_norm = int(cfg.optim.updates_per_batch), float(cfg.optim.max_grad_norm)
    # as many frames as the serial loop, all of them from the (epsilon 0.3) policy, with what the recipe reads
    run_cfg = OmegaConf.merge(cfg, {"collector": {"total_frames": n_frames, "init_random_frames": 0}})
    collector = make_collector(run_cfg, train_env_fn(cfg.env), policy, seed=0, keys=READ_KEYS)
    t = {"wait": 0.0, "sample": 0.0, "learn": 0.0, "push": 0.0}
    frames = updates = 0
    try:
        ray.get([actor.__ray_ready__.remote() for actor in collector.remote_collectors])  # built, envs and all
        t_start = t_last = time.perf_counter()  # from the first request on, as the serial loop's first step
        for data in collector:
            a = time.perf_counter()
            t["wait"] += a - t_last
            rb.extend(data.select(*STORED).reshape(-1))
            frames += data.numel()
            learn(rb, loss_fn, opt, updater, max_grad_norm, upb, t, torch.device("cpu"))
            updates += upb
            a = time.perf_counter()
            collector.update_policy_weights_()  # as the recipe, once a batch
            t_last = time.perf_counter()
            t["push"] += t_last - a
        wall = time.perf_counter() - t_start
    finally:
        collector.shutdown()
    return frames, updates, t, wall


def serial(cfg, env, policy, rb, loss_fn, opt, updater, n_frames: int, n_env: int, device):
    """Env steps and gradient steps one after the other in this process: ``(frames, updates, times, wall)``."""
    on_cpu = device.type == "cpu"
    fpb, upb = int(cfg.collector.frames_per_batch), int(cfg.optim.updates_per_batch)
    t = {"env": 0.0, "policy": 0.0, "sample": 0.0, "learn": 0.0}
    td = env.reset()
    frames = updates = 0
    steps_per_batch = max(1, fpb // n_env)
    t_start = time.perf_counter()
    while frames < n_frames:
        batch = []
        for _ in range(steps_per_batch):
            a = time.perf_counter()
            with torch.no_grad():
                td = policy(td) if on_cpu else policy(td.to(device)).to("cpu")
            b = time.perf_counter()
            td_out, td = env.step_and_maybe_reset(td)
            c = time.perf_counter()
            t["policy"] += b - a
            t["env"] += c - b
            batch.append(td_out.select(*STORED))
            frames += n_env
        rb.extend(torch.stack(batch).reshape(-1))
        learn(rb, loss_fn, opt, updater, cfg.optim.max_grad_norm, upb, t, device)
        updates += upb
    if device.type == "cuda":
        torch.cuda.synchronize()
    return frames, updates, t, time.perf_counter() - t_start


if __name__ == "__main__":
    sys.exit(main())
