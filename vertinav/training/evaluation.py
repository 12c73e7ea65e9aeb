"""Greedy flights of a Q policy during training: the evaluation protocol's flight loop."""

from __future__ import annotations

from torchrl.envs.utils import ExplorationType, set_exploration_type

from vertinav.eval.protocol import fly_trials


def fly_greedy(env, policy, trials: int, seed: int) -> list[dict]:
    """Fly ``trials`` greedy trials side by side in ``env`` (``make_eval_env``: one drone each) through
    :func:`vertinav.eval.protocol.fly_trials`; each ends at real contact or the step cap.

    Returns one dict per trial: ``travel_distance``, ``flight_time``, ``end`` and action counts.
    """
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        results, _ = fly_trials(env, policy, trials, seed, "greedy evaluation", progress=False)
    return results
