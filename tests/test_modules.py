"""Tests of the temporal shift (§IV-A, Fig. 1) and the dueling Q networks (Eq. 4)."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import OneHot

from vertinav.modules import (
    StackedFramesQNetwork,
    TemporalShift,
    TSMQNetwork,
    make_egreedy,
    make_q_network,
    make_qvalue_actor,
)

torch.set_num_threads(1)

# Small but real-sized configs: 48x64 frames, 6 frames; narrow layers keep it fast.
SMALL = dict(channels=(8, 16, 16), hidden=32)
T, H, W, N_ACT = 6, 48, 64, 10

ALL_CFGS = [
    {"arch": "tsm", "shift": "forward"},
    {"arch": "tsm", "shift": "bidirectional"},
    {"arch": "tsm", "shift": "none"},
    {"arch": "stacked"},
]
CFG_IDS = ["tsm-forward", "tsm-bidirectional", "tsm-none", "stacked"]


def _pixels(*batch, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randint(0, 256, (*batch, T, H, W), dtype=torch.uint8, generator=g)


def _net(cfg, seed=0, **kw):
    torch.manual_seed(seed)
    return make_q_network({**cfg, **SMALL}, num_actions=N_ACT, **{"height": H, "width": W, **kw})


# ----------------------------------------------------------------- temporal shift


def _x(c):
    # x[0, t, c, 0, 0] = 10*t + c for C=10 (t*C + c in general).
    return torch.arange(3 * c, dtype=torch.float32).reshape(1, 3, c, 1, 1)


def test_forward_shift_hand_computed():
    x = _x(10)
    x_before = x.clone()
    out = TemporalShift("forward")(x)  # fold_div 5 -> fold = 2 channels
    expected = torch.tensor(
        [
            # t=0: channels 0,1 zero (no previous frame), rest own
            [0, 0, 2, 3, 4, 5, 6, 7, 8, 9],
            # t=1: channels 0,1 from t=0
            [0, 1, 12, 13, 14, 15, 16, 17, 18, 19],
            # t=2: channels 0,1 from t=1
            [10, 11, 22, 23, 24, 25, 26, 27, 28, 29],
        ],
        dtype=torch.float32,
    ).reshape(1, 3, 10, 1, 1)
    torch.testing.assert_close(out, expected, rtol=0, atol=0)
    assert out.shape == x.shape
    torch.testing.assert_close(x, x_before, rtol=0, atol=0)  # input not mutated


def test_bidirectional_shift_hand_computed_fold_div_5():
    x = _x(10)
    x_before = x.clone()
    out = TemporalShift("bidirectional", fold_div=5)(x)  # fold = 2
    expected = torch.tensor(
        [
            # t=0: ch 0,1 zero (no t-1), ch 2,3 from t=1, rest own
            [0, 0, 12, 13, 4, 5, 6, 7, 8, 9],
            # t=1: ch 0,1 from t=0, ch 2,3 from t=2
            [0, 1, 22, 23, 14, 15, 16, 17, 18, 19],
            # t=2: ch 0,1 from t=1, ch 2,3 zero (no t+1)
            [10, 11, 0, 0, 24, 25, 26, 27, 28, 29],
        ],
        dtype=torch.float32,
    ).reshape(1, 3, 10, 1, 1)
    torch.testing.assert_close(out, expected, rtol=0, atol=0)
    torch.testing.assert_close(x, x_before, rtol=0, atol=0)


def test_bidirectional_shift_default_fold_div_8():
    x = _x(16)  # fold = 16 // 8 = 2
    out = TemporalShift("bidirectional")(x)
    assert TemporalShift("bidirectional").fold_div == 8
    assert TemporalShift("forward").fold_div == 5
    own = [list(range(16 * t, 16 * t + 16)) for t in range(3)]
    expected = [
        [0, 0, 18, 19] + own[0][4:],
        [0, 1, 34, 35] + own[1][4:],
        [16, 17, 0, 0] + own[2][4:],
    ]
    expected = torch.tensor(expected, dtype=torch.float32).reshape(1, 3, 16, 1, 1)
    torch.testing.assert_close(out, expected, rtol=0, atol=0)


@pytest.mark.parametrize("mode", ["forward", "bidirectional"])
def test_shift_zeros_shape_no_params_spatial(mode):
    torch.manual_seed(0)
    x = torch.rand(2, 4, 16, 3, 5) + 1.0  # strictly positive
    x_before = x.clone()
    shift = TemporalShift(mode)
    out = shift(x)
    assert out.shape == x.shape
    assert list(shift.parameters()) == []
    fold = 16 // shift.fold_div
    # t-1 piece: zeros at t=0, frame t-1 elsewhere (all spatial positions).
    assert torch.all(out[:, 0, :fold] == 0)
    torch.testing.assert_close(out[:, 1:, :fold], x[:, :-1, :fold], rtol=0, atol=0)
    if mode == "bidirectional":
        assert torch.all(out[:, -1, fold : 2 * fold] == 0)
        torch.testing.assert_close(
            out[:, :-1, fold : 2 * fold], x[:, 1:, fold : 2 * fold], rtol=0, atol=0
        )
        rest = 2 * fold
    else:
        rest = fold
    torch.testing.assert_close(out[:, :, rest:], x[:, :, rest:], rtol=0, atol=0)
    torch.testing.assert_close(x, x_before, rtol=0, atol=0)
    assert out.data_ptr() != x.data_ptr()


def test_shift_single_frame_and_gradient():
    x = torch.rand(1, 1, 10, 2, 2, requires_grad=True)
    out = TemporalShift("forward")(x)
    assert torch.all(out[:, :, :2] == 0)
    out.sum().backward()
    # shifted-out channels of the last frame get no gradient, the others 1
    assert torch.all(x.grad[:, :, :2] == 0) and torch.all(x.grad[:, :, 2:] == 1)


def test_shift_bad_args():
    with pytest.raises(ValueError):
        TemporalShift("backward")
    with pytest.raises(ValueError):
        TemporalShift("bidirectional", fold_div=1)
    with pytest.raises(ValueError):
        TemporalShift()(torch.zeros(3, 4, 5))


# ----------------------------------------------------------------- Q networks


@pytest.mark.parametrize("cfg", ALL_CFGS, ids=CFG_IDS)
def test_builds_and_output_shape(cfg):
    net = _net(cfg)
    expected_cls = StackedFramesQNetwork if cfg["arch"] == "stacked" else TSMQNetwork
    assert type(net) is expected_cls
    assert net.num_actions == N_ACT
    q = net(_pixels(3))
    assert q.shape == (3, N_ACT) and q.dtype == torch.float32
    assert torch.isfinite(q).all()


def test_default_config_is_paper_tsm():
    """The paper's TSM network at the recipe's sizes (recipes/config/d3qn.yaml: channels, hidden, 24 x 32 frames;
    tests/test_one_source.py holds the defaults to the recipe's)."""
    net = make_q_network()
    assert isinstance(net, TSMQNetwork)
    assert net.shift_mode == "forward" and net.shift1.fold_div == 5
    assert net.channels == (8, 16, 16) and net.head.fc.out_features == 128
    assert net.conv1.in_channels == 1
    # 24x32 -> 12x16 -> 6x8 -> 3x4; all 6 frames' features are concatenated
    assert net.head.fc.in_features == 6 * 16 * 3 * 4
    stacked = make_q_network({"arch": "stacked"})
    assert stacked.conv1.in_channels == 6
    assert stacked.head.fc.in_features == 16 * 3 * 4
    bi = make_q_network({"shift": "bidirectional"})
    assert bi.shift1.fold_div == 8 and bi.shift2.mode == "bidirectional"
    assert make_q_network({"fold_div": 4}).shift2.fold_div == 4


@pytest.mark.parametrize("cfg", ALL_CFGS, ids=CFG_IDS)
def test_dueling_identity(cfg):
    net = _net(cfg)
    seen = {}
    net.head.value.register_forward_hook(lambda m, i, o: seen.__setitem__("v", o))
    net.head.advantage.register_forward_hook(lambda m, i, o: seen.__setitem__("a", o))
    q = net(_pixels(5))
    v, a = seen["v"], seen["a"]
    assert v.shape == (5, 1) and a.shape == (5, N_ACT)
    torch.testing.assert_close(q.mean(-1), v.squeeze(-1))
    torch.testing.assert_close(q - q.mean(-1, keepdim=True), a - a.mean(-1, keepdim=True))
    torch.testing.assert_close(q, v + a - a.mean(-1, keepdim=True), rtol=0, atol=0)


@pytest.mark.parametrize("cfg", ALL_CFGS, ids=CFG_IDS)
def test_gradients_reach_every_parameter(cfg):
    net = _net(cfg)
    q = net(_pixels(4))
    # A weighted sum: plain q.sum() gives the advantage stream zero gradient
    # (sum_a Q = n * V under Eq. 4).
    w = torch.linspace(-1.0, 2.0, N_ACT)
    (q * w).sum().backward()
    for name, p in net.named_parameters():
        assert p.grad is not None, name
        assert p.grad.abs().sum() > 0, name


def test_shift_is_wired_in_and_causal():
    """conv3 features of frame t depend on frames <= t (forward), t+1 too (bidi)."""

    def conv3_feats(net, pix):
        out = {}
        h = net.conv3.register_forward_hook(lambda m, i, o: out.__setitem__("f", o))
        net(pix)
        h.remove()
        return out["f"].reshape(pix.shape[0], T, -1)

    pix = _pixels(2)
    pix2 = pix.clone()
    pix2[:, -1] = 255 - pix2[:, -1]  # change only the last frame
    nets = {s: _net({"shift": s}) for s in ("forward", "bidirectional", "none")}
    for s in ("forward", "none"):
        f1, f2 = conv3_feats(nets[s], pix), conv3_feats(nets[s], pix2)
        torch.testing.assert_close(f1[:, :-1], f2[:, :-1], rtol=0, atol=0)
        assert not torch.allclose(f1[:, -1], f2[:, -1])
    f1, f2 = conv3_feats(nets["bidirectional"], pix), conv3_feats(nets["bidirectional"], pix2)
    assert not torch.allclose(f1[:, -2], f2[:, -2])  # frame T-2 sees frame T-1
    torch.testing.assert_close(f1[:, : T - 3], f2[:, : T - 3], rtol=0, atol=0)

    # Changing frame 0 changes the forward-shift features of frame 1, not with "none".
    pix3 = pix.clone()
    pix3[:, 0] = 255 - pix3[:, 0]
    f1, f3 = conv3_feats(nets["forward"], pix), conv3_feats(nets["forward"], pix3)
    assert not torch.allclose(f1[:, 1], f3[:, 1])
    f1, f3 = conv3_feats(nets["none"], pix), conv3_feats(nets["none"], pix3)
    torch.testing.assert_close(f1[:, 1:], f3[:, 1:], rtol=0, atol=0)

    # Same weights, shift on vs off: different Q values.
    nets["none"].load_state_dict(nets["forward"].state_dict())
    assert not torch.allclose(nets["none"](pix), nets["forward"](pix))


@pytest.mark.parametrize("cfg", ALL_CFGS, ids=CFG_IDS)
def test_wrong_frame_count_and_size_raise(cfg):
    net = _net(cfg)
    with pytest.raises(ValueError, match=r"5.*6|6.*5"):
        net(torch.zeros(2, 5, H, W))
    with pytest.raises(ValueError, match="48x64"):
        net(torch.zeros(2, T, 40, W))
    with pytest.raises(ValueError):
        net(torch.zeros(H, W))


def test_unknown_cfg_key_and_bad_values_raise():
    with pytest.raises(ValueError, match="bogus_key"):
        make_q_network({"bogus_key": 1})
    with pytest.raises(ValueError, match="arch"):
        make_q_network({"arch": "lstm"})
    with pytest.raises(ValueError, match="shift"):
        make_q_network({"shift": "sideways"})
    with pytest.raises(ValueError, match="shift"):
        make_q_network({"arch": "stacked", "shift": "forward"})
    with pytest.raises(ValueError):
        make_q_network({"channels": (8, 8)})
    assert isinstance(make_q_network({"arch": "stacked", "shift": "none"}), StackedFramesQNetwork)


@pytest.mark.parametrize("cfg", ALL_CFGS, ids=CFG_IDS)
def test_uint8_float_equivalent_and_batch_dims(cfg):
    net = _net(cfg)
    pix = _pixels(2, 3)
    q_u8 = net(pix)
    assert q_u8.shape == (2, 3, N_ACT)
    torch.testing.assert_close(net(pix.float()), q_u8)
    flat = net(pix.reshape(6, T, H, W))
    torch.testing.assert_close(flat.reshape(2, 3, N_ACT), q_u8)
    single = net(pix[1, 2])  # no batch dim: [T, H, W] -> [num_actions]
    assert single.shape == (N_ACT,)
    torch.testing.assert_close(single, q_u8[1, 2], rtol=1e-5, atol=1e-6)


def test_input_scale():
    torch.manual_seed(0)
    a = TSMQNetwork(N_ACT, height=H, width=W, **SMALL)
    b = TSMQNetwork(N_ACT, height=H, width=W, **SMALL, input_scale=1.0)
    b.load_state_dict(a.state_dict())
    pix = _pixels(2)
    torch.testing.assert_close(a(pix), b(pix.float() / 255.0))


@pytest.mark.parametrize("cfg", ALL_CFGS, ids=CFG_IDS)
def test_qvalue_actor_one_hot(cfg):
    net = _net(cfg)
    spec = OneHot(N_ACT)
    actor = make_qvalue_actor(net, spec)
    td = TensorDict(pixels=_pixels(4), batch_size=[4])
    out = actor(td)
    action, av = out["action"], out["action_value"]
    assert action.shape == (4, N_ACT) and av.shape == (4, N_ACT)
    assert torch.all(action.sum(-1) == 1) and torch.all((action == 0) | (action == 1))
    assert torch.equal(action.argmax(-1), av.argmax(-1))
    torch.testing.assert_close(out["chosen_action_value"].squeeze(-1), av.max(-1).values)


def test_qvalue_actor_custom_key_and_mismatch():
    net = _net({"arch": "tsm"})
    actor = make_qvalue_actor(net, OneHot(N_ACT), in_key="depth")
    out = actor(TensorDict(depth=_pixels(2), batch_size=[2]))
    assert out["action"].shape == (2, N_ACT)
    with pytest.raises(ValueError, match=r"10.*7"):
        make_qvalue_actor(net, OneHot(7))


def test_egreedy_policy():
    net = _net({"arch": "stacked"})
    spec = OneHot(N_ACT)
    actor = make_qvalue_actor(net, spec)
    policy = make_egreedy(actor, spec, eps_init=1.0, eps_end=0.0, annealing_num_steps=10)
    td = TensorDict(pixels=_pixels(64), batch_size=[64])
    greedy = actor(td.clone())["action"]
    explored = policy(td.clone())["action"]
    assert explored.shape == (64, N_ACT) and torch.all(explored.sum(-1) == 1)
    assert not torch.equal(explored, greedy)  # eps=1: random actions
    egreedy = policy[-1]
    egreedy.step(10)
    assert float(egreedy.eps) == pytest.approx(0.0)
    assert torch.equal(policy(td.clone())["action"], greedy)


@pytest.mark.parametrize("mode", ["forward", "bidirectional"])
def test_shift_gradcheck(mode):
    x = torch.randn(2, 4, 10, 2, 3, dtype=torch.float64, requires_grad=True)
    shift = TemporalShift(mode, fold_div=4)
    assert torch.autograd.gradcheck(shift, (x,))
    assert torch.autograd.gradgradcheck(shift, (x,))


def test_qvalue_actor_breaks_exact_ties_to_one_action():
    """TorchRL's one-hot QValueModule marks every maximum; ours must give exactly one action."""
    from tensordict import TensorDict
    from torchrl.data import OneHot

    class Tied(torch.nn.Module):
        num_actions = 5

        def forward(self, pixels):
            q = torch.tensor([0.1, 0.7, 0.7, -1.0, 0.7])
            return q.expand(*pixels.shape[:-3], 5)

    actor = make_qvalue_actor(Tied(), OneHot(5))
    td = actor(TensorDict({"pixels": torch.zeros(3, 6, 4, 4)}, batch_size=[3]))
    assert td["action"].sum(-1).tolist() == [1, 1, 1]
    assert td["action"].argmax(-1).tolist() == [1, 1, 1]



def _reference_tsm_forward(w, net, pixels):
    """The TSM network from its weights ``w`` in the default (NCHW) layout with a concatenating
    shift: what the channels-last forward must equal."""
    import torch.nn.functional as F

    def shift(y, b):
        bt, c, h, wd = y.shape
        y5 = y.reshape(b, net.frames, c, h, wd)
        fold = c // 5
        prev = torch.cat([torch.zeros_like(y5[:, :1, :fold]), y5[:, :-1, :fold]], dim=1)
        return torch.cat([prev, y5[:, :, fold:]], dim=2).reshape(bt, c, h, wd)

    x = pixels.float() / 255.0
    b = x.shape[0]
    y = x.reshape(b * net.frames, 1, net.height, net.width).contiguous()
    y = F.relu(F.conv2d(y, w["conv1.weight"].contiguous(), w["conv1.bias"], stride=2, padding=2))
    y = shift(y, b)
    y = F.relu(F.conv2d(y, w["conv2.weight"].contiguous(), w["conv2.bias"], stride=2, padding=1))
    y = shift(y, b)
    y = F.relu(F.conv2d(y, w["conv3.weight"].contiguous(), w["conv3.bias"], stride=2, padding=1))
    h = F.relu(F.linear(y.reshape(b, -1), w["head.fc.weight"], w["head.fc.bias"]))
    v = F.linear(h, w["head.value.weight"], w["head.value.bias"])
    a = F.linear(h, w["head.advantage.weight"], w["head.advantage.bias"])
    return v + a - a.mean(-1, keepdim=True)


def test_channels_last_forward_equals_the_default_layout():
    """The convolutions run channels-last (the learner's fast layout); outputs and gradients
    equal a plain NCHW forward with a concatenating shift to 1e-6."""
    torch.manual_seed(0)
    net = make_q_network({"channels": [8, 16, 16], "hidden": 128}, num_actions=10, frames=6, height=36, width=48)
    assert net.conv2.weight.is_contiguous(memory_format=torch.channels_last)
    pixels = torch.randint(0, 256, (32, 6, 36, 48), dtype=torch.uint8)
    leaves = {k: p.detach().clone().contiguous().requires_grad_() for k, p in net.named_parameters()}
    q_ref = _reference_tsm_forward(leaves, net, pixels)
    q = net(pixels)
    torch.testing.assert_close(q, q_ref, atol=1e-6, rtol=0)
    q.square().mean().backward()
    grads = torch.autograd.grad(q_ref.square().mean(), list(leaves.values()))
    for (name, p), g in zip(net.named_parameters(), grads):
        torch.testing.assert_close(p.grad, g, atol=1e-6, rtol=0, msg=name)
