"""Where a gradient step of a recipe config goes, and what a change of the step costs, side by side.

    python benchmarks/learner_profile.py [--steps 200] [--rounds 3] [--profile 30] [KEY=VALUE ...]
    python benchmarks/learner_profile.py 'env.image.size=[12,16]' network.hidden=64 threads=1 --variants torchrl,direct,compile

Builds the recipe's learner (``make_learner``) for the config, fills a replay buffer with 800 frames
of real flight, then times ``--steps`` gradient steps (sampling included) of each variant in
alternating rounds, on the same learner:

- ``torchrl``: the loss is TorchRL's ``DQNLoss`` (``loss.impl=torchrl``);
- ``direct``: ``DirectDQNLoss`` (``loss.impl=direct``);
- ``compile``: ``DQNLoss`` with the network's forward under ``torch.compile`` (compiled before the
  rounds; the compile time is printed apart).

With ``--profile N`` it first prints ``torch.profiler``'s table of N steps of the first variant (the
operators by their own CPU time). Last line: ``<variant>_ms=<median> ... ratio_<variant>=<first / it>``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parent.parent
VARIANTS = ("torchrl", "direct", "compile")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--profile", type=int, default=0, metavar="N", help="profile N steps of the first variant")
    ap.add_argument("--variants", default="torchrl,direct", help=f"comma-separated, of {', '.join(VARIANTS)}")
    args, overrides = ap.parse_known_args()
    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    bad = [v for v in names if v not in VARIANTS]
    if bad or not names:
        ap.error(f"--variants {args.variants!r}: each must be one of {', '.join(VARIANTS)}")
    if args.steps < 1 or args.rounds < 1 or args.profile < 0:
        ap.error("--steps and --rounds must be >= 1, --profile >= 0")
    warnings.filterwarnings("ignore")
    from torchrl.collectors import Collector
    from torchrl.envs import RewardSum

    from vertinav.training.builders import make_learner, make_loss_fn, make_replay, make_train_env
    from vertinav.training.config import validate
    from vertinav.training.learner import gradient_step

    with initialize_config_dir(str(ROOT / "recipes" / "config"), version_base="1.3"):
        cfg = compose("d3qn", overrides=overrides)
    validate(cfg)
    torch.set_num_threads(int(cfg.threads))
    env = make_train_env(cfg.env)
    env.append_transform(RewardSum())
    env.set_seed(0)
    torch.manual_seed(0)
    net, _, policy, loss_module, updater, opt = make_learner(cfg, env)
    buffer, _ = make_replay(OmegaConf.create({"size": 5000}), int(cfg.optim.batch_size), cfg.loss, cfg.augment)
    collector = Collector(env, policy, frames_per_batch=16, total_frames=800, device="cpu")
    keys = ["pixels", "action", ("next", "pixels"), ("next", "reward"), ("next", "done"), ("next", "terminated")]
    for data in collector:
        buffer.extend(data.reshape(-1).select(*keys))
    collector.shutdown()
    fns = {}
    # the direct loss copies the network for its target: before any compiled forward is set on it
    for name in sorted(names, key=lambda n: n == "compile"):
        if name == "compile":
            compiled = torch.compile(net.forward, dynamic=False)
            net.forward = compiled
            t = time.perf_counter()
            gradient_step(loss_module, opt, updater, buffer.sample(), float(cfg.optim.max_grad_norm))
            print(f"compile: {time.perf_counter() - t:.1f} s for the first step", flush=True)
            fns[name] = loss_module
        else:
            fns[name] = make_loss_fn({"impl": name}, loss_module, net)
    if "compile" in names:  # the other variants run the plain forward: compiled only when its variant runs
        plain = type(net).forward.__get__(net)

        def use(name):
            net.forward = compiled if name == "compile" else plain
    else:
        def use(name):
            pass

    def steps(name, n):
        use(name)
        for _ in range(n):
            gradient_step(fns[name], opt, updater, buffer.sample(), float(cfg.optim.max_grad_norm))

    if args.profile:
        from torch.profiler import ProfilerActivity, profile

        steps(names[0], 10)
        with profile(activities=[ProfilerActivity.CPU]) as prof:
            steps(names[0], args.profile)
        print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=20))
    ms = {name: [] for name in names}
    for r in range(args.rounds):
        for name in names:
            steps(name, 10)
            t = time.perf_counter()
            steps(name, args.steps)
            ms[name].append(1e3 * (time.perf_counter() - t) / args.steps)
            print(f"round {r}: {name} {ms[name][-1]:.2f} ms a step", flush=True)
    med = {name: statistics.median(v) for name, v in ms.items()}
    first = med[names[0]]
    print(f"config=d3qn overrides={overrides} params={sum(p.numel() for p in net.parameters())}")
    print(" ".join([f"{n}_ms={v:.2f}" for n, v in med.items()] + [f"ratio_{n}={first / v:.2f}" for n in names[1:]
                                                                    for v in [med[n]]]))


if __name__ == "__main__":
    sys.exit(main())
