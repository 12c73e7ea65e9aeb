"""One D3QN gradient step: the learner's hot path, shared by the recipe and the benchmark."""

from __future__ import annotations

import torch


def gradient_step(loss_module, optimizer, target_updater, batch, max_grad_norm: float) -> torch.Tensor:
    """DQNLoss (double targets) -> Adam step with clipped gradients -> target update (Eq. 6)."""
    loss = loss_module(batch)["loss"]
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(loss_module.parameters(), max_grad_norm)
    optimizer.step()
    target_updater.step()  # soft update after every gradient step (or hard, every N)
    return loss.detach()
