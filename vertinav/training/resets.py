"""Periodic shrink-and-perturb of the online Q network (BBF's resets).

Ash and Adams 2020 ("On Warm-Starting Neural Network Training") shrink the weights and add
fresh noise; Schwarzer et al. 2023 (BBF, §3) apply it every 40k gradient steps to fight the loss
of plasticity of a network trained at a high replay ratio::

    theta <- alpha * theta + (1 - alpha) * phi,    phi ~ the network's initialisation

with ``alpha`` the shrink factor (BBF: 0.5 for the encoder; its head is reset fully). Here one
``alpha`` applies to every parameter of the online network (``optim.reset_shrink``; ``alpha = 0``
is a full reset), every ``optim.reset_interval`` gradient steps. The target network is left to
follow by its soft update (Eq. 6), and Adam's moments are kept.
"""

from __future__ import annotations

import copy

import torch

__all__ = ["shrink_and_perturb"]


@torch.no_grad()
def shrink_and_perturb(net: torch.nn.Module, shrink: float) -> torch.nn.Module:
    """``theta <- shrink * theta + (1 - shrink) * phi`` in place, ``phi`` a fresh initialisation of ``net``.

    ``phi`` comes from each sub-module's own ``reset_parameters`` (torch's default initialisers,
    drawing from torch's global generator), on a copy; ``net``'s parameters keep their identity, so
    an optimiser and a loss module that hold them see the new values. Returns ``net``.
    """
    if not 0.0 <= float(shrink) <= 1.0:
        raise ValueError(f"shrink must be in [0, 1], got {shrink}")
    fresh = copy.deepcopy(net)
    for module in fresh.modules():
        if module is not fresh and hasattr(module, "reset_parameters"):
            module.reset_parameters()
    for theta, phi in zip(net.parameters(), fresh.parameters(), strict=True):
        theta.mul_(shrink).add_(phi, alpha=1.0 - float(shrink))
    return net
