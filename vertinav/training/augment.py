"""Random-shift augmentation of the depth stacks a gradient step learns from (DrQ).

Kostrikov, Yarats and Fergus 2020, "Image Augmentation Is All You Need" (DrQ), §3.1: pad each
image by ``pad`` pixels, replicating its border, and crop it back to its size at a random offset,
so the Q network sees every observation shifted by up to ``pad`` pixels each way. Here the shift
is drawn once per depth *stack*, so the ``T`` frames of one observation move together and the
temporal shift still compares aligned frames; ``pixels`` and ``("next", "pixels")`` draw their
shifts independently, as DrQ's observation and next observation do.

:class:`RandomShift` is a TorchRL :class:`~torchrl.envs.transforms.Transform`: given to the
replay buffer (``TensorDictReplayBuffer(transform=...)``), it acts on every sampled batch and
never on what is stored or on what the policy flies with. Its draws come from torch's global
generator, which the recipe seeds and checkpoints.
"""

from __future__ import annotations

import torch
from torchrl.envs.transforms import Transform

__all__ = ["RandomShift", "random_shift"]


def random_shift(pixels: torch.Tensor, pad: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """``pixels`` ``[B, T, H, W]`` (any dtype), each stack shifted by a random ``(dy, dx)`` in ``[-pad, pad]``.

    Replicate padding followed by a crop is a clamped gather: pixel ``(i, j)`` of the result is
    pixel ``(clamp(i + dy), clamp(j + dx))`` of the input, so no padded copy is made and the dtype
    (``uint8`` depth) is kept. ``pad = 0`` returns the input unchanged.
    """
    if pad == 0:
        return pixels
    if pixels.dim() != 4:
        raise ValueError(f"random_shift expects [batch, frames, H, W], got shape {tuple(pixels.shape)}")
    b, t, h, w = pixels.shape
    dy, dx = torch.randint(-pad, pad + 1, (2, b, 1), generator=generator, device=pixels.device)
    rows = (torch.arange(h, device=pixels.device) + dy).clamp_(0, h - 1)  # [B, H]
    cols = (torch.arange(w, device=pixels.device) + dx).clamp_(0, w - 1)  # [B, W]
    shifted = torch.gather(pixels, 2, rows[:, None, :, None].expand(b, t, h, w))
    return torch.gather(shifted, 3, cols[:, None, None, :].expand(b, t, h, w))


class RandomShift(Transform):
    """DrQ's random shift on sampled batches: ``RandomShift(pad=4)`` moves each stack by up to 4 pixels.

    Args:
        pad: the largest shift, in pixels, each way (DrQ: 4 on 84 x 84 images); >= 1.
        in_keys: the image keys, each ``[*batch, T, H, W]``; default ``pixels`` and ``("next", "pixels")``.
    """

    def __init__(self, pad: int, in_keys=None) -> None:
        if int(pad) != pad or pad < 1:
            raise ValueError(f"RandomShift pad must be an integer >= 1, got {pad!r}")
        in_keys = in_keys if in_keys is not None else ["pixels", ("next", "pixels")]
        super().__init__(in_keys=in_keys, out_keys=in_keys)
        self.pad = int(pad)

    def _apply_transform(self, pixels: torch.Tensor) -> torch.Tensor:
        lead = pixels.shape[:-3]
        flat = pixels.reshape(-1, *pixels.shape[-3:])
        return random_shift(flat, self.pad).reshape(*lead, *pixels.shape[-3:])
