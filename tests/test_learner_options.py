"""The learner's options: LayerNorm in the Q network (PQN), the convolutions' geometry, DrQ's random shift,
BBF's shrink-and-perturb, the fused Adam."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from vertinav.modules import make_q_network
from vertinav.modules.q_network import GEOMETRIES, ChannelLayerNorm
from vertinav.policy import load_checkpoint, load_q_network
from vertinav.training.augment import RandomShift, random_shift
from vertinav.training.resets import shrink_and_perturb
from script_loader import load_script

ROOT = Path(__file__).resolve().parent.parent
SMALL = {"channels": [4, 8, 8], "hidden": 16}


# ------------------------------------------------------------------------------------------- LayerNorm
def test_channel_layer_norm_normalises_each_pixel_over_its_channels():
    torch.manual_seed(0)
    x = torch.randn(3, 5, 4, 6) * 7 + 2
    norm = ChannelLayerNorm(5)
    with torch.no_grad():
        norm.norm.weight.uniform_(0.5, 2.0)
        norm.norm.bias.uniform_(-1.0, 1.0)
    mean = x.mean(1, keepdim=True)
    var = x.var(1, unbiased=False, keepdim=True)
    want = (x - mean) / torch.sqrt(var + 1e-5) * norm.norm.weight[:, None, None] + norm.norm.bias[:, None, None]
    for layout in (torch.contiguous_format, torch.channels_last):
        torch.testing.assert_close(norm(x.contiguous(memory_format=layout)), want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("arch", ["tsm", "stacked"])
def test_layer_norm_makes_the_q_values_blind_to_the_scale_of_a_layer(arch):
    """With a LayerNorm after every conv, scaling conv1 (weights and bias) by 10 leaves Q unchanged;
    without norms it does not. The paper network keeps its parameter names, so checkpoints still load."""
    cfg = {**SMALL, "arch": arch, "shift": "forward" if arch == "tsm" else "none"}
    pixels = torch.randint(0, 256, (4, 6, 36, 48), dtype=torch.uint8)
    for norm, blind in (("layer", True), ("none", False)):
        torch.manual_seed(0)
        net = make_q_network({**cfg, "norm": norm}, height=36, width=48)
        q = net(pixels)
        with torch.no_grad():
            net.conv1.weight.mul_(10.0)
            net.conv1.bias.mul_(10.0)
        same = torch.allclose(net(pixels), q, rtol=0, atol=2e-3)  # LayerNorm eps: ~3e-4
        assert same == blind, norm
    torch.manual_seed(0)
    plain = make_q_network(cfg, height=36, width=48)
    normed = make_q_network({**cfg, "norm": "layer"}, height=36, width=48)
    assert set(plain.state_dict()) < set(normed.state_dict())
    assert {k for k in normed.state_dict() if "norm" in k} == set(normed.state_dict()) - set(plain.state_dict())


def test_an_unknown_norm_is_refused():
    with pytest.raises(ValueError, match="norm must be one of"):
        make_q_network({**SMALL, "norm": "batch"}, height=36, width=48)


# -------------------------------------------------------------------------------------- conv geometry
@pytest.mark.parametrize("arch", ["tsm", "stacked"])
def test_both_geometries_end_on_the_same_feature_grid_with_their_own_kernels(arch):
    cfg = {**SMALL, "arch": arch, "shift": "forward" if arch == "tsm" else "none"}
    pixels = torch.randint(0, 256, (2, 6, 24, 32), dtype=torch.uint8)
    for name, geometry in GEOMETRIES.items():
        net = make_q_network({**cfg, "geometry": name}, height=24, width=32)
        assert (net.feat_h, net.feat_w) == (3, 4), name
        got = [(c.kernel_size[0], c.stride[0], c.padding[0]) for c in (net.conv1, net.conv2, net.conv3)]
        assert tuple(got) == geometry, name
        assert net(pixels).shape == (2, 10)
    assert make_q_network({**cfg, "geometry": "patch4"}, height=36, width=48).feat_h == 5  # 36 -> 9 -> 9 -> 5


def test_a_patch4_conv1_feature_sees_its_own_4x4_patch_only():
    """Stride 4 and kernel 4, no padding: a pixel changes the conv1 output at its own patch, nowhere else
    (stride2's 5x5 kernel of stride 2 reaches the neighbours)."""
    torch.manual_seed(0)
    frames = torch.rand(1, 1, 24, 32)
    poked = frames.clone()
    poked[0, 0, 9, 14] += 1.0  # patch row 9 // 4 = 2, column 14 // 4 = 3
    for name, touched in (("patch4", {(2, 3)}), ("stride2", None)):
        conv1 = make_q_network({**SMALL, "geometry": name}, height=24, width=32).conv1
        with torch.no_grad():
            diff = (conv1(poked) - conv1(frames)).abs().amax(1)[0]
        changed = {tuple(ij) for ij in torch.nonzero(diff > 0).tolist()}
        if touched is None:
            assert len(changed) > 1
        else:
            assert changed == touched


def test_an_unknown_geometry_is_refused():
    with pytest.raises(ValueError, match="geometry must be one of"):
        make_q_network({**SMALL, "geometry": "patch8"}, height=24, width=32)


# ---------------------------------------------------------------------------------------- fused Adam
def test_the_fused_adam_steps_as_the_per_tensor_loop_does():
    """make_optimizer's fused Adam against torch's for-loop Adam from the same weights and gradients."""
    from vertinav.training.builders import make_optimizer

    torch.manual_seed(0)
    net = make_q_network(SMALL, height=24, width=32)
    twin = copy.deepcopy(net)
    fused = make_optimizer(net, OmegaConf.create({"lr": 1e-3}))
    loop = torch.optim.Adam(twin.parameters(), lr=1e-3, foreach=False, fused=False)
    assert fused.param_groups[0]["fused"] and fused.param_groups[0]["lr"] == 1e-3
    for step in range(5):
        pixels = torch.randint(0, 256, (8, 6, 24, 32), dtype=torch.uint8, generator=torch.Generator().manual_seed(step))
        for model, opt in ((net, fused), (twin, loop)):
            opt.zero_grad()
            model(pixels).square().mean().backward()
            opt.step()
    for a, b in zip(net.parameters(), twin.parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-6)
    torch.manual_seed(0)
    start = make_q_network(SMALL, height=24, width=32)
    moved = max(float((a - s).abs().max()) for a, s in zip(net.parameters(), start.parameters()))
    assert moved > 1e-4  # the five steps moved the weights: the comparison is not of two untouched copies


# ------------------------------------------------------------------- several seeds as one grouped network
def test_the_grouped_benchmark_network_computes_what_the_separate_networks_do():
    """benchmarks/learner_grouped.py times K networks against one grouped network: the same work only
    if the grouped one gives each seed's Q values and gradients (here checked on its input layer)."""
    bench = load_script("benchmarks/learner_grouped.py")
    torch.manual_seed(0)
    nets = [make_q_network({"channels": list(bench.CH), "hidden": bench.HIDDEN}, height=bench.H, width=bench.W)
            for _ in range(3)]
    grouped = bench.GroupedTSM.from_networks(nets)
    pixels = torch.randint(0, 256, (3, 5, bench.T, bench.H, bench.W), dtype=torch.uint8)
    q_grouped = grouped(pixels)
    q_separate = torch.stack([net(pixels[i]) for i, net in enumerate(nets)])
    assert q_grouped.shape == (3, 5, bench.ACTIONS)
    torch.testing.assert_close(q_grouped, q_separate, rtol=0, atol=1e-5)
    assert float((q_separate[0] - q_separate[1]).abs().max()) > 1e-3  # three different networks, not one
    q_grouped.square().sum().backward()
    q_separate.square().sum().backward()
    torch.testing.assert_close(grouped.conv1.weight.grad, torch.cat([n.conv1.weight.grad for n in nets]),
                               rtol=1e-4, atol=1e-6)


# ------------------------------------------------------------------------------------------ random shift
def _stack(b=8, t=6, h=10, w=12):
    frame = torch.arange(h * w, dtype=torch.int64).reshape(h, w)
    return (frame[None, None] + 1000 * torch.arange(t)[None, :, None, None]).expand(b, t, h, w).clone()


def _recover_shift(out, src, pad):
    """The (dy, dx) with out == src shifted by (dy, dx) under replicate padding, or None."""
    h, w = src.shape[-2:]
    for dy in range(-pad, pad + 1):
        for dx in range(-pad, pad + 1):
            rows = (torch.arange(h) + dy).clamp(0, h - 1)
            cols = (torch.arange(w) + dx).clamp(0, w - 1)
            if torch.equal(out, src[..., rows[:, None], cols[None, :]]):
                return dy, dx
    return None


def test_random_shift_moves_each_stack_as_a_whole_by_at_most_pad():
    src = _stack()
    torch.manual_seed(1)
    out = random_shift(src, 3)
    assert out.shape == src.shape and out.dtype == src.dtype
    shifts = []
    for i in range(src.shape[0]):
        found = _recover_shift(out[i], src[i], 3)  # all 6 frames of a stack by the same shift
        assert found is not None, i
        shifts.append(found)
    assert len(set(shifts)) > 1, "every stack got the same shift"
    assert random_shift(src, 0) is src


def test_random_shift_keeps_uint8_and_is_reproducible_from_the_seed():
    src = torch.randint(0, 256, (32, 6, 36, 48), dtype=torch.uint8)
    torch.manual_seed(7)
    a = random_shift(src, 4)
    torch.manual_seed(7)
    b = random_shift(src, 4)
    assert a.dtype == torch.uint8 and torch.equal(a, b) and not torch.equal(a, src)


def test_the_buffer_transform_shifts_samples_not_storage():
    src = _stack(b=16)
    data = TensorDict({"pixels": src.clone(), "next": {"pixels": src.clone()}, "i": torch.arange(16)}, [16])
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(16), batch_size=16, transform=RandomShift(2))
    buffer.extend(data)
    torch.manual_seed(0)
    sample = buffer.sample()
    assert torch.equal(buffer.storage[:]["pixels"], src)  # the stored stacks are untouched
    differ = 0
    for j in range(16):
        orig = src[sample["i"][j]]
        s_obs = _recover_shift(sample["pixels"][j], orig, 2)
        s_next = _recover_shift(sample["next", "pixels"][j], orig, 2)
        assert s_obs is not None and s_next is not None
        differ += s_obs != s_next
    assert differ > 0, "obs and next obs must draw their shifts independently"
    with pytest.raises(ValueError, match="pad"):
        RandomShift(0)


# ------------------------------------------------------------------------------------- shrink and perturb
def test_shrink_and_perturb_is_the_mix_of_the_weights_and_a_fresh_init():
    torch.manual_seed(0)
    net = make_q_network(SMALL, height=36, width=48)
    with torch.no_grad():
        for p in net.parameters():
            p.add_(1.0)  # trained weights: far from any init
    before = {k: v.clone() for k, v in net.state_dict().items()}
    ids = [id(p) for p in net.parameters()]
    torch.manual_seed(5)
    fresh = shrink_and_perturb(copy.deepcopy(net), 0.0).state_dict()  # a full reset: the fresh init itself
    assert not any(torch.equal(fresh[k], before[k]) for k in before if k.endswith("weight"))
    torch.manual_seed(5)
    shrink_and_perturb(net, 0.5)
    assert [id(p) for p in net.parameters()] == ids  # optimiser and loss module keep their tensors
    for k, v in net.state_dict().items():
        torch.testing.assert_close(v, 0.5 * before[k] + 0.5 * fresh[k])
    kept = {k: v.clone() for k, v in net.state_dict().items()}
    shrink_and_perturb(net, 1.0)
    assert all(torch.equal(v, kept[k]) for k, v in net.state_dict().items())
    with pytest.raises(ValueError, match="shrink"):
        shrink_and_perturb(net, 1.5)


# --------------------------------------------------------------------------------------- in the recipe
def _recipe():
    return load_script("recipes/d3qn.py")


def test_the_recipe_trains_with_every_option_and_resets_on_schedule(tmp_path, monkeypatch):
    recipe = _recipe()
    calls = []
    real = recipe.shrink_and_perturb
    monkeypatch.setattr(recipe, "shrink_and_perturb", lambda net, a: calls.append(a) or real(net, a))
    overrides = [f"run_dir={tmp_path}", "logger.eval_interval=0", "collector.total_frames=160", "network.norm=layer",
                 "network.geometry=patch4",
                 "augment.random_shift=3", "optim.updates_per_batch=8", "optim.reset_interval=20",
                 "optim.reset_shrink=0.8"]
    with initialize_config_dir(str(ROOT / "recipes" / "config"), version_base="1.3"):
        cfg = compose("smoke", overrides=overrides)
    counters = recipe.main(cfg)
    assert counters["frames"] == 160 and counters["updates"] == 56  # 8 per 16-frame batch from 64 frames on
    assert calls == [0.8, 0.8]  # at updates 20 and 40
    stored = OmegaConf.create(load_checkpoint(tmp_path / "checkpoint.pt")["config"])
    assert stored.network.norm == "layer" and stored.augment.random_shift == 3 and stored.network.geometry == "patch4"
    net, _ = load_q_network(tmp_path / "checkpoint.pt")  # the policy file rebuilds the normed patch4 network
    assert isinstance(net.norm1, ChannelLayerNorm) and net.head.fc_norm is not None
    assert net.geometry == "patch4" and net.conv1.stride == (4, 4)


@pytest.mark.parametrize("override, rule", [("network.norm=batch", "'none' or 'layer'"),
                                            ("network.geometry=patch8", "'stride2' or 'patch4'"),
                                            ("augment.random_shift=-1", ">= 0"),
                                            ("optim.reset_shrink=2", "in [0, 1]")])
def test_bad_option_values_are_refused_with_their_rule(override, rule):
    from vertinav.training.config import ConfigError, validate

    with initialize_config_dir(str(ROOT / "recipes" / "config"), version_base="1.3"):
        cfg = compose("d3qn", overrides=[override])
    with pytest.raises(ConfigError, match=rule.replace("[", r"\[").replace("]", r"\]")):
        validate(cfg)
