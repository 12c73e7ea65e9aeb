"""The Table I protocol's flying part: batched trials, the random policy, one (map, method) job.

Kept in the library (not in ``recipes/evaluate.py``) so evaluation jobs can run
in spawned worker processes.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch
import tqdm
from torchrl.envs.utils import ExplorationType, set_exploration_type

from vertinav.envs import make_env
from vertinav.envs.config import DEFAULT_ENV_CONFIG, env_config
from vertinav.envs.maps import load_map
from vertinav.eval.progress import circuit_progress
from vertinav.modules import make_qvalue_actor
from vertinav.policy import CheckpointError, file_sha256, load_q_network

# The simulator keys of a policy's env config (``env.sim``) that shape what it sees and does in flight: its
# decision rate and physics step, its dynamics, its action list and its depth camera. A trial flies the
# policy's values; every other simulator key (map, start poses and noise, episode cap, Lidars, reward,
# disturbance) is the evaluation protocol's.
FLIGHT_SIM_KEYS = ("control_hz", "physics_dt", "controller_decimation", "dynamics", "actions", "camera")


def policy_flight(info: Mapping) -> dict:
    """What a policy file's config says about the env it flies in (``info`` as ``load_q_network`` returns it).

    ``{"sim": {control_hz, physics_dt, controller_decimation, dynamics, actions, camera}, "frames": N,
    "image": {mode, min_depth, max_depth, size}}``: the simulator settings of :data:`FLIGHT_SIM_KEYS`
    (the defaults merged under the stored ``env.sim``), the frame stack and the depth-to-image pipeline
    (the depth range included). :func:`trial_env` takes them as ``sim``, ``frames`` and ``image_cfg``.
    """
    sim = env_config(copy.deepcopy(((info.get("config") or {}).get("env") or {}).get("sim") or {}))
    return {"sim": {k: copy.deepcopy(sim[k]) for k in FLIGHT_SIM_KEYS}, "frames": int(info["frames"]),
            "image": dict(info["image"])}


def _config_key(key: str) -> str:
    """The policy config key of a :func:`policy_flight` entry (``control_hz`` -> ``env.sim.control_hz``)."""
    return f"env.sim.{key}" if key in FLIGHT_SIM_KEYS else f"env.{key}"


def _image_key(image: Mapping | None, camera: Mapping | None) -> tuple | None:
    """An image pipeline as a comparable tuple: its size is the camera's when it names none."""
    if image is None:
        return None
    size = image.get("size")
    if size is None and camera is not None:
        size = (camera["height"], camera["width"])
    return (image.get("mode", "scale"), float(image["min_depth"]), float(image["max_depth"]),
            None if size is None else tuple(int(v) for v in size))


def flight_differences(a: Mapping, b: Mapping) -> list[str]:
    """The policy config keys on which two :func:`policy_flight` settings differ, e.g. ``env.sim.control_hz``.

    Missing parts (``None``) compare equal to anything; an image compares by its effective size.
    """
    out = []
    sim_a, sim_b = a.get("sim") or {}, b.get("sim") or {}
    for key in FLIGHT_SIM_KEYS:
        if key in sim_a and key in sim_b and sim_a[key] is not None and sim_b[key] is not None:
            va, vb = sim_a[key], sim_b[key]
            if key == "actions":
                from vertinav.envs.simulator import parse_actions

                va, vb = parse_actions(va), parse_actions(vb)
            elif key == "camera":
                va, vb = ({k: float(v) for k, v in dict(DEFAULT_ENV_CONFIG["camera"], **c).items()}
                          for c in (va, vb))
            elif key != "dynamics":
                va, vb = float(va), float(vb)
            if va != vb:
                out.append(_config_key(key))
    if a.get("frames") is not None and b.get("frames") is not None and int(a["frames"]) != int(b["frames"]):
        out.append("env.frames")
    ia = _image_key(a.get("image"), sim_a.get("camera") or sim_b.get("camera") or DEFAULT_ENV_CONFIG["camera"])
    ib = _image_key(b.get("image"), sim_b.get("camera") or sim_a.get("camera") or DEFAULT_ENV_CONFIG["camera"])
    if ia is not None and ib is not None and ia != ib:
        out.append("env.image")
    return out


def trial_env(map_name, trials, cap_s, start_noise, image_cfg, frames, depth_noise=None, disturbance=None,
              camera=None, flight_only: bool = False, sim: Mapping | None = None):
    """A batched env with one drone per trial; the network-facing pipeline of training.

    ``image_cfg``, ``frames``: the policy's depth-to-image pipeline and frame stack.
    ``sim``: the policy's simulator settings (``policy_flight(info)["sim"]``: control rate, physics step,
    dynamics, actions, camera; any subset of :data:`FLIGHT_SIM_KEYS`); None keeps the simulator's
    defaults. The trial's step cap is ``cap_s`` at the policy's control rate.
    ``disturbance``: the simulator's in-flight air disturbance (None: a deterministic flight).
    ``camera``: the depth camera the agent was trained with (``load_q_network``'s
    ``info["camera"]``); None keeps ``sim``'s, else the simulator's default. Given with ``sim``, the two
    must agree.
    ``flight_only``: read no Lidar and compute no reward (the simulator's ``flight_only``): the same
    flights, faster; the trial recorder, which writes the Lidars and zones, needs it False.
    """
    flight = {k: copy.deepcopy(v) for k, v in (sim or {}).items()}
    unknown = sorted(set(flight) - set(FLIGHT_SIM_KEYS))
    if unknown:
        raise ValueError(f"trial_env: sim takes the policy's flight settings {list(FLIGHT_SIM_KEYS)}, "
                         f"got {unknown} (the protocol sets the others)")
    if camera is not None:
        if flight.get("camera") is not None and \
                flight_differences({"sim": {"camera": flight["camera"]}}, {"sim": {"camera": camera}}):
            raise ValueError(f"trial_env: camera {dict(camera)} and sim's camera {dict(flight['camera'])} differ")
        flight["camera"] = dict(camera)
    flight = {k: v for k, v in flight.items() if v is not None}
    step_time = 1.0 / float(flight.get("control_hz", DEFAULT_ENV_CONFIG["control_hz"]))
    env_cfg = {**flight, "map": map_name, "max_steps": int(round(cap_s / step_time)), "terminate_on_lidar": False,
               "start_noise": start_noise, "disturbance": disturbance, "flight_only": bool(flight_only)}
    env = make_env({"sim": env_cfg, "num_envs": trials, "frames": frames, "image": image_cfg,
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


def job_flight(job, info: Mapping | None = None) -> dict:
    """The flight settings a job flies (:func:`policy_flight`'s shape).

    An agent flies what its policy file's config says (``info``: the file's, as ``load_q_network`` returns
    it; None reads it); the settings the job passes (``image``, ``frames``, ``camera``, ``sim``) must agree
    with the file, or :class:`~vertinav.policy.CheckpointError` names the config key. The random policy
    flies the settings the job passes (those of the agents beside it).
    """
    map_name, method, trials, cfg, image, frames, *rest = job
    camera = rest[0] if rest else None
    sim = dict(rest[1]) if len(rest) > 1 and rest[1] is not None else {}
    if camera is not None:
        sim["camera"] = dict(camera)
    passed = {"sim": sim, "frames": frames, "image": image}
    path = cfg["methods"][method]
    if path is None:
        return passed
    flight = policy_flight(info if info is not None else load_q_network(path)[1])
    differ = flight_differences(flight, passed)
    if differ:
        raise CheckpointError(f"checkpoint {path} (method {method}) was trained with other "
                              f"{', '.join(differ)} than the evaluation job flies; a policy flies the env its "
                              "config describes")
    return flight


def ignore_interrupts():
    """A worker process's start (a pool's ``initializer``): SIGINT, which a terminal's Ctrl-C sends to the
    whole process group, is left to the parent, which ends the workers itself. The worker's progress bars
    share a thread lock, not tqdm's default process lock: a worker ended by the parent then leaves no
    semaphore behind for the resource tracker to warn of."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    tqdm.tqdm.set_lock(threading.RLock())


def evaluate_job(job):
    """Fly one method's trials on one map (runs in a worker process when jobs > 1).

    ``job``: ``(map_name, method, trials, cfg, image, frames[, camera[, sim]])``; see :func:`job_flight`.
    """
    map_name, method, trials, cfg, *_ = job
    torch.set_num_threads(1 if int(cfg["jobs"]) > 1 else int(cfg["threads"]))
    path = cfg["methods"][method]
    recording = path is not None and int((cfg.get("record") or {}).get("trials", 0)) > 0
    net = info = None
    sha = ""  # provenance: "" for the random policy
    if path is not None:
        sha = file_sha256(path)  # before it is read: the bytes that fly
        net, info = load_q_network(path)
    flight = job_flight(job, info)
    env = trial_env(map_name, trials, cfg["flight_time_cap"], cfg["start_noise"], flight["image"],
                    flight["frames"], cfg.get("depth_noise"), cfg.get("disturbance"), flight_only=not recording,
                    sim=flight["sim"])
    if path is None:
        policy, rec = RandomPolicy(env.action_spec.shape[-1], cfg["seed"]), None
    else:
        policy = make_qvalue_actor(net, env.action_spec)
        policy = with_eval_epsilon(policy, env.action_spec, float(cfg.get("epsilon") or 0.0))
        rec = _recorder_factory(cfg)(map_name, method, env, flight)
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
    """``f(map_name, method, env, flight)`` -> a :class:`~vertinav.eval.trial_recorder.TrialRecorder` of the
    first ``record.trials`` trials (vertinav's one flight format: ROS 1 messages in MCAP), or None.

    The recording names the env the trials flew: the env's actions (``action_names``), its control rate,
    camera, frame stack and image pipeline (``control_hz``, ``camera``, ``frames``, ``image``).
    """
    n = int((cfg.get("record") or {}).get("trials", 0))
    if n <= 0:
        return lambda map_name, method, env, flight: None
    from vertinav.eval.trial_recorder import TrialRecorder

    rec_dir = Path(cfg["record"]["dir"])

    def make(map_name, method, env, flight):
        sim = env.base_env.sim
        return TrialRecorder(
            rec_dir / f"{method}_{map_name.replace(':', '_')}", n, map_name, list(sim.actions),
            metadata={"method": method, "checkpoint": str(cfg["methods"][method]), "seed": int(cfg["seed"]),
                      "control_hz": float(sim.cfg["control_hz"]), "camera": dict(sim.cfg["camera"]),
                      "frames": int(flight["frames"]), "image": dict(flight["image"])})
    return make
