"""Learner micro-benchmark: parameter count and forward / forward+backward time.

Batch 32 of 6 uint8 depth frames, 10 actions (§IV-A), for each architecture /
shift variant at the recipe's default size (36 x 48, conv 8-16-16, 128 hidden)
and at the first, larger sizing (48 x 64, conv 16-32-32, 256 hidden) for the
ratio.  CPU, 2 threads.

    python benchmarks/learner_micro.py [--batch 32] [--iters 10] [--rounds 3]

(with the package installed, or ``PYTHONPATH=.`` from the repository root).
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from vertinav.modules import make_q_network

SMALL = {"channels": [8, 16, 16], "hidden": 128}  # recipes/config/d3qn.yaml
VARIANTS = {  # name: (network config, (height, width))
    "tsm-forward": ({"arch": "tsm", "shift": "forward", **SMALL}, (36, 48)),
    "tsm-bidirectional": ({"arch": "tsm", "shift": "bidirectional", **SMALL}, (36, 48)),
    "tsm-none": ({"arch": "tsm", "shift": "none", **SMALL}, (36, 48)),
    "stacked": ({"arch": "stacked", **SMALL}, (36, 48)),
    "tsm-forward-large-48x64": ({"arch": "tsm", "shift": "forward", "channels": [16, 32, 32], "hidden": 256},
                                (48, 64)),
}


def _time_ms(fn, iters: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    t0 = time.perf_counter()
    for _ in range(iters):
        fn()
    return (time.perf_counter() - t0) / iters * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--iters", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    for name in ("batch", "iters", "rounds", "threads"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    inputs = {name: torch.randint(0, 256, (args.batch, 6, *hw), dtype=torch.uint8) for name, (_, hw) in VARIANTS.items()}
    print(
        f"torch={torch.__version__} threads={torch.get_num_threads()} "
        f"batch={args.batch} frames=6 actions=10 iters={args.iters} "
        f"rounds={args.rounds} (median)"
    )
    nets = {name: make_q_network(cfg, num_actions=10, height=hw[0], width=hw[1])
            for name, (cfg, hw) in VARIANTS.items()}
    # Process-wide warm-up (oneDNN kernels, allocator) before any timing, so the
    # first variant is not penalised.
    for name, net in nets.items():
        for _ in range(3):
            net(inputs[name]).square().mean().backward()
    # Interleaved rounds, median per variant: robust to a shared, noisy CPU.
    times: dict[str, dict[str, list[float]]] = {n: {"fwd": [], "fwdbwd": []} for n in nets}
    for _ in range(args.rounds):
        for name, net in nets.items():

            def fwd(net=net, pixels=inputs[name]):
                with torch.no_grad():
                    net(pixels)

            def fwdbwd(net=net, pixels=inputs[name]):
                net.zero_grad(set_to_none=True)
                net(pixels).square().mean().backward()

            times[name]["fwd"].append(_time_ms(fwd, args.iters))
            times[name]["fwdbwd"].append(_time_ms(fwdbwd, args.iters))
    for name, net in nets.items():
        params = sum(p.numel() for p in net.parameters())
        fwd_ms = statistics.median(times[name]["fwd"])
        fwdbwd_ms = statistics.median(times[name]["fwdbwd"])
        h, w = VARIANTS[name][1]
        print(f"{name:24s} {h}x{w} params={params} fwd_ms={fwd_ms:.2f} fwdbwd_ms={fwdbwd_ms:.2f}")
    ratio = statistics.median(times["tsm-forward-large-48x64"]["fwdbwd"]) / statistics.median(
        times["tsm-forward"]["fwdbwd"])
    print(f"default TSM fwd+bwd is {ratio:.1f}x faster than the large 48x64 sizing")


if __name__ == "__main__":
    main()
