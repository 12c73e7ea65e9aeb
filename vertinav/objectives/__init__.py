"""Losses: the D3QN objective (Eq. 3, 5, 6)."""

from vertinav.objectives.d3qn import LOSS_FUNCTIONS, TARGET_UPDATES, make_d3qn_loss

__all__ = ["make_d3qn_loss", "TARGET_UPDATES", "LOSS_FUNCTIONS"]
