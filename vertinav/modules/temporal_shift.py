"""Temporal shift of feature channels between frames (§IV-A, Fig. 1).

The paper inserts a parameter-free *temporal shift* between the convolution
layers of a per-frame CNN (Fig. 1): part of the channels of each frame's
feature map is taken from the previous frame, so that later convolutions mix
information across time at no extra FLOPs or parameters.  This follows the
Temporal Shift Module of Lin et al., "TSM: Temporal Shift Module for Efficient
Video Understanding" (ICCV 2019).
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["TemporalShift", "SHIFT_MODES", "DEFAULT_FOLD_DIV"]

SHIFT_MODES = ("forward", "bidirectional")

#: Default ``fold_div`` per mode: the paper's s = 5 for the one-directional
#: (online, causal) shift, TSM's 8 for the original bidirectional shift.
DEFAULT_FOLD_DIV = {"forward": 5, "bidirectional": 8}


class TemporalShift(nn.Module):
    """Shift a fraction of the channels along the time axis (§IV-A, Fig. 1).

    Input and output have shape ``[B, T, C, H, W]`` (any number of leading
    dimensions before ``T`` is accepted: the time axis is ``-4`` and the
    channel axis ``-3``).  With ``fold = C // fold_div``:

    * ``mode="forward"`` (the paper, default ``fold_div = s = 5``): channels
      ``[0, fold)`` of frame ``t`` are replaced by those of frame ``t-1``;
      frame ``0`` gets zeros there.  All other channels are unchanged.  The
      shift is causal, so it can run online on a sliding frame window.
    * ``mode="bidirectional"`` (original TSM, default ``fold_div = 8``):
      channels ``[0, fold)`` come from frame ``t-1`` (zeros at ``t=0``) and
      channels ``[fold, 2*fold)`` from frame ``t+1`` (zeros at ``t=T-1``).

    The module has no parameters, preserves the shape and never modifies its
    input in place.  When ``C < fold_div`` (``fold == 0``) it is the identity.

    Args:
        mode: ``"forward"`` or ``"bidirectional"``.
        fold_div: the divisor ``s``; ``None`` takes the mode's default
            (:data:`DEFAULT_FOLD_DIV`).
    """

    def __init__(self, mode: str = "forward", fold_div: int | None = None) -> None:
        super().__init__()
        if mode not in SHIFT_MODES:
            raise ValueError(
                f"TemporalShift mode must be one of {SHIFT_MODES}, got {mode!r}"
            )
        if fold_div is None:
            fold_div = DEFAULT_FOLD_DIV[mode]
        fold_div = int(fold_div)
        min_div = 2 if mode == "bidirectional" else 1
        if fold_div < min_div:
            raise ValueError(
                f"fold_div must be >= {min_div} for mode {mode!r}, got {fold_div}"
            )
        self.mode = mode
        self.fold_div = fold_div

    def extra_repr(self) -> str:
        return f"mode={self.mode!r}, fold_div={self.fold_div}"

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() < 4:
            raise ValueError(
                "TemporalShift expects a tensor of shape [B, T, C, H, W], "
                f"got shape {tuple(x.shape)}"
            )
        fold = x.shape[-3] // self.fold_div
        # A copy in the input's memory layout (channels-last convolutions stay channels-last),
        # then the shifted channels written into it: no concatenation, one pass over the data.
        out = x.clone()
        if fold == 0:
            return out
        # Channels [0, fold) from the previous frame: zeros at t=0, then 0..T-2.
        out[..., 1:, :fold, :, :] = x[..., :-1, :fold, :, :]
        out[..., :1, :fold, :, :] = 0
        if self.mode == "bidirectional":
            # channels [fold, 2*fold) from the next frame, zeros at T-1.
            out[..., :-1, fold : 2 * fold, :, :] = x[..., 1:, fold : 2 * fold, :, :]
            out[..., -1:, fold : 2 * fold, :, :] = 0
        return out
