"""Checkpoint selection on validation maps: which snapshot of a run to keep.

A DQN's greedy policy swings from one snapshot to the next (studies/journal.md:
seed 1's periodic greedy TD went 44 -> 29 m between 100k and 150k frames), so
the last weights of a run are a noisy pick. The standard remedy is to score
every snapshot on *validation* worlds and keep the best. The validation worlds
here are the training map and procedural maps whose seeds appear neither in
training nor in the test protocol (test maps A/B/C, generalisation seeds
90001-90003), so the selection never sees a test trial.

The score is the paper's own metric, mean travel distance (TD) of greedy
flights under the Table I rules (collision ends a trial, Lidars feed no policy),
with a shorter flight-time cap. Net progress along the circuit and bar
crossings are reported beside it.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import torch

from vertinav.envs.maps import load_map
from vertinav.eval.progress import circuit_progress
from vertinav.eval.protocol import fly_trials, policy_flight, trial_env
from vertinav.eval.splits import check_validation_maps
from vertinav.modules import make_qvalue_actor
from vertinav.policy import CheckpointError, load_q_network

DEFAULT_VALIDATION_MAPS = ("train", "procedural:80001", "procedural:80002")  # the kept selection study's maps
_SNAPSHOT = re.compile(r"frames_(\d+)\.pt$")


def run_snapshots(run_dir: str | Path, min_frames: int = 0) -> list[tuple[int, Path]]:
    """The ``(frames, path)`` snapshots of a recipe run (``checkpoint.snapshots: true``), oldest first."""
    folder = Path(run_dir) / "snapshots"
    found = sorted((int(m.group(1)), p) for p in folder.glob("frames_*.pt") if (m := _SNAPSHOT.search(p.name)))
    if not found:
        raise CheckpointError(f"{folder} holds no frames_*.pt snapshots (train with checkpoint.snapshots=true)")
    return [(f, p) for f, p in found if f >= min_frames]


@torch.no_grad()
def validate_policy(path: str | Path, maps=DEFAULT_VALIDATION_MAPS, trials: int = 10, cap_s: float = 200.0,
                    seed: int = 4321, start_noise=None) -> dict:
    """Greedy flights of one checkpoint on each validation map; per-map and overall figures."""
    check_validation_maps(maps, allow_training=True)
    net, info = load_q_network(path)
    image = dict(info["image"], size=(info["height"], info["width"]))
    noise = start_noise or {"xy": 0.3, "z": 0.15, "yaw_deg": 15.0}
    per_map = {}
    for map_name in maps:
        env = trial_env(map_name, trials, cap_s, noise, image, info["frames"], camera=info["camera"],
                        sim=policy_flight(info)["sim"])
        actor = make_qvalue_actor(net, env.action_spec)
        results, paths = fly_trials(env, actor, trials, seed, f"{Path(path).name} {map_name}")
        env.close()
        spec = load_map(map_name)
        bars = [spec.corridor.project(o.xy)[0] for o in spec.obstacles if o.kind == "bar"]
        progress = [circuit_progress(spec.corridor, p[:, :2], bars) for p in paths]
        per_map[map_name] = {
            "td_mean": float(np.mean([r["travel_distance"] for r in results])),
            "collisions": int(sum(r["end"] == "collision" for r in results)),
            "net_progress_mean": float(np.mean([abs(p[0]) for p in progress])),
            "bars_crossed_mean": float(np.mean([p[1] for p in progress])),
        }
    overall = {k: float(np.mean([m[k] for m in per_map.values()]))
               for k in ("td_mean", "net_progress_mean", "bars_crossed_mean")}
    overall["collisions"] = int(sum(m["collisions"] for m in per_map.values()))
    return {"maps": per_map, **overall}


def select_snapshot(run_dir: str | Path, min_frames: int = 0, **validate_kw) -> dict:
    """Score every snapshot of a run; the best mean TD wins (ties: the later snapshot)."""
    scores = []
    for frames, path in run_snapshots(run_dir, min_frames):
        scores.append({"frames": frames, "path": str(path), **validate_policy(path, **validate_kw)})
    best = max(scores, key=lambda s: (s["td_mean"], s["frames"]))
    return {"best": best["path"], "best_frames": best["frames"], "scores": scores}
