"""Fly kept trials again from a kept checkpoint, and say where the new flights differ.

A results table is only as good as one's ability to regenerate it. ``recipes/evaluate.py`` flies
Table I's trials to a 1000 s cap; :func:`refly` flies the first ``trials`` of one (map, method)
through the same code (:func:`~vertinav.eval.protocol.evaluate_job`) to a shorter cap, and
:func:`reflight_mismatches` checks them against the kept rows (``trials.csv``): every trial the kept
table says ended before the cap must end the same way, at the same flight time and travel distance;
every other one must still be flying at the cap. A flight that diverged anywhere before its end (a
changed simulator, controller, camera, network or seed stream) is reported.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path

from vertinav.eval.protocol import evaluate_job, policy_flight
from vertinav.policy import load_q_network

# recipes/config/evaluate.yaml: the trials' seed and start-pose noise
TABLE1_SEED = 1234
TABLE1_START_NOISE = {"xy": 0.3, "z": 0.15, "yaw_deg": 15.0}


def kept_trials(path: str | Path, method: str, map_name: str) -> dict[int, dict]:
    """The kept rows of ``method`` on ``map_name`` in a trials CSV, by trial index."""
    with open(path, newline="") as f:
        return {int(r["trial"]): r for r in csv.DictReader(f) if r["method"] == method and r["map"] == map_name}


def refly(checkpoint: str | Path | None, method: str, map_name: str, trials: int, cap_s: float,
          seed: int = TABLE1_SEED, start_noise: Mapping | None = None, image_from: str | Path | None = None
          ) -> list[dict]:
    """Fly trials ``0 .. trials-1`` of ``method`` on ``map_name`` greedily to ``cap_s`` seconds.

    ``checkpoint``: the policy file; None flies the random policy, whose env (camera pipeline, control
    rate, actions: ``policy_flight``) is read from ``image_from`` (the checkpoint its table was flown
    beside). Returns the trial rows
    (``end``, ``flight_time``, ``travel_distance``, ...).
    """
    info_path = checkpoint if checkpoint is not None else image_from
    if info_path is None:
        raise ValueError("the random policy needs image_from: a checkpoint whose camera pipeline it flies with")
    info = load_q_network(info_path)[1]
    cfg = {"seed": int(seed), "start_noise": dict(start_noise or TABLE1_START_NOISE), "jobs": 1, "threads": 1,
           "flight_time_cap": float(cap_s), "methods": {method: checkpoint}, "record": {"trials": 0},
           "epsilon": 0.0, "depth_noise": None, "disturbance": None}
    _, _, results, _, _ = evaluate_job((map_name, method, int(trials), cfg, info["image"], info["frames"],
                                        info["camera"], policy_flight(info)["sim"]))
    return results


def reflight_mismatches(results: list[Mapping], kept: Mapping[int, Mapping], cap_s: float, tol: float = 1e-3,
                        cap_tol: float = 0.21) -> tuple[list[str], int]:
    """``(mismatches, ended)``: how the new flights differ from the kept rows, and how many kept trials
    ended before ``cap_s`` (so were checked to the end).

    A kept trial that ended before the cap must end the same way, within ``tol`` in flight time and
    travel distance; one that flew past the cap must still fly at it (no collision, flight time
    within ``cap_tol`` of the cap: one control step). A kept row with a ``policy_sha256`` must have been
    flown by the same policy file. An empty list: the flights are the kept ones.
    """
    mismatches, ended = [], 0
    for i, got in enumerate(results):
        if i not in kept:
            mismatches.append(f"trial {i}: not in the kept table")
            continue
        want = kept[i]
        if want.get("policy_sha256") and got.get("policy_sha256") != want["policy_sha256"]:
            mismatches.append(f"trial {i}: flown by policy file {str(got.get('policy_sha256'))[:12]}, "
                              f"kept rows by {want['policy_sha256'][:12]}")
        if float(want["flight_time"]) < cap_s:
            ended += 1
            if got["end"] != want["end"]:
                mismatches.append(f"trial {i}: ends in {got['end']!r}, kept {want['end']!r}")
            for key in ("flight_time", "travel_distance"):
                if abs(float(got[key]) - float(want[key])) > tol:
                    mismatches.append(f"trial {i}: {key} {float(got[key]):.3f}, kept {float(want[key]):.3f}")
        elif got["end"] == "collision" or abs(float(got["flight_time"]) - cap_s) > cap_tol:
            mismatches.append(f"trial {i}: ends in {got['end']!r} at {float(got['flight_time']):.2f} s; "
                              f"kept, it flew past {cap_s} s")
    return mismatches, ended
