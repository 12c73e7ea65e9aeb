"""What the reward pays at a person standing 4 m behind a low bar (test map C).

    python studies/person_reward.py [--reward proposed] [--param key=value ...]
        [--reading NAME[:key=value,...] ...] [--literal] [--quick]

On map C the corridor from start 0 runs along +x: a low bar at x = 10 m (top 1.35 m),
a person 1.75 m tall at (14.0, -0.6) (head top 1.73 m), then a high bar at x = 18 m
(bottom 1.15 m). Trained agents (studies/journal.md, rounds 16-17) climb to about
1.8 m to pass the bar -- the up zone of Eq. 9 ends where the bar drops out of the
0.45 m clearance band -- and then meet the head at their own altitude.

Flights from (7.5, y0, 1.2) heading +x, to x = 15.5 m (past the person, before the
high bar's turning zone): climb to a crossing height before the bar, fly over it,
then either descend to the 1.2 m cruise altitude at once ("descend") or hold the
height until past the person and descend there ("hold"). For each: the reward summed
per zone, the steps in the Lidar collision zone, the lowest L5 clearance and contact.
``--quick`` flies only the line of the person (y0 = -0.5 m) at 1.85 and 2.2 m.
"""

from __future__ import annotations

import itertools

from scripted import fly, scripted_arg_parser, scripted_sim

START_X, BAR_X, PERSON_X, END_X = 7.5, 10.0, 14.0, 15.5
HEIGHTS = (1.85, 2.0, 2.2, 2.4)
LATERAL = (-0.5, 0.0, 0.5)  # y0: in line with the person (as the crashing agent was), centre, the free side
QUICK = {"lateral": (-0.5,), "heights": (1.85, 2.2)}


def crossing_plan(height: float, after: str) -> list:
    """Climb to ``height`` 1.6 m before the bar, cross, then descend at once or after the person."""
    descend_from = BAR_X + 0.5 if after == "descend" else PERSON_X + 0.5
    return [("forward_fast", lambda o: o["pose"][0] > BAR_X - 1.6),
            ("climb_fast", lambda o: o["pose"][2] > height),
            ("forward_fast", lambda o: o["pose"][0] > descend_from),
            ("descend_fast", lambda o: o["pose"][2] < 1.25),
            ("forward_fast", lambda o: o["pose"][0] > END_X)]


def main(argv=None):
    ap = scripted_arg_parser(__doc__)
    ap.add_argument("--quick", action="store_true", help="only the line of the person, at 1.85 and 2.2 m")
    args = ap.parse_args(argv)
    lateral, heights = (QUICK["lateral"], QUICK["heights"]) if args.quick else (LATERAL, HEIGHTS)
    sim = scripted_sim("map_c", args)
    results = {}
    for y0, height, after in itertools.product(lateral, heights, ("descend", "hold")):
        r = results[(y0, height, after)] = fly(sim, crossing_plan(height, after), max_steps=200,
                                               pose=(START_X, y0, 1.2, 0.0))
        zones = ", ".join(f"{k} {v:+.2f}/{r['zone_steps'][k]}" for k, v in r["per_zone"].items())
        print(f"y0 {y0:+.1f}, cross at {height} m, {after:7s}: total {r['total']:+7.2f} ({zones}); "
              f"end x {r['x']:.2f} z {r['z']:.2f}, lowest L5 {r['min_down']:.2f} m, contact {r['contact']}")
    return results


if __name__ == "__main__":
    main()
