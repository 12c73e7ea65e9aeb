"""What the reward pays for scripted flights at a bar, zone by zone.

    python studies/crossing_reward.py [--reward proposed] [--param key=value ...]
        [--reading NAME[:key=value,...] ...] [--literal]

Start 1 of the training maze faces a low bar (top 1.35 m) 2 m ahead. Scripted
flights: climb to a height, fly over the bar, descend back to the 1.2 m
cruise altitude; and a climb that stops at 1.7 m, where a trained agent
(proposed seed 2 of round 5, trained with a yaw-count option since removed) hovered.

Start 2 faces a high bar (1.15-3.0 m) 2 m ahead. Placed at 2.2 m, where
agents that stayed high after a low bar turned back (studies/journal.md, round 7):
turn back (yaw 180 deg and fly 2 m away), or descend to 0.7 m, fly under the
bar and climb back to 1.2 m.

For each: steps, the reward summed per zone, and the total. A learned hover or
turn-back is worth comparing against these sums.
"""

from __future__ import annotations

from scripted import fly, scripted_arg_parser, scripted_sim

START, BAR_X = 1, 9.5  # low bar
HIGH_START, HIGH_BAR_X, HIGH_Z = 2, 19.0, 2.2  # high bar, approached from above the flight level


def crossing_plan(height: float) -> list:
    return [("forward_fast", lambda o: o["pose"][0] > BAR_X - 1.6),
            ("climb_fast", lambda o: o["pose"][2] > height),
            ("forward_fast", lambda o: o["pose"][0] > BAR_X + 1.5),
            ("descend_fast", lambda o: o["pose"][2] < 1.25)]


HOVER_PLAN = [("forward_fast", lambda o: o["pose"][0] > BAR_X - 1.6), ("climb_fast", lambda o: o["pose"][2] > 1.7)]

# the corridor runs along +x here: heading back is |yaw| near pi
HIGH_TURN_BACK_PLAN = [("forward_fast", lambda o: o["pose"][0] > HIGH_BAR_X - 1.6),
                       ("yaw_left_fast", lambda o: abs(o["pose"][3]) > 3.0),
                       ("forward_fast", lambda o: o["pose"][0] < HIGH_BAR_X - 3.6)]
HIGH_UNDER_PLAN = [("forward_fast", lambda o: o["pose"][0] > HIGH_BAR_X - 1.6),
                   ("descend_fast", lambda o: o["pose"][2] < 0.7),
                   ("forward_fast", lambda o: o["pose"][0] > HIGH_BAR_X + 1.5),
                   ("climb_fast", lambda o: o["pose"][2] > 1.15)]


def main(argv=None):
    ap = scripted_arg_parser(__doc__)
    args = ap.parse_args(argv)
    sim = scripted_sim("train", args)
    flights = {f"cross at {h} m and descend to 1.2 m": crossing_plan(h) for h in (1.85, 2.0, 2.2)}
    flights["climb to 1.7 m and stop"] = HOVER_PLAN
    high = {f"at {HIGH_Z} m before a high bar: turn back": HIGH_TURN_BACK_PLAN,
            f"at {HIGH_Z} m before a high bar: descend, pass under, climb to 1.2 m": HIGH_UNDER_PLAN}
    results = {}
    for label, plan in [*flights.items(), *high.items()]:
        kwargs = {"start": HIGH_START, "altitude": HIGH_Z} if label in high else {"start": START}
        r = results[label] = fly(sim, plan, **kwargs)
        zones = ", ".join(f"{k} {v:+.2f}" for k, v in r["per_zone"].items())
        print(f"{label}: {r['steps']} steps, total {r['total']:+.2f} ({zones}); "
              f"end x {r['x']:.2f} z {r['z']:.2f}, contact {r['contact']}")
    return results


if __name__ == "__main__":
    main()
