"""Reproduce Table I (paper §V-B): TD and T of random / baseline / proposed on maps A, B, C.

    python recipes/evaluate.py [--trials N] [--maps map_a,map_b] [--config F] [key=value ...]

Every method flies the same trials: trial i starts from the map's start pose
``i mod n`` with a seeded perturbation (``start_noise``). Policies see the
6-frame depth stack only; the Lidars feed no policy. A trial ends at the first
real contact or at the flight-time cap. The 35 trials of one map fly side by
side in one batched ``DroneNavEnv`` so the network runs once per step for all.
Outputs (``out_dir``): table1.md, table1.json, trials.csv, pictures.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch
import tqdm
import yaml
from scipy import stats
from torchrl.envs.utils import step_mdp

from vertinav.envs import make_env
from vertinav.envs.maps import load_map
from vertinav.modules import make_qvalue_actor
from vertinav.training.checkpoint import load_q_network

PAPER_TABLE1 = {  # TD (m), T (s)
    "map_a": {"random": (5.71, 68.22), "baseline": (102.02, 397.48), "proposed": (178.21, 426.3)},
    "map_b": {"random": (10.87, 136.6), "baseline": (139.87, 670.91), "proposed": (383.38, 992.19)},
    "map_c": {"random": (6.45, 88.19), "baseline": (105.72, 450.46), "proposed": (183.34, 576.33)},
}
MAP_KEYS = {"map_a": "A", "map_b": "B", "map_c": "C"}
CONFIG = Path(__file__).resolve().parent / "config" / "evaluate.yaml"
KNOWN_KEYS = {"seed", "trials", "maps", "flight_time_cap", "start_noise", "methods", "generalisation", "out_dir",
              "record", "threads", "depth_noise"}


def load_config(path, overrides) -> dict:
    cfg = yaml.safe_load(Path(path).read_text())
    for item in overrides:
        if "=" not in item:
            raise SystemExit(f"override {item!r} is not key=value")
        key, value = item.split("=", 1)
        node, parts = cfg, key.split(".")
        for p in parts[:-1]:
            if p not in node or not isinstance(node[p], dict):
                raise SystemExit(f"unknown config key {key!r}")
            node = node[p]
        if parts[-1] not in node and not (len(parts) > 1 and parts[0] == "methods"):
            raise SystemExit(f"unknown config key {key!r}; known: {sorted(node)}")
        node[parts[-1]] = yaml.safe_load(value)
    unknown = set(cfg) - KNOWN_KEYS
    if unknown:
        raise SystemExit(f"unknown config key(s) {sorted(unknown)}; known: {sorted(KNOWN_KEYS)}")
    return cfg


def trial_env(map_name, trials, cap_s, start_noise, image_cfg, frames, depth_noise=None):
    """A batched env with one drone per trial; the network-facing pipeline of training."""
    step_time = 0.2
    sim = {"map": map_name, "max_steps": int(round(cap_s / step_time)), "terminate_on_lidar": False,
           "start_noise": start_noise}
    env = make_env({"env": sim, "num_envs": trials, "frames": frames, "image": image_cfg,
                    "depth_noise": depth_noise})
    n_starts = len(load_map(map_name).starts)
    env.base_env.assign_starts([i % n_starts for i in range(trials)])  # trial i: start pose i mod n
    return env


class RandomPolicy:
    def __init__(self, n_actions, seed):
        self.n, self.gen = n_actions, torch.Generator().manual_seed(seed)

    def __call__(self, td):
        idx = torch.randint(self.n, td.batch_size, generator=self.gen)
        td["action"] = torch.nn.functional.one_hot(idx, self.n).bool()
        return td


@torch.no_grad()
def fly_trials(env, policy, trials, seed, desc, recorder=None) -> tuple[list[dict], list[np.ndarray]]:
    """Fly every trial once, in lockstep; returns per-trial results and xy trajectories."""
    env.set_seed(seed)
    td = env.reset()
    n_act = env.action_spec.shape[-1]
    active = np.ones(trials, bool)
    counts = np.zeros((trials, n_act), np.int64)
    results: list[dict | None] = [None] * trials
    paths = [[td["pose"][i, :3].numpy().copy()] for i in range(trials)]
    names = env.base_env.action_names
    bar = tqdm.tqdm(desc=desc, unit="step", leave=False, dynamic_ncols=True, disable=None, mininterval=1.0)
    while active.any():
        td = policy(td)
        a = td["action"].float().argmax(-1).numpy()
        counts[active, a[active]] += 1
        td = env.step(td)
        nxt = td["next"]
        done = nxt["done"].squeeze(-1).numpy()
        pose = nxt["pose"].numpy()
        if recorder is not None:
            recorder(td, active)
        for i in np.flatnonzero(active):
            paths[i].append(pose[i, :3].copy())
            if done[i]:
                active[i] = False
                results[i] = {
                    "travel_distance": float(nxt["travel_distance"][i]), "flight_time": float(nxt["flight_time"][i]),
                    "end": "collision" if bool(nxt["terminated"][i]) else "time cap",
                    **{f"n_{k}": int(v) for k, v in _action_groups(names, counts[i]).items()},
                }
        bar.update(1)
        bar.set_postfix(flying=int(active.sum()))
        # finished drones are reset by step_and_maybe_reset's logic; they no longer count
        td = step_mdp(td)
        if done.any():
            reset = td.empty()
            reset["_reset"] = torch.from_numpy(done).unsqueeze(-1)
            td.update(env.reset(td.clone().update(reset)))
    bar.close()
    return results, [np.array(p) for p in paths]


def _action_groups(names, counts):
    groups = {"forward": 0, "turn": 0, "climb": 0, "descend": 0}
    for name, c in zip(names, counts):
        key = ("forward" if name.startswith("forward") else "turn" if name.startswith("yaw") else
               "climb" if name.startswith("climb") else "descend")
        groups[key] += int(c)
    return groups


def summarise(values) -> dict:
    v = np.asarray(values, float)
    n = len(v)
    sd = float(v.std(ddof=1)) if n > 1 else 0.0
    half = float(stats.t.ppf(0.975, n - 1) * sd / math.sqrt(n)) if n > 1 else 0.0
    return {"mean": float(v.mean()), "std": sd, "ci95": [float(v.mean()) - half, float(v.mean()) + half]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=str(CONFIG))
    ap.add_argument("--trials", type=int, default=None, help="trials per map and method (quick looks)")
    ap.add_argument("--maps", default=None, help="comma-separated maps (default: the config's)")
    ap.add_argument("--no-generalisation", action="store_true")
    args, overrides = ap.parse_known_args(argv)
    cfg = load_config(args.config, overrides)
    if args.trials:
        cfg["trials"] = args.trials
    if args.maps:
        cfg["maps"] = args.maps.split(",")
    torch.set_num_threads(int(cfg["threads"]))
    out = Path(cfg["out_dir"])
    out.mkdir(parents=True, exist_ok=True)
    for m in cfg["maps"]:
        load_map(m)  # unknown map -> MapError listing the known ones, before any flying

    agents = {}
    for method, path in cfg["methods"].items():
        if path is None:
            agents[method] = None
            continue
        net, info = load_q_network(path)
        agents[method] = (net, info, path)
    infos = [a[1] for a in agents.values() if a is not None]
    frames = infos[0]["frames"] if infos else 6
    image = infos[0]["image"] if infos else {"min_depth": 0.1, "max_depth": 6.0, "mode": "scale"}
    for info in infos:
        if info["frames"] != frames or info["image"] != image or (info["height"], info["width"]) != \
                (infos[0]["height"], infos[0]["width"]):
            raise SystemExit("the agents were trained with different observation pipelines; evaluate them separately")

    recorder_factory = _recorder_factory(cfg)
    all_rows, summary, paths_by_map = [], {}, {}
    t_start = time.perf_counter()
    eval_maps = [(m, cfg["trials"]) for m in cfg["maps"]]
    if not args.no_generalisation and cfg.get("generalisation"):
        eval_maps += [(f"procedural:{s}", cfg["generalisation"]["trials"]) for s in cfg["generalisation"]["seeds"]]
    for map_name, trials in eval_maps:
        env = trial_env(map_name, trials, cfg["flight_time_cap"], cfg["start_noise"], image, frames,
                        cfg.get("depth_noise"))
        summary[map_name] = {}
        paths_by_map[map_name] = {}
        for method, agent in agents.items():
            if agent is None:
                policy = RandomPolicy(env.action_spec.shape[-1], cfg["seed"])
            else:
                policy = make_qvalue_actor(agent[0], env.action_spec)
            rec = recorder_factory(map_name, method) if agent is not None else None
            results, paths = fly_trials(env, policy, trials, cfg["seed"], f"{map_name} {method}", rec)
            if rec is not None:
                rec.close()
            for i, r in enumerate(results):
                all_rows.append({"map": map_name, "method": method, "trial": i, **r})
            td = summarise([r["travel_distance"] for r in results])
            tt = summarise([r["flight_time"] for r in results])
            summary[map_name][method] = {"td_mean": td["mean"], "td_std": td["std"], "td_ci95": td["ci95"],
                                         "t_mean": tt["mean"], "t_std": tt["std"], "t_ci95": tt["ci95"],
                                         "trials": trials,
                                         "collisions": sum(r["end"] == "collision" for r in results)}
            paths_by_map[map_name][method] = paths
            print(f"{map_name:16s} {method:9s} TD {td['mean']:7.1f} +- {td['std']:6.1f} m   "
                  f"T {tt['mean']:7.1f} +- {tt['std']:6.1f} s   collisions {summary[map_name][method]['collisions']}/{trials}")
        if "proposed" in agents and "baseline" in agents:
            a = [r["travel_distance"] for r in all_rows if r["map"] == map_name and r["method"] == "proposed"]
            b = [r["travel_distance"] for r in all_rows if r["map"] == map_name and r["method"] == "baseline"]
            if np.std(a) + np.std(b) > 0:
                summary[map_name]["proposed_vs_baseline"] = {
                    "welch_t_p": float(stats.ttest_ind(a, b, equal_var=False).pvalue),
                    "mann_whitney_p": float(stats.mannwhitneyu(a, b, alternative="two-sided").pvalue),
                    "td_ratio": float(np.mean(a) / max(np.mean(b), 1e-9)),
                }
        env.close()
    elapsed = time.perf_counter() - t_start
    write_outputs(out, cfg, summary, all_rows, paths_by_map, elapsed)
    print(f"evaluation took {elapsed:.0f} s; results in {out}/")
    return summary


def _recorder_factory(cfg):
    n = int((cfg.get("record") or {}).get("trials", 0))
    if n <= 0:
        return lambda map_name, method: None
    from vertinav.envs.simulator import parse_actions
    from vertinav.envs.config import DEFAULT_ACTIONS
    from vertinav.eval.trial_recorder import TrialRecorder

    rec_dir = Path(cfg["record"]["dir"])
    return lambda map_name, method: TrialRecorder(rec_dir / f"{method}_{map_name.replace(':', '_')}", n, map_name,
                                                  parse_actions(DEFAULT_ACTIONS))


def write_outputs(out: Path, cfg, summary, rows, paths_by_map, elapsed):
    table = {MAP_KEYS[m]: {k: {kk: vv for kk, vv in v.items() if kk in ("td_mean", "td_std", "t_mean", "t_std",
                                                                         "trials")}
                           for k, v in summary[m].items() if k != "proposed_vs_baseline"}
             for m in summary if m in MAP_KEYS}
    (out / "table1.json").write_text(json.dumps(table, indent=2))
    (out / "summary.json").write_text(json.dumps({"summary": summary, "elapsed_s": elapsed,
                                                  "config": cfg}, indent=2, default=str))
    with open(out / "trials.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = ["| Map | Method | TD (m) ours | T (s) ours | TD (m) paper | T (s) paper | collisions |",
             "|---|---|---|---|---|---|---|"]
    for m in summary:
        for method, s in summary[m].items():
            if method == "proposed_vs_baseline":
                continue
            paper = PAPER_TABLE1.get(m, {}).get(method)
            p_td, p_t = (f"{paper[0]:.2f}", f"{paper[1]:.2f}") if paper else ("-", "-")
            lines.append(f"| {MAP_KEYS.get(m, m)} | {method} | {s['td_mean']:.2f} +- {s['td_std']:.2f} | "
                         f"{s['t_mean']:.1f} +- {s['t_std']:.1f} | {p_td} | {p_t} | {s['collisions']}/{s['trials']} |")
    lines += ["", "| Map | Proposed/Baseline TD ratio (ours) | paper | Welch t-test p | Mann-Whitney p |",
              "|---|---|---|---|---|"]
    for m in summary:
        c = summary[m].get("proposed_vs_baseline")
        if c:
            paper = PAPER_TABLE1.get(m)
            pr = f"{paper['proposed'][0] / paper['baseline'][0]:.2f}" if paper else "-"
            lines.append(f"| {MAP_KEYS.get(m, m)} | {c['td_ratio']:.2f} | {pr} | {c['welch_t_p']:.2g} | "
                         f"{c['mann_whitney_p']:.2g} |")
    (out / "table1.md").write_text("\n".join(lines) + "\n")
    plot_results(out, summary, rows, paths_by_map)


def plot_results(out, summary, rows, paths_by_map):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vertinav.envs.mapviz import plot_map

    colors = {"random": "tab:gray", "baseline": "tab:orange", "proposed": "tab:blue"}
    for m, by_method in paths_by_map.items():
        fig, ax = plt.subplots(figsize=(10, 6.5))
        plot_map(m, ax, show_starts=False, title=f"{m}: flown trajectories (every trial, colour = method)")
        for method, paths in by_method.items():
            for k, p in enumerate(paths):
                ax.plot(p[:, 0], p[:, 1], color=colors.get(method, "k"), lw=0.7, alpha=0.5,
                        label=method if k == 0 else None)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
        fig.tight_layout()
        fig.savefig(out / f"trajectories_{m.replace(':', '_')}.png", dpi=100)
        plt.close(fig)
    maps = list(summary)
    fig, axes = plt.subplots(1, len(maps), figsize=(3.2 * len(maps), 3.6), squeeze=False)
    for ax, m in zip(axes[0], maps):
        methods = [k for k in summary[m] if k != "proposed_vs_baseline"]
        data = [[r["travel_distance"] for r in rows if r["map"] == m and r["method"] == k] for k in methods]
        ax.boxplot(data, tick_labels=methods, showmeans=True)
        ax.set_title(m, fontsize=9)
        ax.set_ylabel("travel distance TD (m)")
        ax.tick_params(axis="x", labelsize=7)
    fig.tight_layout()
    fig.savefig(out / "td_distributions.png", dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(0 if main() is not None else 1)
