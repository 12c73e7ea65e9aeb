"""The recipe's ``device`` key: checked up front everywhere; on a CUDA machine the smoke recipe trains there.

The GPU tests run only where ``torch.cuda.is_available()``; the checks of the key run everywhere (the
CUDA queries are replaced, so a GPU machine runs them the same way), and so does the check that the
learning phase makes every tensor on the learner's device (the CPU part of issue 52's item 4).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from vertinav.policy import load_checkpoint, load_q_network
from vertinav.training.config import ConfigError, compose_recipe, training_differences, validate
from script_loader import load_script

ROOT = Path(__file__).resolve().parent.parent
CUDA = torch.cuda.is_available()


def compose_smoke(*overrides):
    return compose_recipe("smoke", overrides)


@pytest.fixture
def cuda_count(monkeypatch):
    """Pretend this machine has ``n`` CUDA devices (``0``: none)."""
    def set_count(n: int):
        monkeypatch.setattr(torch.cuda, "is_available", lambda: n > 0)
        monkeypatch.setattr(torch.cuda, "device_count", lambda: n)
    return set_count


def test_the_default_is_the_cpu_and_passes():
    cfg = compose_smoke()
    assert cfg.device == "cpu"
    validate(cfg)


@pytest.mark.parametrize("value", ["gpu", "cuda0", "CUDA", "cuda:-1", "mps"])
def test_a_device_name_that_is_not_one_is_refused_naming_the_rule(value):
    with pytest.raises(ConfigError) as err:
        validate(compose_smoke(f"device={value}"))
    assert f"device='{value}': must be 'cpu', 'cuda' or 'cuda:N'" in str(err.value)


def test_cuda_on_a_machine_without_it_is_refused_before_anything_is_built(cuda_count):
    cuda_count(0)
    with pytest.raises(ConfigError, match=r"device='cuda': this machine has no CUDA device .* use device=cpu"):
        validate(compose_smoke("device=cuda"))


def test_a_cuda_index_past_the_last_device_is_refused(cuda_count):
    cuda_count(2)
    validate(compose_smoke("device=cuda:1"))
    with pytest.raises(ConfigError, match=r"device='cuda:2': this machine has 2 CUDA device\(s\), cuda:0 to cuda:1"):
        validate(compose_smoke("device=cuda:2"))


def test_a_cuda_learner_with_ray_collectors_is_refused(cuda_count):
    cuda_count(1)
    validate(compose_smoke("device=cuda"))
    with pytest.raises(ConfigError, match="collector.backend='ray': the remote collectors act on CPU copies"):
        validate(compose_smoke("device=cuda", "collector.backend=ray"))


def test_a_run_may_resume_on_another_device():
    saved = OmegaConf.to_container(compose_smoke(), resolve=True)
    moved = OmegaConf.to_container(compose_smoke("device=cuda"), resolve=True)
    assert training_differences(saved, moved) == []
    del saved["device"]  # a run from before the key existed resumes, on the CPU or elsewhere
    assert training_differences(saved, moved) == []


def test_the_benchmark_refuses_cuda_without_it_in_one_line():
    if CUDA:
        pytest.skip("this machine has CUDA")
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "train_throughput.py"), "--frames", "16",
                          "device=cuda"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode != 0
    assert out.stderr.strip().splitlines() == [
        "train_throughput: device='cuda': this machine has no CUDA device (torch.cuda.is_available() is False); "
        "use device=cpu"]


def test_a_tensor_made_without_a_device_is_caught_when_the_default_device_is_meta():
    """The check the next test relies on: a tensor made without a device lands on the default device."""
    learner = torch.ones(3)  # the learner's device
    with torch.device("meta"):
        assert torch.ones(3).device.type == "meta" and torch.ones(3, device=learner.device).device.type == "cpu"
        with pytest.raises(RuntimeError, match="device"):
            torch.ones(3) + learner  # what device=cuda would do with a CPU tensor made without a device


@pytest.mark.parametrize("impl", ["torchrl", "direct"])
def test_the_learning_phase_makes_every_tensor_on_the_learners_device(tmp_path, monkeypatch, impl):
    """What device=cuda relies on, run on the CPU: every tensor of the recipe's learning phase (replay
    sampling, n-step targets, the loss, the gradient clip, Adam, the target update, the random shift,
    shrink-and-perturb) is made on the device of the tensors it comes from or on the ``device`` argument,
    none on the default device. The default device is ``meta`` during each learning phase of a CPU run:
    a tensor made there without a device would be a meta tensor, and mixing it with the learner's raises."""
    recipe = load_script("recipes/d3qn.py")
    real, phases = recipe.learn, []

    def learn_with_meta_default(state, loss_fn, device, *args):
        assert device == torch.device("cpu")
        with torch.device("meta"):
            phases.append(device)
            return real(state, loss_fn, device, *args)
    monkeypatch.setattr(recipe, "learn", learn_with_meta_default)
    cfg = compose_smoke(f"run_dir={tmp_path}", "logger.eval_interval=0", "collector.total_frames=128",
                        f"loss.impl={impl}", "augment.random_shift=2", "optim.reset_interval=2")
    counters = recipe.main(cfg)
    assert counters["frames"] == 128 and counters["updates"] == len(phases) * cfg.optim.updates_per_batch > 0
    q = torch.load(tmp_path / "checkpoint.pt", weights_only=True)["model"]
    assert all(t.device.type == "cpu" and torch.isfinite(t).all() for t in q.values())


@pytest.mark.skipif(not CUDA, reason="needs a CUDA device")
def test_the_smoke_recipe_trains_on_cuda_resumes_and_exports_cpu_weights(tmp_path):
    recipe = load_script("recipes/d3qn.py")
    run_dir = tmp_path / "gpu"
    cfg = compose_smoke(f"run_dir={run_dir}", "device=cuda", "collector.total_frames=160")
    counters = recipe.main(cfg)
    assert counters["frames"] == 160 and counters["updates"] > 0
    raw = torch.load(run_dir / "checkpoint.pt", weights_only=True)  # no map_location: as written
    for part in ("model", "loss", "exploration"):
        assert all(t.device.type == "cpu" for t in raw[part].values()), part
    assert all(t.device.type == "cpu" for s in raw["optimizer"]["state"].values() for t in s.values()
               if isinstance(t, torch.Tensor))
    load_checkpoint(run_dir / "checkpoint.pt")  # its content hash holds
    cfg = compose_smoke(f"run_dir={run_dir}", "device=cuda")  # resume there, on to 320 frames
    assert recipe.main(cfg)["frames"] == 320
    net, _ = load_q_network(run_dir / "snapshots" / "frames_0000320.pt")  # a slim file flies on the CPU
    q = net(torch.zeros(1, *cfg_pixels(cfg), dtype=torch.uint8))
    assert q.shape == (1, net.num_actions) and torch.isfinite(q).all()


@pytest.mark.skipif(not CUDA, reason="needs a CUDA device")
def test_the_benchmark_runs_on_cuda():
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "train_throughput.py"), "--frames", "320",
                          "device=cuda"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    last = out.stdout.strip().splitlines()[-1]
    assert last.startswith("frames_per_s=") and float(last.split()[0].split("=")[1]) > 0


def cfg_pixels(cfg) -> tuple[int, int, int]:
    from vertinav.training.builders import make_train_env

    return tuple(make_train_env(cfg.env).observation_spec["pixels"].shape[-3:])
