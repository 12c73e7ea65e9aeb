"""Where does a trained policy stop making progress? Greedy trials, one line each.

    python studies/diagnose.py checkpoints/d3qn_proposed.pt --map map_c --trials 8 --steps 1000

For each trial: how it ended, the final pose, the travel distance, the net
progress along the circuit (a drone shuttling between two bars travels far but
makes none), the bars it crossed, the altitude range, and the reward zones and
actions of its last ``--window`` steps. A drone
yawing in the turning zone at a bar for hundreds of steps shows up as
``zones {turning: 100}`` with yaw actions and no progress in the window.
With ``--turn-backs``, every point where a trial reversed its direction along
the circuit: the step, the altitude, and the zones of the 40 steps before it.
With ``--q-values``, what the network expects: the mean greedy Q per zone over the
trial, and before a collision the Q of every action (does it see the crash coming?).
The trials are those of the Table I protocol (``vertinav.eval.protocol.trial_env``).
"""

from __future__ import annotations

import argparse
import collections

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from vertinav.envs.maps import load_map
from vertinav.envs.rewards import ZONE_NAMES
from vertinav.eval.progress import circuit_progress, turn_backs
from vertinav.eval.protocol import fly_trials, policy_flight, trial_env
from vertinav.modules import make_qvalue_actor
from vertinav.policy import load_q_network


@torch.no_grad()
class _Trace:
    """What the protocol's flight loop (``fly_trials``) shows at each step, kept per drone."""

    def __init__(self):
        self.poses, self.zones, self.actions, self.dists, self.qvalues = [], [], [], [], []
        self.done, self.terminated = [], []

    def __call__(self, td, active):
        nxt = td["next"]
        n = len(active)
        self.actions.append(td["action"].float().argmax(-1).numpy().copy())
        self.qvalues.append(td["action_value"].reshape(n, -1).numpy().copy())
        self.poses.append(nxt["pose"].numpy().copy())
        self.zones.append(nxt["zone"].numpy().reshape(n).copy())
        self.dists.append(nxt["travel_distance"].numpy().reshape(n).copy())
        self.done.append(nxt["done"].numpy().reshape(n).copy())
        self.terminated.append(nxt["terminated"].numpy().reshape(n).copy())


def diagnose(checkpoint: str, map_name: str, trials: int, steps: int, window: int, seed: int,
             disturbance: dict | None = None) -> list[dict]:
    net, info = load_q_network(checkpoint)
    image = dict(info["image"], size=(info["height"], info["width"]))
    sim = policy_flight(info)["sim"]  # the policy's control rate, actions and camera
    env = trial_env(map_name, trials, steps / sim["control_hz"], {"xy": 0.3, "z": 0.15, "yaw_deg": 15.0}, image,
                    info["frames"], disturbance=disturbance, camera=info["camera"], sim=sim)
    actor = make_qvalue_actor(net, env.action_spec)
    names = env.base_env.action_names
    trace = _Trace()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        fly_trials(env, actor, trials, seed, f"diagnose {map_name}", recorder=trace)
    poses, zones, actions, dists, qvalues = trace.poses, trace.zones, trace.actions, trace.dists, trace.qvalues
    done = np.array(trace.done)  # [steps, trials]
    ended = np.where(done.any(0), done.argmax(0) + 1, len(done))
    spec = load_map(map_name)
    bars = [spec.corridor.project(o.xy)[0] for o in spec.obstacles if o.kind == "bar"]
    out = []
    for i in range(trials):
        n = int(ended[i])
        lo = max(0, n - window)
        z = [p[i][2] for p in poses[:n]]
        out.append({
            "trial": i, "steps": n, "collided": bool(trace.terminated[n - 1][i]),
            "pose": [round(float(v), 2) for v in poses[n - 1][i]],
            "travel_distance": round(float(dists[n - 1][i]), 1),
            **dict(zip(("net_progress", "bars_crossed"),
                       circuit_progress(spec.corridor, np.array([p[i][:2] for p in poses[:n]]), bars))),
            "progress_in_window": round(float(dists[n - 1][i] - (dists[lo - 1][i] if lo else 0.0)), 2),
            "altitude_range": (round(float(min(z)), 2), round(float(max(z)), 2)),
            "zones": dict(collections.Counter(ZONE_NAMES[int(zz[i])] for zz in zones[lo:n]).most_common()),
            "zones_before_end": [ZONE_NAMES[int(zz[i])] for zz in zones[max(0, n - 6):n - 1]],
            "actions_before_end": [names[int(a[i])] for a in actions[max(0, n - 5):n]],
            "actions": dict(collections.Counter(names[int(a[i])] for a in actions[lo:n]).most_common(4)),
            "greedy_q_by_zone": {ZONE_NAMES[k]: round(float(np.mean([q[i].max() for q, zz in zip(qvalues[:n], zones[:n])
                                                                     if int(zz[i]) == k])), 2)
                                 for k in sorted({int(zz[i]) for zz in zones[:n]})},
            "q_before_end": [{a: float(v) for a, v in zip(names, q[i])} for q in qvalues[max(0, n - 3):n]],
            "turn_backs": [
                {"step": k, "arc": round(arc, 1), "altitude": round(float(poses[k][i][2]), 2),
                 "zones": dict(collections.Counter(ZONE_NAMES[int(zz[i])] for zz in zones[max(0, k - 40):k + 1]))}
                for k, arc in turn_backs(spec.corridor, np.array([p[i][:2] for p in poses[:n]]))],
        })
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint")
    ap.add_argument("--map", default="map_c")
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--steps", type=int, default=1000, help="control steps per trial (5 per simulated second)")
    ap.add_argument("--window", type=int, default=100, help="last steps summarised per trial")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--turn-backs", action="store_true", help="list where each trial reversed along the circuit")
    ap.add_argument("--q-values", action="store_true",
                    help="the mean greedy Q per zone, and the Q of every action in the 3 steps before a collision")
    ap.add_argument("--disturbance", type=float, default=None, metavar="FORCE_STD",
                    help="fly with the in-flight air disturbance of this std (N; time constant 1 s)")
    args = ap.parse_args(argv)
    push = None if args.disturbance is None else {"force_std": args.disturbance, "time_constant": 1.0}
    rows = diagnose(args.checkpoint, args.map, args.trials, args.steps, args.window, args.seed, push)
    for r in rows:
        print(f"trial {r['trial']}: {'collided at step ' + str(r['steps']) if r['collided'] else 'flew all steps'}, "
              f"TD {r['travel_distance']} m ({r['progress_in_window']} m in the last {args.window} steps), "
              f"pose {r['pose']}, altitude {r['altitude_range'][0]}-{r['altitude_range'][1]} m")
        print(f"    net progress along the circuit {r['net_progress']:+.1f} m, bars crossed {r['bars_crossed']}")
        print(f"    zones {r['zones']}\n    actions {r['actions']}")
        if r["collided"]:
            print(f"    before the collision: zones {r['zones_before_end']}, actions {r['actions_before_end']}")
        if args.q_values:
            print(f"    mean greedy Q per zone (zone of the step's outcome) {r['greedy_q_by_zone']}")
            if r["collided"]:
                for k, q in enumerate(r["q_before_end"]):
                    print(f"    Q at step {r['steps'] - len(r['q_before_end']) + k + 1}: "
                          + ", ".join(f"{a} {v:+.1f}" for a, v in q.items()))
        if args.turn_backs:
            for t in r["turn_backs"]:
                print(f"    turned back at step {t['step']}, arc {t['arc']} m, altitude {t['altitude']} m, "
                      f"zones of the 40 steps before {t['zones']}")
    stalled = sum(not r["collided"] and r["progress_in_window"] < 1.0 for r in rows)
    print(f"stalled (< 1 m in the last {args.window} steps, no collision): {stalled}/{len(rows)}")
    if args.turn_backs:
        alts = [t["altitude"] for r in rows for t in r["turn_backs"]]
        print(f"turn-backs: {len(alts)} in {len(rows)} trials" + (f", altitude {min(alts)}-{max(alts)} m" if alts else ""))
    print(f"mean TD {np.mean([r['travel_distance'] for r in rows]):.1f} m, "
          f"mean |net progress| {np.mean([abs(r['net_progress']) for r in rows]):.1f} m, "
          f"bars crossed per trial {np.mean([r['bars_crossed'] for r in rows]):.1f}")


if __name__ == "__main__":
    main()
