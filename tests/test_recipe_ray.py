"""The training recipe with remote collectors on Ray (collector.backend=ray) trains to the end."""

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ray", reason="collector.backend=ray needs the ray extra: pip install -e '.[ray]'")

ROOT = Path(__file__).resolve().parent.parent


def test_smoke_recipe_trains_with_two_ray_collectors(tmp_path):
    from vertinav.policy import load_checkpoint

    out = subprocess.run([sys.executable, str(ROOT / "recipes" / "d3qn.py"), "--config-name", "smoke",
                          f"run_dir={tmp_path}", "collector.backend=ray", "collector.num_collectors=2",
                          "collector.total_frames=96", "collector.init_random_frames=32", "logger.eval_interval=0",
                          "checkpoint.interval=48"],
                         capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    ckpt = load_checkpoint(tmp_path / "checkpoint.pt")
    assert ckpt["counters"]["frames"] == 96 and ckpt["counters"]["updates"] > 0
    assert ckpt["env"] is None and ckpt["collector"] is None  # the drones live in the remote collectors


def test_the_fast_recipe_trains_and_its_policy_file_is_the_12_x_16_network(tmp_path):
    """``--config-name fast`` (the README's line): one Ray collector a batch ahead, the direct loss, 12 x 16 frames
    into 4 x 4 patch convolutions of 16 channels."""
    from vertinav.policy import load_checkpoint, load_q_network

    out = subprocess.run([sys.executable, str(ROOT / "recipes" / "d3qn.py"), "--config-name", "fast",
                          f"run_dir={tmp_path}", "collector.total_frames=128", "collector.init_random_frames=64",
                          "logger.eval_interval=0", "checkpoint.interval=64", "buffer.size=1000"],
                         capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    ckpt = load_checkpoint(tmp_path / "checkpoint.pt")
    assert ckpt["counters"]["frames"] == 128 and ckpt["counters"]["updates"] == 8 * 5  # batches at 64..128 frames
    net, _ = load_q_network(tmp_path / "checkpoint.pt")
    assert (net.height, net.width) == (12, 16) and net.head.fc.out_features == 64
    assert net.geometry == "patch4" and net.channels == (16, 16, 16) and (net.feat_h, net.feat_w) == (2, 2)


def test_the_training_benchmark_times_the_learner_beside_a_prefetching_ray_collector():
    """``benchmarks/train_throughput.py collector.backend=ray collector.prefetch=true``: the recipe's remote
    collector steps the drones while the learner learns; the frames and gradient steps it counts keep the
    recipe's update-to-data ratio (4 per 16 frames here), and it reports the learner's waits and pushes."""
    import re

    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "train_throughput.py"), "--config-name", "smoke",
                          "--frames", "64", "optim.updates_per_batch=4", "collector.backend=ray",
                          "collector.num_collectors=1", "collector.prefetch=true", "threads=1"],
                         capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    head = next(line for line in out.stdout.splitlines() if line.startswith("config=smoke"))
    frames, updates = (int(re.search(rf" {k}=(\d+)", head)[1]) for k in ("frames", "updates"))
    assert (frames, updates) == (64, 16) and "collector=ray+prefetch" in head
    assert re.search(r"^  wait .* s .* %$", out.stdout, re.M) and re.search(r"^  push .* s .* %$", out.stdout, re.M)
    last = out.stdout.strip().splitlines()[-1]
    assert re.fullmatch(r"frames_per_s=[0-9.]+ updates_per_s=[0-9.]+", last) and float(last.split("=")[1].split()[0]) > 0


def test_the_training_benchmark_s_remote_collector_acts_with_epsilon_0_3_from_its_first_frame(monkeypatch):
    """What the benchmark hands the recipe's ``make_collector``: the policy at epsilon 0.3 (as the serial loop
    and every revision measured fly), no random frames (``init_random_frames=0``: random actions would skip the
    network), the frames asked for and the entries the recipe's loop reads."""
    from script_loader import load_script

    import vertinav.training.collectors as collectors

    bench = load_script("benchmarks/train_throughput.py")
    seen = {}

    class Seen(Exception):
        pass

    def record(cfg, make_env_fn, policy, **kwargs):
        seen.update(random=int(cfg.collector.init_random_frames), total=int(cfg.collector.total_frames),
                    eps=float(policy[-1].eps), keys=kwargs["keys"], seed=kwargs["seed"])
        raise Seen

    monkeypatch.setattr(collectors, "make_collector", record)
    monkeypatch.setattr(sys, "argv", ["train_throughput.py", "--config-name", "smoke", "--frames", "48",
                                      "collector.backend=ray", "collector.num_collectors=1"])
    with pytest.raises(Seen):
        bench.main()
    assert seen == {"random": 0, "total": 48, "eps": pytest.approx(0.3), "keys": collectors.READ_KEYS, "seed": 0}
