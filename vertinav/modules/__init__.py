"""Networks and actors: temporal-shift dueling Q networks (§IV-A, Fig. 1, Eq. 4)."""

from vertinav.modules.q_network import (
    ARCHS,
    SHIFTS,
    DuelingHead,
    StackedFramesQNetwork,
    TSMQNetwork,
    make_egreedy,
    make_q_network,
    make_qvalue_actor,
)
from vertinav.modules.temporal_shift import DEFAULT_FOLD_DIV, SHIFT_MODES, TemporalShift

__all__ = [
    "ARCHS",
    "SHIFTS",
    "SHIFT_MODES",
    "DEFAULT_FOLD_DIV",
    "DuelingHead",
    "TemporalShift",
    "TSMQNetwork",
    "StackedFramesQNetwork",
    "make_q_network",
    "make_qvalue_actor",
    "make_egreedy",
]
