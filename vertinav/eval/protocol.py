"""The Table I protocol's flying part: batched trials, the random policy, one (map, method) job.

Kept in the library (not in ``recipes/evaluate.py``) so evaluation jobs can run
in spawned worker processes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import tqdm
from torchrl.envs.utils import ExplorationType, set_exploration_type

from vertinav.envs import make_env
from vertinav.envs.config import DEFAULT_ENV_CONFIG
from vertinav.envs.maps import load_map
from vertinav.eval.progress import circuit_progress
from vertinav.modules import make_qvalue_actor
from vertinav.policy import file_sha256, load_q_network


def trial_env(map_name, trials, cap_s, start_noise, image_cfg, frames, depth_noise=None, disturbance=None,
              camera=None, flight_only: bool = False):
    """A batched env with one drone per trial; the network-facing pipeline of training.

    ``disturbance``: the simulator's in-flight air disturbance (None: a deterministic flight).
    ``camera``: the depth camera the agent was trained with (``load_q_network``'s
    ``info["camera"]``); None keeps the simulator's default.
    ``flight_only``: read no Lidar and compute no reward (the simulator's ``flight_only``): the same
    flights, faster; the trial recorder, which writes the Lidars and zones, needs it False.
    """
    step_time = 1.0 / DEFAULT_ENV_CONFIG["control_hz"]
    sim = {"map": map_name, "max_steps": int(round(cap_s / step_time)), "terminate_on_lidar": False,
           "start_noise": start_noise, "disturbance": disturbance, "flight_only": bool(flight_only)}
    if camera is not None:
        sim["camera"] = dict(camera)
    env = make_env({"env": sim, "num_envs": trials, "frames": frames, "image": image_cfg,
                    "depth_noise": depth_noise})
    assign_trial_starts(env, map_name, trials)
    return env


def assign_trial_starts(env, map_name, trials: int):
    """Trial (drone) i starts from the map's start pose ``i mod n``, as in Table I."""
    n_starts = len(load_map(map_name).starts)
    env.base_env.assign_starts([i % n_starts for i in range(trials)])


class RandomPolicy:
    def __init__(self, n_actions, seed):
        self.n, self.gen = n_actions, torch.Generator().manual_seed(seed)

    def __call__(self, td):
        idx = torch.randint(self.n, td.batch_size, generator=self.gen)
        td["action"] = torch.nn.functional.one_hot(idx, self.n).bool()
        return td


@torch.no_grad()
def fly_trials(env, policy, trials, seed, desc, recorder=None, progress: bool = True
               ) -> tuple[list[dict], list[np.ndarray]]:
    """Fly every trial once, in lockstep; returns per-trial results and xyz trajectories.

    ``progress``: a step bar for this job (off in worker processes, whose bars would share a line).
    """
    env.set_seed(seed)
    td = env.reset()
    n_act = env.action_spec.shape[-1]
    active = np.ones(trials, bool)
    counts = np.zeros((trials, n_act), np.int64)
    results: list[dict | None] = [None] * trials
    paths = [[td["pose"][i, :3].numpy().copy()] for i in range(trials)]
    names = env.base_env.action_names
    bar = tqdm.tqdm(desc=desc, unit="step", leave=False, dynamic_ncols=True, disable=None if progress else True,
                    mininterval=1.0)
    while active.any():
        td = policy(td)
        a = td["action"].float().argmax(-1).numpy()
        counts[active, a[active]] += 1
        # TorchRL's step, step_mdp and reset of the drones whose trial ended; those no longer count
        td, nxt_root = env.step_and_maybe_reset(td)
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
        td = nxt_root
    bar.close()
    return results, [np.array(p) for p in paths]


def _action_groups(names, counts):
    groups = {"forward": 0, "turn": 0, "climb": 0, "descend": 0}
    for name, c in zip(names, counts):
        key = ("forward" if name.startswith("forward") else "turn" if name.startswith("yaw") else
               "climb" if name.startswith("climb") else "descend")
        groups[key] += int(c)
    return groups


def with_eval_epsilon(actor, action_spec, epsilon: float):
    """The agent's evaluation policy: greedy (``epsilon = 0``, the default) or epsilon-greedy.

    A greedy DQN policy can loop for ever in a state where two actions tie (our
    agents yaw left-right-left in front of a wall, ``recipes/diagnose.py``), and
    our simulator never perturbs it out. DQN's own evaluation (Mnih et al. 2015)
    acts epsilon-greedy with 0.05, "to minimize the possibility of overfitting".
    TorchRL's ``EGreedyModule`` with a constant epsilon; its draws come from
    torch's global generator, which ``evaluate_job`` seeds.
    """
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must lie in [0, 1], got {epsilon}")
    if epsilon == 0.0:
        return actor
    from tensordict.nn import TensorDictSequential
    from torchrl.modules import EGreedyModule

    explore = EGreedyModule(action_spec, eps_init=epsilon, eps_end=epsilon, annealing_num_steps=1)
    policy = TensorDictSequential(actor, explore)

    def act(td):
        with set_exploration_type(ExplorationType.RANDOM):
            return policy(td)

    return act


def evaluate_job(job):
    """Fly one method's trials on one map (runs in a worker process when jobs > 1)."""
    map_name, method, trials, cfg, image, frames, *rest = job
    camera = rest[0] if rest else None
    torch.set_num_threads(1 if int(cfg["jobs"]) > 1 else int(cfg["threads"]))
    recording = cfg["methods"][method] is not None and int((cfg.get("record") or {}).get("trials", 0)) > 0
    env = trial_env(map_name, trials, cfg["flight_time_cap"], cfg["start_noise"], image, frames,
                    cfg.get("depth_noise"), cfg.get("disturbance"), camera, flight_only=not recording)
    path = cfg["methods"][method]
    if path is None:
        policy, rec, sha = RandomPolicy(env.action_spec.shape[-1], cfg["seed"]), None, ""
    else:
        sha = file_sha256(path)  # before it is read: the bytes that fly
        policy = make_qvalue_actor(load_q_network(path)[0], env.action_spec)
        policy = with_eval_epsilon(policy, env.action_spec, float(cfg.get("epsilon") or 0.0))
        rec = _recorder_factory(cfg)(map_name, method)
    torch.manual_seed(int(cfg["seed"]))  # the epsilon draws: the same for every method and run
    results, paths = fly_trials(env, policy, trials, cfg["seed"], f"{map_name} {method}", rec,
                                progress=int(cfg["jobs"]) == 1)
    add_circuit_progress(map_name, results, paths)
    for r in results:
        r["policy_sha256"] = sha  # provenance: the policy file that flew the trial ("" for the random policy)
    if rec is not None:
        rec.close()
    env.close()
    td = np.mean([r["travel_distance"] for r in results])
    tt = np.mean([r["flight_time"] for r in results])
    n_col = sum(r["end"] == "collision" for r in results)
    line = f"{map_name:16s} {method:9s} TD {td:7.1f} m   T {tt:7.1f} s   collisions {n_col}/{trials}"
    return map_name, method, results, paths, line


def add_circuit_progress(map_name, results, paths):
    """Add each trial's net progress along the circuit and its bar crossings (``vertinav.eval.progress``).

    TD counts the way back too: a drone shuttling between two bars travels far
    and gets nowhere. These two columns tell the cases apart.
    """
    spec = load_map(map_name)
    bars = [spec.corridor.project(o.xy)[0] for o in spec.obstacles if o.kind == "bar"]
    for r, p in zip(results, paths):
        progress, crossed = circuit_progress(spec.corridor, p[:, :2], bars)
        r["net_progress"], r["bars_crossed"] = float(progress), int(crossed)


def _recorder_factory(cfg):
    """``f(map_name, method)`` -> a :class:`~vertinav.eval.trial_recorder.TrialRecorder` of the first
    ``record.trials`` trials (vertinav's one flight format: ROS 1 messages in MCAP), or None."""
    n = int((cfg.get("record") or {}).get("trials", 0))
    if n <= 0:
        return lambda map_name, method: None
    from vertinav.envs.simulator import parse_actions
    from vertinav.envs.config import DEFAULT_ACTIONS
    from vertinav.eval.trial_recorder import TrialRecorder

    rec_dir = Path(cfg["record"]["dir"])
    return lambda map_name, method: TrialRecorder(
        rec_dir / f"{method}_{map_name.replace(':', '_')}", n, map_name, parse_actions(DEFAULT_ACTIONS),
        metadata={"method": method, "checkpoint": str(cfg["methods"][method]), "seed": int(cfg["seed"])})
