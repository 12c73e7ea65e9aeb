"""The sim-to-real table (docs/deploy.md, "The sim-to-real table"): agents flown by the evaluation protocol and
by software in the loop under three camera conditions, on the same trials.

    python studies/sim_to_real.py --agents checkpoints/table1_tuned/proposed_s0.pt,checkpoints/table1_tuned/proposed_s1.pt,checkpoints/table1_tuned/proposed_s2.pt \\
        --maps map_a,map_b,map_c --trials 4 --cap 200 --out studies/data/sim_to_real --table-dir docs/results

Conditions, each agent's trials ``0 .. trials-1`` of each map (the protocol's start poses and seeded start
noise, so trial ``i`` starts from the same pose in every condition):

- ``protocol``: the evaluation protocol (``vertinav.eval.reflight.refly``: synchronous 0.2 s steps, the
  exact ray-cast depth of the training env, a trial ending at contact or at the cap);
- ``sitl``: the node's flight logic on the simulated Bebop 2 (``vertinav.deploy.sitl.fly_sitl_trials``:
  30 Hz frames that arrive asynchronously, bebop_autonomy's normalised Twist, the 0.2 s command watchdog)
  with exact depth, at the training speeds (``ros/sitl_training_envelope.yaml``), from the airborne start
  pose with no takeoff settle (the protocol's trials start airborne and fly from their first step);
- ``sitl_noise``: the same with ``DepthNoise`` at its defaults on every frame (a monocular estimator's depth);
- ``sitl_lag``: the same with exact depth, 100 ms from capture to delivery and 10 % of the frames dropped.

Writes ``OUT/trials.csv`` (method ``<agent>_<condition>``; a finished (agent, map, condition) is read back, not
flown again, so a stopped run resumes, and a complete one only rebuilds the table), ``TABLE_DIR/sim_to_real.json``
and ``TABLE_DIR/sim_to_real.md`` (``--table-dir``, default OUT; ``--name`` renames them): per map and
condition the mean over agents of each agent's mean TD, net progress and collisions, and each condition's
ratio to ``protocol`` with a 95 % seed-bootstrap interval, paired by agent (the same agent flies every
condition; 10,000 resamples).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ENVELOPE = ROOT / "ros" / "sitl_training_envelope.yaml"
CONDITIONS = {  # name -> CameraConfig arguments of the simulated camera; protocol: not SITL
    "protocol": None,
    "sitl": {},
    "sitl_noise": {"depth_noise": {}},
    "sitl_lag": {"latency": 0.1, "drop": 0.1},
}
METRICS = {"td": "travel_distance", "np": "net_progress"}
COLUMNS = ("map", "method", "trial", "travel_distance", "flight_time", "end", "net_progress", "bars_crossed",
           "policy_sha256")  # what both runners report: one header for every condition's rows


def fly(agent: Path, map_name: str, condition: str, trials: int, cap: float) -> list[dict]:
    """One agent's trials on one map under one condition, as trials.csv rows."""
    method = f"{agent.stem}_{condition}"
    if CONDITIONS[condition] is None:
        from vertinav.eval.reflight import refly
        from vertinav.policy import file_sha256

        sha = file_sha256(agent)
        rows = refly(agent, method, map_name, trials, cap)
        rows = [{**r, "map": map_name, "method": method, "trial": i, "policy_sha256": sha} for i, r in enumerate(rows)]
    else:
        from vertinav.deploy.sitl import CameraConfig, fly_sitl_trials, load_envelope

        rows = fly_sitl_trials(agent, map_name, trials, cap, camera=CameraConfig(**CONDITIONS[condition]),
                               envelope=load_envelope(ENVELOPE), method=method, takeoff_settle=0.0)
    return [{c: r[c] for c in COLUMNS} for r in rows]


def table(rows: list[dict], agents: list[str], maps: list[str], samples: int = 10000) -> dict:
    """Per map and condition: the agents' means and each condition's ratio to ``protocol`` (paired bootstrap)."""
    from vertinav.eval.seed_table import bootstrap_ratio_ci

    out: dict = {}
    for m in maps:
        entry: dict = {}
        for cond in CONDITIONS:
            per = [[r for r in rows if r["map"] == m and r["method"] == f"{a}_{cond}"] for a in agents]
            e = {"agents": agents, "trials": [len(p) for p in per]}
            for key, col in METRICS.items():
                e[f"agent_{key}_means"] = [float(np.mean([abs(float(r[col])) if key == "np" else float(r[col])
                                                          for r in p])) for p in per]
                e[f"{key}_mean"] = float(np.mean(e[f"agent_{key}_means"]))
            e["collisions"] = sum(r["end"] == "collision" for p in per for r in p)
            entry[cond] = e
        for cond in CONDITIONS:
            if cond == "protocol":
                continue
            for key in METRICS:
                a = np.array(entry[cond][f"agent_{key}_means"])
                b = np.array(entry["protocol"][f"agent_{key}_means"])
                lo, hi = bootstrap_ratio_ci(a, b, samples)
                entry[cond][f"{key}_ratio"] = {"value": float(a.mean() / b.mean()) if b.mean() > 0 else float("inf"),
                                               "ci95": [lo, hi]}
        out[m] = entry
    return out


def render(t: dict) -> str:
    lines = ["| map | condition | TD (m) | net progress (m) | collisions | TD / protocol [95 %] "
             "| net progress / protocol [95 %] |", "|---|---|---|---|---|---|---|"]
    for m, entry in t.items():
        for cond, e in entry.items():
            n = sum(e["trials"])
            ratio = ["-", "-"] if cond == "protocol" else [
                f"{e[k]['value']:.2f} [{e[k]['ci95'][0]:.2f}, {e[k]['ci95'][1]:.2f}]" for k in ("td_ratio", "np_ratio")]
            lines.append(f"| {m} | {cond} | {e['td_mean']:.1f} | {e['np_mean']:.1f} | {e['collisions']}/{n} | "
                         f"{ratio[0]} | {ratio[1]} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--agents", required=True, help="comma-separated policy files")
    ap.add_argument("--maps", default="map_a,map_b,map_c")
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--cap", type=float, default=200.0, help="s of simulated flight per trial")
    ap.add_argument("--out", required=True, help="the folder of trials.csv")
    ap.add_argument("--table-dir", default=None, help="the folder of the table's .json and .md (default: --out)")
    ap.add_argument("--name", default="sim_to_real", help="the table's file name: NAME.json, NAME.md")
    a = ap.parse_args(argv)
    import torch

    from vertinav.eval.seed_table import read_trials, write_trials

    torch.set_num_threads(1)
    os.environ.setdefault("MUJOCO_GL", "egl")
    agents = [Path(p) for p in a.agents.split(",") if p]
    for p in agents:
        if not p.is_file():
            raise SystemExit(f"--agents: {p} is not a file")
    maps = [m for m in a.maps.split(",") if m]
    if a.trials < 2 or a.cap <= 0:
        raise SystemExit("--trials must be >= 2 and --cap > 0")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "trials.csv"
    rows = read_trials([path]) if path.is_file() else []
    for agent in agents:
        for m in maps:
            for cond in CONDITIONS:
                method = f"{agent.stem}_{cond}"
                if sum(r["map"] == m and r["method"] == method for r in rows) == a.trials:
                    continue
                new = fly(agent, m, cond, a.trials, a.cap)
                write_trials(path, new, append=path.is_file())
                rows += read_trials([path])[-len(new):]
                print(f"{m} {method}: TD {np.mean([r['travel_distance'] for r in new]):.1f} m, "
                      f"{sum(r['end'] == 'collision' for r in new)}/{len(new)} collisions", flush=True)
    t = table(rows, [p.stem for p in agents], maps)
    t["protocol"] = {"agents": [str(p) for p in agents], "maps": maps, "trials": a.trials, "cap_s": a.cap,
                     "conditions": CONDITIONS, "envelope": str(ENVELOPE.relative_to(ROOT)),
                     "bootstrap": {"samples": 10000, "paired": "by agent"}}
    tables = Path(a.table_dir or out)
    tables.mkdir(parents=True, exist_ok=True)
    (tables / f"{a.name}.json").write_text(json.dumps(t, indent=1))
    command = "python studies/sim_to_real.py " + " ".join(argv if argv is not None else sys.argv[1:])
    md = (f"# Sim-to-real: the evaluation protocol against software in the loop\n\n{len(agents)} agents, "
          f"{a.trials} trials a map, {a.cap:g} s cap (studies/sim_to_real.py's docstring; docs/deploy.md §8). "
          f"Command: `{command}`.\n\n" + render({m: e for m, e in t.items() if m != "protocol"}))
    (tables / f"{a.name}.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
