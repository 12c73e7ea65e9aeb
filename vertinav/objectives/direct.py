"""The D3QN loss of Eq. 3 and 5 computed straight from the tensors: ``loss.impl=direct``.

:class:`DirectDQNLoss` gives the loss (and so the gradients) of the recipe's TorchRL
``DQNLoss`` (double DQN, one-hot actions, TD(0) with ``gamma ** steps_to_next_obs``, uniform
replay) on the same batch, to float rounding (``tests/test_direct_loss.py`` holds it to 1e-6).
It reads the same parameters: the online network is the ``DQNLoss``'s own (``net`` is the module
whose parameters ``loss_module.value_network_params`` holds), and the target network is a copy of
``net`` whose parameters *are* the tensors of ``loss_module.target_value_network_params``, which
TorchRL's ``SoftUpdate`` / ``HardUpdate`` update in place. Checkpoints, the target updater and the
optimiser stay those of ``DQNLoss``; only the forward pass differs:

- ``DQNLoss`` swaps parameter sets into one module for each of its three passes (online on ``s``,
  online on ``s'`` to pick the action, target on ``s'`` to rate it) and moves every result through
  TensorDicts; here the three passes are plain calls of two modules;
- the two passes on ``s'`` run under ``torch.no_grad`` (``DQNLoss`` uses detached parameters
  there, which builds no graph either).

The target is TorchRL's own ``td0_return_estimate`` and the distance its ``distance_loss``:

    y = r + gamma^k (1 - terminated) Q_target(s', argmax_a Q_online(s', a))      (Eq. 5)
    L = mean l(Q(s, a) - y)                                                      (Eq. 3)

with ``k = steps_to_next_obs`` (n-step returns; 1 without). The ``argmax`` breaks ties towards the
lowest index, as the recipe's ``QValueActor`` does (``vertinav.modules.q_network``). What it does
not do: prioritised replay (no ``td_error`` is written, no importance weights are read) and
``DQNLoss``'s loss masks, which the recipe does not use. What it refuses when built: a DQNLoss that
is not double DQN with one-hot actions, a value estimator other than TD(0) without reward
standardisation, other keys than the recipe's, or a network that is not the loss's. A DQNLoss
moved after it was built (new target tensors) is refused at the next call.
"""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.objectives.utils import distance_loss
from torchrl.objectives.value.functional import td0_return_estimate

__all__ = ["DirectDQNLoss", "LOSS_IMPLS"]

#: ``loss.impl``: ``torchrl`` (TorchRL's ``DQNLoss`` computes the loss) or ``direct`` (this module).
LOSS_IMPLS = ("torchrl", "direct")


def _first_argmax_one_hot(values: torch.Tensor) -> torch.Tensor:
    return nn.functional.one_hot(values.argmax(-1), values.shape[-1])


class DirectDQNLoss(nn.Module):
    """``DQNLoss``'s double-DQN loss on ``loss_module``'s parameters, without its plumbing.

    Args:
        loss_module: the recipe's ``DQNLoss`` (``double_dqn=True``, ``delay_value=True``,
            one-hot actions, a TD(0) value estimator), already on its device.
        net: the Q network inside ``loss_module``'s actor, ``[*B, T, H, W] -> [*B, actions]``.

    ``forward(batch)`` returns ``TensorDict(loss=...)``, as ``DQNLoss`` does.
    """

    def __init__(self, loss_module, net: nn.Module) -> None:
        super().__init__()
        if not getattr(loss_module, "double_dqn", False) or not getattr(loss_module, "delay_value", False):
            raise ValueError("DirectDQNLoss computes the double-DQN loss: it needs a DQNLoss built with "
                             "double_dqn=True and delay_value=True")
        if getattr(loss_module, "action_space", None) not in ("one-hot", "one_hot"):
            raise ValueError(f"DirectDQNLoss reads one-hot actions; the DQNLoss has action_space="
                             f"{getattr(loss_module, 'action_space', None)!r}")
        online = list(loss_module.value_network_params.values(True, True))
        mine = list(net.parameters())
        if len(online) != len(mine) or any(a is not b for a, b in zip(online, mine)):
            raise ValueError("DirectDQNLoss: net's parameters are not the DQNLoss's online parameters (build it "
                             "from the network of the actor the loss was made with, after moving the loss)")
        self.loss_module = [loss_module]  # a list: not a sub-module (its state_dict stays the DQNLoss's)
        self.net = net
        target = copy.deepcopy(net)
        names = [name for name, _ in target.named_parameters()]
        targets = list(loss_module.target_value_network_params.values(True, True))
        if len(names) != len(targets):
            raise ValueError("DirectDQNLoss: the DQNLoss's target parameters do not match the network's")
        for name, tensor in zip(names, targets):  # the target module reads the updater's tensors themselves
            owner, _, leaf = name.rpartition(".")
            module = target.get_submodule(owner) if owner else target
            del module._parameters[leaf]
            setattr(module, leaf, tensor)  # a plain attribute: no gradient, not in parameters()
        self.target = [target]  # not a sub-module either: its tensors belong to the DQNLoss
        self._targets = targets
        self.loss_function = str(loss_module.loss_function)
        from torchrl.objectives.value import TD0Estimator

        estimator = loss_module.value_estimator
        if not isinstance(estimator, TD0Estimator) or getattr(estimator, "average_rewards", False):
            raise ValueError(f"DirectDQNLoss computes the TD(0) target without reward standardisation; the DQNLoss "
                             f"has {type(estimator).__name__}(average_rewards="
                             f"{getattr(estimator, 'average_rewards', None)})")
        keys = loss_module.tensor_keys
        if (keys.action, keys.reward, keys.done, keys.terminated) != ("action", "reward", "done", "terminated") or \
                list(loss_module.value_network.in_keys) != ["pixels"]:
            raise ValueError("DirectDQNLoss reads 'pixels', 'action', ('next', 'reward' | 'done' | 'terminated'): the "
                             "DQNLoss was set to other keys")

    @property
    def target_net(self) -> nn.Module:
        return self.target[0]

    def forward(self, batch: TensorDictBase) -> TensorDict:
        loss_module = self.loss_module[0]
        if next(iter(loss_module.target_value_network_params.values(True, True))) is not self._targets[0]:
            raise RuntimeError("DirectDQNLoss: the DQNLoss's target tensors were replaced (moved to another device or "
                               "dtype?) after it was built; build it again with make_loss_fn")
        q = self.net(batch["pixels"])
        pred = (q * batch["action"]).sum(-1)  # Q(s, a) of the taken one-hot action
        nxt = batch["next", "pixels"]
        reward = batch["next", "reward"]
        with torch.no_grad():
            next_action = _first_argmax_one_hot(self.net(nxt))  # the online network picks ...
            next_value = (self.target_net(nxt) * next_action).sum(-1, keepdim=True)  # ... the target rates
            gamma = loss_module.value_estimator.gamma.to(reward.device)  # read each time, as DQNLoss does
            steps = batch.get("steps_to_next_obs", None)
            if steps is not None:
                gamma = gamma ** steps.view_as(reward)
            terminated = batch.get(("next", "terminated"), None)
            if terminated is None:
                terminated = batch["next", "done"]
            target = td0_return_estimate(gamma=gamma, next_state_value=next_value, reward=reward,
                                         terminated=terminated).squeeze(-1)
        loss = distance_loss(pred, target, self.loss_function).mean()
        return TensorDict(loss=loss)
