"""What the reward pays for getting past the pillar in mid-corridor.

    python studies/pillar_reward.py [--reward proposed] [--param key=value ...]
        [--reading NAME[:key=value,...] ...] [--literal] [--quick]

Every map has a pillar (radius 0.3 m) in the middle of the 3 m corridor at arc 62 m,
which leaves two 1.2 m gaps. Start 3 of test map A (arc 57 m, at (35, 20) heading -x)
faces it 5 m ahead, at (30, 20); trained agents stall or crash there
(studies/journal.md, rounds 7, 13 and 14).

Flights: turn back (yaw 180 deg and fly 2 m away); and a grid of slalom passes:
fly forward to x0, yaw by a, fly on until the lateral offset reaches y_stop, yaw
back, and fly until 3 m past the pillar. For the passes: how many get by without
contact, how many of those never enter the Lidar collision zone (which ends a
training episode under ``terminate_on_lidar``, the proposed recipe's default),
and the best total of each kind. ``--quick`` flies only the two passes that are
best of their kind under the default reward.
"""

from __future__ import annotations

import itertools
import math

from scripted import fly, scripted_arg_parser, scripted_sim

START, PILLAR_X, CORRIDOR_Y = 2, 30.0, 20.0  # map A; the corridor runs along -x here
PAST_X = PILLAR_X - 3.0

GRID = {"yaw_rad": (0.15, 0.25, 0.35), "offset_m": (0.3, 0.4, 0.45, 0.5, 0.55, 0.6),
        "x0": (34.8, 34.0, 33.2), "speed": ("fast", "slow")}
# best of their kind under the default reward (python studies/pillar_reward.py)
QUICK = [(0.15, 0.55, 34.0, "fast"), (0.15, 0.6, 34.0, "fast")]


def _off_heading(obs) -> float:
    return abs((obs["pose"][3] - math.pi + math.pi) % (2 * math.pi) - math.pi)


TURN_BACK_PLAN = [("forward_fast", lambda o: o["pose"][0] < PILLAR_X + 1.5),
                  ("yaw_left_fast", lambda o: _off_heading(o) > math.pi - 0.1),
                  ("forward_fast", lambda o: o["pose"][0] > PILLAR_X + 3.5)]


def slalom_plan(yaw_rad: float, offset_m: float, x0: float, speed: str) -> list:
    """Yaw by ``yaw_rad`` at ``x0``, drift to ``offset_m`` off the centre line, straighten, fly past."""
    return [("forward_fast", lambda o: o["pose"][0] < x0),
            ("yaw_right_slow", lambda o: _off_heading(o) > yaw_rad),
            (f"forward_{speed}", lambda o: o["pose"][1] > CORRIDOR_Y + offset_m),
            ("yaw_left_slow", lambda o: _off_heading(o) < 0.05),
            ("forward_fast", lambda o: o["pose"][0] < PAST_X)]


def main(argv=None):
    ap = scripted_arg_parser(__doc__)
    ap.add_argument("--quick", action="store_true", help="fly only the two reference passes, not the grid")
    args = ap.parse_args(argv)
    sim = scripted_sim("map_a", args)
    turn_back = fly(sim, TURN_BACK_PLAN, max_steps=400, start=START)
    print(f"turn back: {turn_back['steps']} steps, total {turn_back['total']:+.2f}")
    grid = QUICK if args.quick else list(itertools.product(*GRID.values()))
    passes = []
    for params in grid:
        r = fly(sim, slalom_plan(*params), max_steps=400, start=START)
        r["plan"] = dict(zip(GRID, params))
        if r["x"] < PAST_X + 0.5 and not r["contact"]:
            passes.append(r)
    clean = [r for r in passes if "collision" not in r["zone_steps"]]
    touching = [r for r in passes if "collision" in r["zone_steps"]]
    print(f"slalom passes: {len(passes)} of {len(grid)} get by without contact, {len(clean)} of them "
          f"never enter the Lidar collision zone")
    best = {}
    for kind, group in (("clean", clean), ("through the collision zone", touching)):
        if group:
            r = best[kind] = max(group, key=lambda r: r["total"])
            zones = ", ".join(f"{k} {v:+.2f} in {r['zone_steps'][k]} steps" for k, v in r["per_zone"].items())
            print(f"best pass, {kind}: total {r['total']:+.2f} ({zones}); plan {r['plan']}")
    return {"turn_back": turn_back, "passes": passes, "clean": clean, "touching": touching, "best": best}


if __name__ == "__main__":
    main()
