"""``loss.impl=direct``: DirectDQNLoss gives TorchRL's DQNLoss loss and gradients to 1e-6 on the same batch,
follows the target updater and a loaded state, and trains in the recipe (same seed, same numbers; a resume
exact)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDict
from torchrl.data import OneHot

from vertinav.modules import make_q_network, make_qvalue_actor
from vertinav.objectives import make_d3qn_loss
from vertinav.objectives.direct import DirectDQNLoss
from vertinav.policy import load_checkpoint
from vertinav.training.builders import make_loss_fn, make_optimizer
from script_loader import load_script

ROOT = Path(__file__).resolve().parent.parent
ACTIONS, B, H, W = 10, 32, 12, 16


def _learner(target_update="soft", seed=0):
    torch.manual_seed(seed)
    net = make_q_network({"channels": [8, 16, 16], "hidden": 64}, num_actions=ACTIONS, frames=6, height=H, width=W)
    actor = make_qvalue_actor(net, OneHot(ACTIONS))
    loss_module, updater = make_d3qn_loss(actor, gamma=0.99, tau=0.005, target_update=target_update,
                                          hard_update_period=3)
    return net, loss_module, updater


def _batch(seed=1, n_step=True):
    g = torch.Generator().manual_seed(seed)
    action = torch.nn.functional.one_hot(torch.randint(0, ACTIONS, (B,), generator=g), ACTIONS)
    terminated = torch.rand(B, 1, generator=g) < 0.25
    td = TensorDict({
        "pixels": torch.randint(0, 256, (B, 6, H, W), dtype=torch.uint8, generator=g),
        "action": action,
        "next": {"pixels": torch.randint(0, 256, (B, 6, H, W), dtype=torch.uint8, generator=g),
                 "reward": torch.randn(B, 1, generator=g) * 5,
                 "terminated": terminated, "done": terminated | (torch.rand(B, 1, generator=g) < 0.1),
                 "truncated": torch.zeros(B, 1, dtype=torch.bool)},
    }, batch_size=[B])
    if n_step:
        td["steps_to_next_obs"] = torch.randint(1, 4, (B, 1), generator=g)
    return td


def _loss_and_grads(fn, params, batch):
    for p in params:
        p.grad = None
    loss = fn(batch.clone())["loss"]
    loss.backward()
    return loss.detach(), [p.grad.clone() for p in params]


def _drift(net, loss_module, updater, steps=5):
    """A few Adam steps and target updates, so that the online and target networks differ."""
    opt = make_optimizer(loss_module, type("O", (), {"lr": 1e-2})())
    for i in range(steps):
        loss = loss_module(_batch(seed=100 + i))["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        updater.step()


def _assert_equal_losses(net, loss_module, direct, batch):
    params = list(net.parameters())
    want, want_grads = _loss_and_grads(loss_module, params, batch)
    got, got_grads = _loss_and_grads(direct, params, batch)
    assert float(want) > 0
    torch.testing.assert_close(got, want, rtol=1e-6, atol=1e-6)
    for g, w in zip(got_grads, want_grads):
        assert w.abs().sum() > 0
        torch.testing.assert_close(g, w, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("n_step", [True, False])
def test_the_direct_loss_and_gradients_are_dqnloss_s_to_1e_6(n_step):
    net, loss_module, updater = _learner()
    _drift(net, loss_module, updater)
    direct = DirectDQNLoss(loss_module, net)
    online = dict(net.named_parameters())
    target = dict(direct.target_net.named_parameters())
    assert target == {}  # the target's tensors are the DQNLoss's buffers, not trainable parameters
    diff = (net.conv1.weight - direct.target_net.conv1.weight).abs().max()
    assert diff > 1e-4, "the drift must make the target network differ from the online one"
    assert len(online) == len(list(loss_module.value_network_params.values(True, True))) == 12
    _assert_equal_losses(net, loss_module, direct, _batch(n_step=n_step))


def test_the_direct_target_follows_the_soft_update_and_a_loaded_state():
    net, loss_module, updater = _learner()
    direct = DirectDQNLoss(loss_module, net)
    _drift(net, loss_module, updater, steps=3)  # SoftUpdate lerps the DQNLoss's target tensors in place
    _assert_equal_losses(net, loss_module, direct, _batch(seed=7))
    other_net, other, other_updater = _learner(seed=5)
    _drift(other_net, other, other_updater, steps=4)
    loss_module.load_state_dict(other.state_dict())  # a resume loads the checkpoint into the DQNLoss
    w = dict(other.target_value_network_params.items(True, True))
    torch.testing.assert_close(direct.target_net.conv2.weight, w[("module", "0", "module", "conv2", "weight")],
                               rtol=0, atol=0)
    _assert_equal_losses(net, loss_module, direct, _batch(seed=8))


def test_the_direct_target_follows_the_hard_update():
    net, loss_module, updater = _learner(target_update="hard")
    direct = DirectDQNLoss(loss_module, net)
    before = direct.target_net.conv1.weight.clone()
    _drift(net, loss_module, updater, steps=3)  # the third step copies
    assert not torch.equal(before, direct.target_net.conv1.weight)
    torch.testing.assert_close(direct.target_net.conv1.weight, net.conv1.weight, rtol=0, atol=0)
    _assert_equal_losses(net, loss_module, direct, _batch(seed=9))


def test_tied_q_values_pick_the_lowest_action_as_the_actor_does():
    net, loss_module, updater = _learner()
    with torch.no_grad():  # every action's advantage equal: all Q values tie
        net.head.advantage.weight.zero_()
        net.head.advantage.bias.zero_()
    _drift(net, loss_module, updater, steps=2)
    with torch.no_grad():
        net.head.advantage.weight.zero_()
        net.head.advantage.bias.zero_()
    direct = DirectDQNLoss(loss_module, net)
    _assert_equal_losses(net, loss_module, direct, _batch(seed=3))


def test_a_network_that_is_not_the_loss_s_is_refused():
    net, loss_module, _ = _learner()
    stranger, _, _ = _learner(seed=1)
    with pytest.raises(ValueError, match="not the DQNLoss's online parameters"):
        DirectDQNLoss(loss_module, stranger)
    single = make_d3qn_loss(make_qvalue_actor(net, OneHot(ACTIONS)), double_dqn=False)[0]
    with pytest.raises(ValueError, match="double-DQN"):
        DirectDQNLoss(single, net)


def test_a_loss_it_does_not_compute_is_refused_a_converted_one_followed_a_replaced_one_caught():
    from torchrl.objectives.utils import ValueEstimators

    net, loss_module, _ = _learner()
    loss_module.make_value_estimator(ValueEstimators.TD1, gamma=0.99)
    with pytest.raises(ValueError, match="TD\\(0\\) target"):
        DirectDQNLoss(loss_module, net)
    net, loss_module, updater = _learner()
    _drift(net, loss_module, updater, steps=2)
    direct = DirectDQNLoss(loss_module, net)
    loss_module.double()  # converted in place: the direct loss still reads the DQNLoss's tensors
    assert direct.target_net.conv1.weight.dtype == torch.float64
    _assert_equal_losses(net, loss_module, direct, _batch(seed=4))
    key = next(iter(loss_module.target_value_network_params.keys(True, True)))
    loss_module.target_value_network_params[key] = loss_module.target_value_network_params[key].clone()
    with pytest.raises(RuntimeError, match="target tensors were replaced"):  # a replaced tensor: refused
        direct(_batch())


def test_make_loss_fn_picks_by_loss_impl():
    net, loss_module, _ = _learner()
    assert make_loss_fn({"impl": "torchrl"}, loss_module, net) is loss_module
    assert make_loss_fn({}, loss_module, net) is loss_module  # a config from before the key: TorchRL's
    assert isinstance(make_loss_fn({"impl": "direct"}, loss_module, net), DirectDQNLoss)
    with pytest.raises(ValueError, match="loss.impl='fast'"):
        make_loss_fn({"impl": "fast"}, loss_module, net)


def test_a_bad_loss_impl_is_refused_before_anything_is_built():
    from vertinav.training.config import ConfigError, validate

    with initialize_config_dir(str(ROOT / "recipes" / "config"), version_base="1.3"):
        cfg = compose("d3qn", overrides=["loss.impl=fast"])
    with pytest.raises(ConfigError, match="loss.impl='fast': must be 'torchrl' or 'direct'"):
        validate(cfg)


# --------------------------------------------------------------------------------------- in the recipe
def _train(run_dir, *overrides):
    with initialize_config_dir(str(ROOT / "recipes" / "config"), version_base="1.3"):
        cfg = compose("smoke", overrides=[f"run_dir={run_dir}", "logger.eval_interval=0",
                                          "collector.total_frames=192", "optim.updates_per_batch=4",
                                          "checkpoint.save_buffer=true", "checkpoint.interval=32", *overrides])
    return load_script("recipes/d3qn.py").main(cfg)


def _weights(run_dir):
    return load_checkpoint(Path(run_dir) / "checkpoint.pt")["loss"]


def test_the_recipe_trains_with_the_direct_loss_reproducibly_and_resumes_exactly(tmp_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    assert _train(a, "loss.impl=direct")["updates"] == 4 * 9  # 4 a batch from the batch that reaches 64 frames
    _train(b, "loss.impl=direct")
    assert _train(c, "loss.impl=direct", "collector.total_frames=96")["frames"] == 96
    assert _train(c, "loss.impl=direct")["frames"] == 192  # resumed
    wa, wb, wc = _weights(a), _weights(b), _weights(c)
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k  # the same seed, the same numbers
        assert torch.equal(wa[k], wc[k]), k  # across a resume too
    torchrl_run = tmp_path / "t"
    _train(torchrl_run)
    wt = _weights(torchrl_run)
    # the same algorithm: after 36 gradient steps the weights agree closely (the rounding differs)
    for k in wa:
        torch.testing.assert_close(wa[k], wt[k], rtol=1e-3, atol=1e-4)
