"""Per-frame CPU latency of the deployed policy: depth frame in -> velocity command out.

    python benchmarks/deploy_latency.py [--checkpoint CKPT] [--frames 500] [--threads 1]

Times ``PolicyRunner.step`` (frame checks, DepthToImage, the 6-frame history, the
TSM Q network, argmax, envelope clamp, Twist conversion) on random metric depth
frames at the network's resolution (default 36 x 48), one thread. Without
``--checkpoint`` it uses a randomly initialised network of the default recipe's
size (recipes/config/d3qn.yaml: channels [8, 16, 16], hidden 128); the weights do
not change the cost. The depth estimator is not included (it depends on the
model: see docs/deploy.md). Last line: ``latency_ms_median=<x> latency_ms_p99=<y>``.
Goal: <= 10 ms.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import yaml


def _int_at_least(low: int):
    """An argparse type: an integer >= ``low`` (a bad value is one usage line, exit 2)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text[:40]!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value
    return parse


def default_checkpoint(path: Path, height: int = 36, width: int = 48) -> Path:
    from vertinav.modules import make_q_network
    from vertinav.policy import save_atomic

    recipe_path = Path(__file__).resolve().parents[1] / "recipes" / "config" / "d3qn.yaml"
    recipe = yaml.safe_load(recipe_path.read_text()) if recipe_path.exists() else {}
    net_cfg = dict(recipe.get("network") or {"arch": "tsm", "shift": "forward", "channels": [8, 16, 16],
                                             "hidden": 128})
    torch.manual_seed(0)
    net = make_q_network(net_cfg, num_actions=10, frames=6, height=height, width=width)
    cfg = {"env": {"frames": 6, "image": {"mode": "scale", "min_depth": 0.1, "max_depth": 6.0, "size": None},
                   "sim": {}}, "network": net_cfg}
    save_atomic({"format": "vertinav-d3qn-1", "config": yaml.safe_dump(cfg), "model": net.state_dict()}, path)
    return path


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", type=Path, default=None)
    p.add_argument("--frames", type=_int_at_least(1), default=500)
    p.add_argument("--warmup", type=_int_at_least(0), default=50)
    p.add_argument("--threads", type=_int_at_least(1), default=1)
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    torch.set_num_threads(args.threads)

    from vertinav.deploy.runner import PolicyRunner
    from vertinav.policy import CheckpointError

    with tempfile.TemporaryDirectory() as tmp:
        ckpt = args.checkpoint or default_checkpoint(Path(tmp) / "checkpoint.pt")
        try:
            runner = PolicyRunner(ckpt)
        except (CheckpointError, ValueError) as err:
            raise SystemExit(f"deploy_latency: {err}") from None
    h, w = runner.input_shape
    rng = np.random.default_rng(0)
    frames = rng.uniform(0.2, 6.0, (args.warmup + args.frames, h, w)).astype(np.float32)
    period = runner.control_period
    times = []
    for k, frame in enumerate(frames):
        t0 = time.perf_counter()
        cmd = runner.step(frame, k * period)
        dt = time.perf_counter() - t0
        if cmd.status != "ok":
            raise RuntimeError(f"frame {k}: {cmd.status} ({cmd.reason}: {cmd.detail})")
        if k >= args.warmup:
            times.append(dt * 1e3)
    t = np.asarray(times)
    med, p99 = float(np.median(t)), float(np.percentile(t, 99))
    net_params = sum(p.numel() for p in runner.net.parameters())
    print(f"PolicyRunner.step at {h}x{w}, {runner.frames} frames, {net_params} parameters, "
          f"{args.threads} thread(s), {len(t)} frames (after {args.warmup} warm-up)")
    print(f"min {t.min():.3f} ms, mean {t.mean():.3f} ms, max {t.max():.3f} ms")
    print(f"latency_ms_median={med:.3f} latency_ms_p99={p99:.3f}")
    return {"median_ms": med, "p99_ms": p99, "times_ms": t}


if __name__ == "__main__":
    main()
