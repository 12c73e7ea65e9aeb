"""Tests of the D3QN loss (Eq. 3, 5) and target-network updates (Eq. 6)."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import OneHot
from torchrl.modules import QValueActor
from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate

from vertinav.modules import make_q_network, make_qvalue_actor
from vertinav.objectives import make_d3qn_loss

torch.set_num_threads(1)

GAMMA = 0.9

# Online network Q(s) = W s + b on a 2-d observation, 3 actions.
W_ON = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])
B_ON = torch.zeros(3)
# Target network, deliberately different so that double DQN matters.
W_TG = torch.tensor([[0.0, 1.0], [1.0, 0.0], [2.0, -1.0]])
B_TG = torch.tensor([0.1, 0.2, 0.3])


def _actor():
    lin = nn.Linear(2, 3)
    with torch.no_grad():
        lin.weight.copy_(W_ON)
        lin.bias.copy_(B_ON)
    module = TensorDictModule(lin, in_keys=["observation"], out_keys=["action_value"])
    return QValueActor(module, spec=OneHot(3), in_keys=["observation"])


def _leaf(params, name):
    """The single leaf of a TensorDictParams whose key ends with ``name``."""
    keys = [k for k in params.keys(True, True) if (k[-1] if isinstance(k, tuple) else k) == name]
    assert len(keys) == 1, keys
    return params.get(keys[0])


def _set_target(loss, w=W_TG, b=B_TG):
    tp = loss.target_value_network_params
    _leaf(tp, "weight").data.copy_(w)
    _leaf(tp, "bias").data.copy_(b)


def _batch():
    """Four transitions; the hand-computed targets are in ``_hand_targets``."""
    obs = torch.tensor([[2.0, 1.0], [0.0, -1.0], [1.0, 1.0], [1.0, 1.0]])
    action_idx = torch.tensor([2, 0, 1, 0])
    next_obs = torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
    reward = torch.tensor([[1.0], [-0.5], [2.0], [0.0]])
    terminated = torch.tensor([[False], [False], [True], [False]])
    done = torch.tensor([[False], [False], [True], [True]])  # #3 truncated (time-out)
    return TensorDict(
        {
            "observation": obs,
            "action": nn.functional.one_hot(action_idx, 3),
            ("next", "observation"): next_obs,
            ("next", "reward"): reward,
            ("next", "done"): done,
            ("next", "terminated"): terminated,
        },
        batch_size=[4],
    )


# Worked by hand from W_ON/B_ON, W_TG/B_TG above, gamma = 0.9:
#  #0 Q_on(s)=[2,1,1.5], a=2 -> 1.5.  s'=[1,0]: Q_on=[1,0,.5] -> a*=0;
#     Q_tg(s')=[.1,1.2,2.3] -> y = 1 + .9*.1 = 1.09   (vanilla max: 1 + .9*2.3 = 3.07)
#  #1 Q_on(s)=[0,-1,-.5], a=0 -> 0.  s'=[0,1]: Q_on=[0,1,.5] -> a*=1;
#     Q_tg(s')=[1.1,.2,-.7] -> y = -.5 + .9*.2 = -0.32 (vanilla: -.5 + .9*1.1 = 0.49)
#  #2 Q_on(s)=[1,1,1], a=1 -> 1.  terminated -> y = r = 2
#  #3 Q_on(s)=[1,1,1], a=0 -> 1.  truncated only (done, not terminated): bootstraps
#     like #1 -> y = 0 + .9*.2 = 0.18                (vanilla: .9*1.1 = 0.99)
PRED = torch.tensor([1.5, 0.0, 1.0, 1.0])
Y_DOUBLE = torch.tensor([1.09, -0.32, 2.0, 0.18])
Y_VANILLA = torch.tensor([3.07, 0.49, 2.0, 0.99])


def _hand_double_target(td, w_on, b_on, w_tg, b_tg, gamma):
    """y = r + gamma * (1 - terminated) * Q_tg(s', argmax_a Q_on(s', a)) (Eq. 5)."""
    s1 = td["next", "observation"]
    a_star = (s1 @ w_on.T + b_on).argmax(-1, keepdim=True)
    q_tg = (s1 @ w_tg.T + b_tg).gather(-1, a_star).squeeze(-1)
    not_term = (~td["next", "terminated"]).squeeze(-1).float()
    return td["next", "reward"].squeeze(-1) + gamma * not_term * q_tg


def test_double_dqn_target_hand_computed():
    loss, updater = make_d3qn_loss(_actor(), gamma=GAMMA, loss_function="l2")
    assert isinstance(loss, DQNLoss) and isinstance(updater, SoftUpdate)
    assert loss.double_dqn and loss.delay_value
    _set_target(loss)  # after the updater's init_, which copies online -> target
    td = _batch()
    y = _hand_double_target(td, W_ON, B_ON, W_TG, B_TG, GAMMA)
    torch.testing.assert_close(y, Y_DOUBLE)
    assert not torch.allclose(Y_DOUBLE, Y_VANILLA)  # the double-DQN choice matters

    out = loss(td)
    expected_sq = (PRED - Y_DOUBLE) ** 2  # [0.1681, 0.1024, 1.0, 0.6724]
    torch.testing.assert_close(out["loss"], expected_sq.mean())
    # td_error (priority) holds the per-sample squared TD error.
    torch.testing.assert_close(td["td_error"].squeeze(-1), expected_sq)
    # terminated sample: target is r alone
    torch.testing.assert_close(td["td_error"][2, 0], (PRED[2] - td["next", "reward"][2, 0]) ** 2)


def test_vanilla_target_uses_max_of_target_net():
    loss, _ = make_d3qn_loss(_actor(), gamma=GAMMA, loss_function="l2", double_dqn=False)
    _set_target(loss)
    td = _batch()
    out = loss(td)
    torch.testing.assert_close(out["loss"], ((PRED - Y_VANILLA) ** 2).mean())


def test_target_ignores_next_state_when_terminated():
    loss, _ = make_d3qn_loss(_actor(), gamma=GAMMA, loss_function="l2")
    _set_target(loss, w=torch.full((3, 2), 100.0), b=torch.full((3,), 100.0))
    td = _batch()
    td["next", "terminated"] = torch.ones(4, 1, dtype=torch.bool)
    td["next", "done"] = torch.ones(4, 1, dtype=torch.bool)
    loss(td)
    y = td["next", "reward"].squeeze(-1)  # r alone
    torch.testing.assert_close(td["td_error"].squeeze(-1), (PRED - y) ** 2)


def test_n_step_discount_from_steps_to_next_obs():
    loss, _ = make_d3qn_loss(_actor(), gamma=GAMMA, loss_function="l2")
    _set_target(loss)
    td = _batch()
    td["steps_to_next_obs"] = torch.full((4, 1), 3, dtype=torch.int64)
    loss(td)
    y = _hand_double_target(td, W_ON, B_ON, W_TG, B_TG, GAMMA**3)
    torch.testing.assert_close(td["td_error"].squeeze(-1), (PRED - y) ** 2)


def test_smooth_l1_default_and_gradients_only_online():
    actor = _actor()
    loss, _ = make_d3qn_loss(actor, gamma=GAMMA)  # smooth_l1 (Huber), default
    _set_target(loss)
    td = _batch()
    out = loss(td)
    diff = (PRED - Y_DOUBLE).abs()
    huber = torch.where(diff < 1, 0.5 * diff**2, diff - 0.5)
    torch.testing.assert_close(out["loss"], huber.mean())
    out["loss"].backward()
    online_w = _leaf(loss.value_network_params, "weight")
    assert online_w.grad is not None and online_w.grad.abs().sum() > 0
    assert not _leaf(loss.target_value_network_params, "weight").requires_grad


@pytest.mark.parametrize("tau", [0.005, 0.25])
def test_soft_update_one_step(tau):
    loss, updater = make_d3qn_loss(_actor(), tau=tau)
    _set_target(loss)
    src = loss.value_network_params.detach().clone()
    tgt = loss.target_value_network_params.detach().clone()
    assert not torch.allclose(_leaf(src, "weight"), _leaf(tgt, "weight"))  # non-trivial
    updater.step()
    new_tgt = loss.target_value_network_params
    n = 0
    for key in src.keys(True, True):
        torch.testing.assert_close(new_tgt[key], tau * src[key] + (1 - tau) * tgt[key])
        n += 1
    assert n == 2
    # online parameters untouched
    torch.testing.assert_close(_leaf(loss.value_network_params, "weight").data, W_ON)


def test_hard_update_copies_after_period_only():
    loss, updater = make_d3qn_loss(_actor(), target_update="hard", hard_update_period=3)
    assert isinstance(updater, HardUpdate)
    _set_target(loss)
    online_w = _leaf(loss.value_network_params, "weight")
    target_w = _leaf(loss.target_value_network_params, "weight")
    with torch.no_grad():
        online_w.add_(1.0)
    new_on = W_ON + 1.0
    updater.step()
    updater.step()
    torch.testing.assert_close(target_w.data, W_TG)  # not yet
    updater.step()  # 3rd call: copy
    torch.testing.assert_close(target_w.data, new_on, rtol=0, atol=0)
    torch.testing.assert_close(_leaf(loss.target_value_network_params, "bias").data, B_ON)
    with torch.no_grad():
        online_w.add_(1.0)
    updater.step()
    updater.step()
    torch.testing.assert_close(target_w.data, new_on)  # counter restarted
    updater.step()
    torch.testing.assert_close(target_w.data, new_on + 1.0, rtol=0, atol=0)


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="target_update"):
        make_d3qn_loss(_actor(), target_update="polyak")
    with pytest.raises(ValueError):
        make_d3qn_loss(_actor(), delay_value=False, double_dqn=True)
    loss, updater = make_d3qn_loss(_actor(), delay_value=False, double_dqn=False)
    assert updater is None and isinstance(loss, DQNLoss)


def test_end_to_end_with_tsm_network():
    torch.manual_seed(0)
    net = make_q_network({"channels": (4, 8, 8), "hidden": 16}, num_actions=5, height=48, width=64)
    spec = OneHot(5)
    actor = make_qvalue_actor(net, spec)
    loss, updater = make_d3qn_loss(actor)
    b = 4
    g = torch.Generator().manual_seed(1)
    pix = lambda: torch.randint(0, 256, (b, 6, 48, 64), dtype=torch.uint8, generator=g)  # noqa: E731
    td = TensorDict(
        {
            "pixels": pix(),
            "action": spec.rand((b,)).long(),
            ("next", "pixels"): pix(),
            ("next", "reward"): torch.randn(b, 1, generator=g),
            ("next", "done"): torch.zeros(b, 1, dtype=torch.bool),
            ("next", "terminated"): torch.zeros(b, 1, dtype=torch.bool),
        },
        batch_size=[b],
    )
    opt = torch.optim.Adam(loss.parameters(), lr=1e-3)
    # target parameters are buffers: not optimised
    assert all(p.requires_grad for p in loss.parameters())
    tgt_before = loss.target_value_network_params.detach().clone()
    out = loss(td)
    assert torch.isfinite(out["loss"])
    assert td["td_error"].shape == (b, 1)
    out["loss"].backward()
    opt.step()
    torch.testing.assert_close(loss.target_value_network_params.detach(), tgt_before)
    updater.step()
    online = loss.value_network_params.detach()
    for key in online.keys(True, True):
        torch.testing.assert_close(
            loss.target_value_network_params[key],
            0.005 * online[key] + 0.995 * tgt_before[key],
        )
