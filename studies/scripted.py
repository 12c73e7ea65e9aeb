"""Scripted flights: what a reward pays for a planned manoeuvre, zone by zone.

A plan is a list of ``(action name, stop-when(obs))``: each action repeats until its
condition holds. Used by ``studies/crossing_reward.py`` (bars),
``studies/pillar_reward.py`` (the pillar in mid-corridor) and ``studies/person_reward.py``
(a person behind a bar) to compare what a learned stall or turn-back earns against a
clean passage.
"""

from __future__ import annotations

import argparse
import collections

from vertinav.envs.rewards import ZONE_NAMES


def fly(sim, plan: list, max_steps: int = 200, start: int = 0, altitude: float | None = None,
        pose: tuple[float, float, float, float] | None = None) -> dict:
    """Fly ``plan`` from ``start`` (at ``altitude`` if given, or from ``pose`` = (x, y, z, yaw)
    if given) on a ``NavSimulator``.

    Returns the steps, the reward summed per zone and in total, the steps per zone,
    the zone of every step, the final x, y, z, the lowest clearance to anything below
    (L5, m) and whether it touched anything.
    """
    index = {a.name: i for i, a in enumerate(sim.actions)}
    unknown = [name for name, _ in plan if name not in index]
    if unknown:
        raise ValueError(f"unknown action(s) {unknown} in the plan; known: {sorted(index)}")
    obs = sim.reset(start)
    if pose is not None and altitude is not None:
        raise ValueError("give either altitude or pose, not both")
    if altitude is not None:
        x, y, _, yaw = sim.pose()
        sim.set_pose(x, y, altitude, yaw)
    if pose is not None:
        sim.set_pose(*pose)
        obs = {**obs, "pose": sim.pose()}
    per_zone, zone_steps, steps, zones = collections.Counter(), collections.Counter(), 0, []
    min_down = float("inf")
    for name, done in plan:
        while not done(obs) and steps < max_steps and not obs["terminated"]:
            obs = sim.step(index[name])
            steps += 1
            per_zone[ZONE_NAMES[obs["zone"]]] += obs["reward"]
            zone_steps[ZONE_NAMES[obs["zone"]]] += 1
            zones.append(ZONE_NAMES[obs["zone"]])
            min_down = min(min_down, float(obs["lidar"][4]))  # L5 (d1, min_x2, min_x3, up, down)
    return {"steps": steps, "total": sum(per_zone.values()), "per_zone": dict(per_zone), "zone_steps": dict(zone_steps),
            "zones": zones, "x": float(obs["pose"][0]), "y": float(obs["pose"][1]), "z": float(obs["pose"][2]),
            "min_down": min_down, "contact": bool(obs["contact"])}


def parse_params(items: list[str]) -> dict:
    """``["key=value", ...]`` to reward params: numbers as floats, anything else as a word."""
    params = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"--param {item!r} is not key=value")
        key, value = item.split("=", 1)
        try:
            params[key] = float(value)
        except ValueError:
            params[key] = value
    return params


def scripted_arg_parser(doc: str) -> argparse.ArgumentParser:
    """The options every scripted-flight recipe takes: ``--reward`` and repeated ``--param key=value``."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reward", default="proposed")
    ap.add_argument("--param", action="append", default=[], help="reward_params key=value (a number or a word)")
    return ap


def scripted_sim(map_name: str, args: argparse.Namespace):
    """A ``NavSimulator`` on ``map_name`` for scripted flights: exact start poses, and only
    real contact ends a flight, so a pass through the Lidar collision zone is scored whole."""
    from vertinav.envs import NavSimulator

    return NavSimulator({"map": map_name, "reward": args.reward, "reward_params": parse_params(args.param),
                         "start_noise": {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}, "terminate_on_lidar": False})
