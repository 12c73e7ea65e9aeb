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
    """``--config-name fast`` (the README's line): one Ray collector a batch ahead, the direct loss, 12 x 16 frames."""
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
