"""D3QN objective: double DQN loss with a dueling network and a target net.

* Eq. 3 -- the TD loss ``L = E[ l(Q(s, a) - y) ]`` with ``l`` the smooth-L1
  (Huber) loss by default;
* Eq. 5 -- the double-DQN target
  ``y = r + gamma * (1 - terminated) * Q_target(s', argmax_a Q_online(s', a))``
  (the online network picks the action, the target network rates it);
* Eq. 6 -- the soft (Polyak) target update
  ``theta_target <- tau * theta + (1 - tau) * theta_target``
  (or, alternatively, a hard copy every ``hard_update_period`` steps).

The dueling architecture itself (Eq. 4) lives in the Q network
(:mod:`vertinav.modules.q_network`).
"""

from __future__ import annotations

from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate
from torchrl.objectives.utils import ValueEstimators

__all__ = ["make_d3qn_loss", "TARGET_UPDATES", "LOSS_FUNCTIONS"]

TARGET_UPDATES = ("soft", "hard")
#: the TD distances TorchRL's ``DQNLoss`` takes (``distance_loss``): Huber, squared, absolute
LOSS_FUNCTIONS = ("smooth_l1", "l2", "l1")


def make_d3qn_loss(
    actor,
    gamma: float = 0.99,
    tau: float = 0.005,
    target_update: str = "soft",
    hard_update_period: int = 1000,
    loss_function: str = "smooth_l1",
    delay_value: bool = True,
    double_dqn: bool = True,
):
    """Build the D3QN loss (Eq. 3, 5) and its target-network updater (Eq. 6).

    Args:
        actor: a ``QValueActor`` (see
            :func:`vertinav.modules.make_qvalue_actor`) writing one-hot actions.
        gamma: discount factor of the TD(0) target.
        tau: Polyak factor of the soft update (Eq. 6), ``target_update="soft"``.
        target_update: ``"soft"`` (:class:`~torchrl.objectives.SoftUpdate`,
            every call of ``step()``) or ``"hard"``
            (:class:`~torchrl.objectives.HardUpdate`, copy on every
            ``hard_update_period``-th call of ``step()``).
        hard_update_period: copy interval of the hard update.
        loss_function: ``"smooth_l1"`` (Huber), ``"l2"`` or ``"l1"``.
        delay_value: keep a separate target network (required by double DQN).
        double_dqn: use the double-DQN target of Eq. 5 (``False``: the vanilla
            ``max_a Q_target(s', a)`` target).

    Returns:
        ``(loss_module, target_updater)``: a :class:`torchrl.objectives.DQNLoss`
        with a TD(0) value estimator, and the updater whose ``step()`` must be
        called after each optimiser step.  ``target_updater`` is ``None`` when
        ``delay_value=False`` (no target network to update).

    The loss reads ``"action"`` (one-hot), the actor's observation key and
    ``("next", "reward" | "done" | "terminated" | <observation>)``; it writes
    ``"td_error"`` (for prioritized replay).  Only ``terminated`` stops the
    bootstrap: a truncated (time-out) transition still bootstraps.  n-step
    returns come from the replay pipeline (e.g. ``torchrl.envs.MultiStep``):
    a ``"steps_to_next_obs"`` entry makes the TD(0) estimator discount by
    ``gamma ** steps_to_next_obs``.
    """
    if target_update not in TARGET_UPDATES:
        raise ValueError(
            f"target_update must be one of {TARGET_UPDATES}, got {target_update!r}"
        )
    if loss_function not in LOSS_FUNCTIONS:
        raise ValueError(f"loss_function must be one of {LOSS_FUNCTIONS}, got {loss_function!r}")
    if double_dqn and not delay_value:
        raise ValueError("double_dqn=True requires delay_value=True (a target network)")
    if not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma}")
    loss_module = DQNLoss(
        actor,
        loss_function=loss_function,
        delay_value=delay_value,
        double_dqn=double_dqn,
        action_space="one-hot",
    )
    loss_module.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
    if not delay_value:
        return loss_module, None
    if target_update == "soft":
        if not 0.0 < float(tau) <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {tau}")
        updater = SoftUpdate(loss_module, tau=tau)
    else:
        if int(hard_update_period) < 1:
            raise ValueError(
                f"hard_update_period must be >= 1, got {hard_update_period}"
            )
        updater = HardUpdate(
            loss_module, value_network_update_interval=int(hard_update_period)
        )
    return loss_module, updater
