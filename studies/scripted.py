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


def _value(text: str):
    """A number as a float, ``null`` / ``none`` as None, anything else as a word."""
    if text.lower() in ("null", "none"):
        return None
    try:
        return float(text)
    except ValueError:
        return text


def _pairs(items: list[str], option: str) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"{option} {item!r} is not key=value")
        key, value = item.split("=", 1)
        out[key] = _value(value)
    return out


def parse_params(items: list[str]) -> dict:
    """``["key=value", ...]`` to the paper's reward params: numbers as floats, anything else as a word."""
    return _pairs(items, "--param")


def parse_readings(items: list[str], reward: str, literal: bool = False) -> dict:
    """The readings of a flight: the reward's defaults (none with ``literal``), then each
    ``NAME[:key=value,...]`` of ``items`` added, or its params set over the default's."""
    from vertinav.envs.rewards import DEFAULT_READINGS

    readings = {} if literal else {name: {} for name in DEFAULT_READINGS.get(reward, [])}
    for item in items:
        name, _, rest = item.partition(":")
        if not name:
            raise SystemExit(f"--reading {item!r}: give NAME[:key=value,...]")
        params = _pairs([p for p in rest.split(",") if p], f"--reading {name}:")
        readings[name] = {**readings.get(name, {}), **params}
    return readings


def scripted_arg_parser(doc: str) -> argparse.ArgumentParser:
    """The options every scripted-flight study takes: ``--reward``, repeated ``--param key=value``
    (the paper's parameters), repeated ``--reading NAME[:key=value,...]`` and ``--literal``."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reward", default="proposed", help="proposed (Eqs. 7-9) or baseline (Eq. 10)")
    ap.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                    help="a paper parameter of the reward (reward_params), a number or a word")
    ap.add_argument("--reading", action="append", default=[], metavar="NAME[:KEY=VALUE,...]",
                    help="add a named reading (vertinav/envs/rewards/readings.py), or set params of a default one")
    ap.add_argument("--literal", action="store_true",
                    help="start from no readings (the paper literally) instead of the reward's defaults")
    return ap


def scripted_sim(map_name: str, args: argparse.Namespace):
    """A ``NavSimulator`` on ``map_name`` for scripted flights: exact start poses, and only
    real contact ends a flight, so a pass through the Lidar collision zone is scored whole.
    Prints the reward it flies with; a parameter or reading the reward does not know is an error."""
    from vertinav.envs import NavSimulator

    params = parse_params(args.param)
    readings = parse_readings(args.reading, args.reward, args.literal)
    try:
        sim = NavSimulator({"map": map_name, "reward": args.reward, "reward_params": params,
                            "reward_readings": readings,
                            "start_noise": {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}, "terminate_on_lidar": False})
    except ValueError as err:
        raise SystemExit(f"{err}\n(here: --param KEY=VALUE sets a paper parameter, "
                         "--reading NAME[:KEY=VALUE,...] a reading)") from None
    print(f"{args.reward} reward, params {params or 'of the paper'}, readings {readings or 'none (literal)'}")
    return sim
