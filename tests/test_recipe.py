"""End-to-end: the smoke recipe trains, checkpoints atomically, resumes, repeats with a seed; bad input errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from vertinav.policy import CheckpointError, load_checkpoint, load_q_network
from script_loader import load_script

ROOT = Path(__file__).resolve().parent.parent
CONFIG_DIR = str(ROOT / "recipes" / "config")


RECIPE = load_script("recipes/d3qn.py")


def run_smoke(run_dir, *overrides):
    with initialize_config_dir(CONFIG_DIR, version_base="1.3"):
        cfg = compose("smoke", overrides=[f"run_dir={run_dir}", "logger.eval_interval=0", *overrides])
    return RECIPE.main(cfg)


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("smoke")
    counters = run_smoke(run_dir)
    return run_dir, counters


def test_smoke_trains_and_logs(smoke_run):
    run_dir, counters = smoke_run
    assert counters["frames"] == 320
    assert counters["updates"] > 0 and counters["episodes"] > 0
    ckpt = load_checkpoint(run_dir / "checkpoint.pt")
    assert ckpt["counters"]["frames"] == 320
    for name in ("episode_return", "loss", "eps", "term_high_speed", "updates_per_s"):
        assert (run_dir / "logs" / "scalars" / f"{name}.csv").stat().st_size > 0, name
    assert not list(run_dir.glob("*.tmp")), "atomic write left a temp file"


def test_snapshots_keep_every_interval(smoke_run):
    run_dir, _ = smoke_run
    snaps = sorted(p.name for p in (run_dir / "snapshots").glob("*.pt"))
    assert snaps == ["frames_0000160.pt", "frames_0000320.pt"]  # checkpoint.interval = 160, 320 frames
    net, info = load_q_network(run_dir / "snapshots" / snaps[-1])
    final = load_checkpoint(run_dir / "checkpoint.pt")
    for k, v in net.state_dict().items():
        assert torch.equal(v, final["model"][k]), k
    assert info["counters"]["frames"] == 320


def test_checkpoint_rebuilds_network(smoke_run):
    run_dir, _ = smoke_run
    net, info = load_q_network(run_dir / "checkpoint.pt")
    assert info["frames"] == 6 and len(info["actions"]) == 10
    q = net(torch.zeros(2, 6, info["height"], info["width"], dtype=torch.uint8))
    assert q.shape == (2, 10) and torch.isfinite(q).all()


def test_resume_continues_counters(tmp_path):
    first = run_smoke(tmp_path, "collector.total_frames=160")
    assert first["frames"] == 160
    before = load_checkpoint(tmp_path / "checkpoint.pt")
    second = run_smoke(tmp_path, "collector.total_frames=320")
    assert second["frames"] == 320
    assert second["updates"] > first["updates"] and second["episodes"] >= first["episodes"]
    after = load_checkpoint(tmp_path / "checkpoint.pt")
    changed = [k for k in before["model"] if not torch.equal(before["model"][k], after["model"][k])]
    assert changed, "resumed training did not update the weights"
    assert run_smoke(tmp_path, "collector.total_frames=320")["frames"] == 320  # already complete: no-op


def test_same_seed_same_weights(tmp_path, smoke_run):
    run_dir, _ = smoke_run
    run_smoke(tmp_path)
    a = load_checkpoint(run_dir / "checkpoint.pt")["model"]
    b = load_checkpoint(tmp_path / "checkpoint.pt")["model"]
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_other_seed_other_weights(tmp_path, smoke_run):
    run_dir, _ = smoke_run
    run_smoke(tmp_path, "seed=1")
    a = load_checkpoint(run_dir / "checkpoint.pt")["model"]
    b = load_checkpoint(tmp_path / "checkpoint.pt")["model"]
    assert any(not torch.equal(a[k], b[k]) for k in a)


def test_corrupt_checkpoint_is_named(tmp_path):
    (tmp_path / "checkpoint.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="corrupt"):
        run_smoke(tmp_path)


def test_truncated_checkpoint_is_named(tmp_path, smoke_run):
    run_dir, _ = smoke_run
    data = (run_dir / "checkpoint.pt").read_bytes()
    (tmp_path / "checkpoint.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="corrupt"):
        run_smoke(tmp_path)


def test_missing_init_checkpoint(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        run_smoke(tmp_path, f"checkpoint.init_from={tmp_path / 'nope.pt'}")


def test_checkpoint_of_other_network_is_refused(tmp_path, smoke_run):
    run_dir, _ = smoke_run
    with pytest.raises(CheckpointError, match="does not fit"):
        run_smoke(tmp_path, f"checkpoint.init_from={run_dir / 'checkpoint.pt'}", "network.hidden=32")


def test_network_keys_the_env_decides_are_refused():
    """The recipe's network has no frames / num_actions: the env decides them; '+' cannot add them."""
    from vertinav.training.config import ConfigError, check_overrides

    for override in ("+network.frames=4", "+network.num_actions=7"):
        with pytest.raises(ConfigError, match="adds a key nothing reads"):
            check_overrides([override])


def test_make_model_names_both_numbers_on_a_mismatch():
    """Called as a library with a plain dict, make_model still checks frames and actions against the env."""
    from vertinav.envs import make_env
    from vertinav.training.builders import make_model

    env = make_env({"sim": {"camera": {"height": 12, "width": 16}}})
    with pytest.raises(ValueError, match="network.frames=4 but the env stacks 6"):
        make_model({"frames": 4, "hidden": 8, "channels": [4, 4, 4]}, env)
    with pytest.raises(ValueError, match="network.num_actions=7 but the env has 10"):
        make_model({"num_actions": 7, "hidden": 8, "channels": [4, 4, 4]}, env)


def test_unknown_key_is_an_error_naming_it(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "recipes" / "d3qn.py"), "--config-name", "smoke",
                          f"run_dir={tmp_path}", "optim.bogus_key=1"], capture_output=True, text=True, timeout=120)
    assert out.returncode != 0
    assert "bogus_key" in out.stderr + out.stdout


def test_export_policy_is_slim_and_loads(tmp_path, smoke_run):
    from vertinav.policy import export_policy

    run_dir, _ = smoke_run
    dst = export_policy(run_dir / "checkpoint.pt", tmp_path / "policy.pt", note="smoke")
    assert dst.stat().st_size < (run_dir / "checkpoint.pt").stat().st_size / 2
    net, info = load_q_network(dst)
    full, _ = load_q_network(run_dir / "checkpoint.pt")
    x = torch.randint(0, 255, (3, 6, info["height"], info["width"]), dtype=torch.uint8)
    assert torch.equal(net(x), full(x))


def test_describe_policy_names_reward_readings_and_input():
    from vertinav.policy import describe_policy

    text = describe_policy(ROOT / "checkpoints" / "d3qn_proposed.pt")
    assert "reward: proposed" in text and "clearance_gating" in text and "weight: 0.1" in text
    assert "6 frames of 36 x 48 depth" in text and "10 actions" in text
    out = subprocess.run([sys.executable, str(ROOT / "recipes" / "export_policy.py"),
                          "mode=describe", f"src={ROOT / 'checkpoints' / 'd3qn_baseline.pt'}"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "reward: baseline, readings: []" in out.stdout


# The combined reading with a 48 x 64 camera, as overrides (the named configs are in studies/config).
COMBINED = ["env.sim.reward_readings=[clearance_gating,cruise_altitude,{swept_path:{half_width:0.5}},"
            "{face_toward_cruise:{min_span_deg:36}}]", "env.sim.terminate_on_lidar=false"]
CAM64 = ["+env.sim.camera.height=48", "+env.sim.camera.width=64", "env.image.size=null"]  # as studies/config/combined_cam64.yaml


def test_cam64_recipe_trains_on_48x64_frames(tmp_path):
    with initialize_config_dir(CONFIG_DIR, version_base="1.3"):
        cfg = compose("smoke", overrides=[f"run_dir={tmp_path}", "logger.eval_interval=0", *COMBINED, *CAM64])
    RECIPE.main(cfg)
    _, info = load_q_network(tmp_path / "checkpoint.pt")
    assert (info["height"], info["width"]) == (48, 64)
    assert info["camera"]["height"] == 48 and info["camera"]["width"] == 64
