"""Env throughput: steps/s of physics + depth + Lidars, and the ray/physics floor.

    python benchmarks/env_throughput.py [--steps 2000]
    python benchmarks/env_throughput.py --profile [--steps 1200]   # where 8 batched drones' steps go (cProfile)

Prints, for the default camera resolution and for 128x160: the simulator core
(`NavSimulator.step`), the TorchRL env (`DroneNavEnv.step`), and 2 workers
(`ParallelEnv`, aggregate steps/s); the core with the in-flight air disturbance on; the flight-only
simulator that evaluation flies (no Lidar read, no reward), against the full one; and the floor, i.e. the same rays through raw
`mj_multiRay` plus the same number of raw `mj_step` calls. Last line:
``steps_per_s=<default-res single-process TorchRL env> floor_ratio=<env time / floor time>``.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
import torch
from torchrl.envs import ParallelEnv

from vertinav.envs import DroneNavEnv, MapError, NavSimulator, load_map
from vertinav.envs.sensors import heading_rotation


def sim_rate(cfg, steps, seed=0):
    sim = NavSimulator(cfg)
    sim.seed(seed)
    sim.reset()
    rng = np.random.default_rng(seed)
    actions = rng.integers(sim.num_actions, size=steps)
    t0 = time.perf_counter()
    for a in actions:
        if sim.step(int(a))["terminated"] or sim._needs_reset:
            sim.reset()
    return steps / (time.perf_counter() - t0), sim


def env_rate(cfg, steps):
    env = DroneNavEnv(cfg)
    env.set_seed(0)
    torch.manual_seed(0)
    env.rollout(20, break_when_any_done=False)
    t0 = time.perf_counter()
    env.rollout(steps, break_when_any_done=False)
    return steps / (time.perf_counter() - t0)


def batched_rate(cfg, steps, num_envs=8):
    """Drone-steps/s of one DroneNavEnv flying ``num_envs`` drones in one process."""
    env = DroneNavEnv(cfg, num_envs=num_envs)
    env.set_seed(0)
    torch.manual_seed(0)
    env.rollout(5, break_when_any_done=False)
    n = max(1, steps // num_envs)
    t0 = time.perf_counter()
    env.rollout(n, break_when_any_done=False)
    return n * num_envs / (time.perf_counter() - t0)


def parallel_rate(cfg, steps, workers=2):
    env = ParallelEnv(workers, lambda: DroneNavEnv(cfg))
    env.set_seed(0)
    env.rollout(20, break_when_any_done=False)
    t0 = time.perf_counter()
    env.rollout(steps // workers, break_when_any_done=False)
    rate = (steps // workers) * workers / (time.perf_counter() - t0)
    env.close()
    return rate


def floor_rate(sim: NavSimulator, steps):
    """Raw mj_multiRay (camera + Lidar rays) + raw mj_step, same counts per step."""
    m, d = sim.model, sim.data
    sim.reset()
    cam, lid = sim.camera, sim.lidars
    vec_c, vec_l = np.empty(cam.nray * 3), np.empty(lid.nray * 3)
    gid_c, dist_c = np.empty(cam.nray, np.int32), np.empty(cam.nray)
    gid_l, dist_l = np.empty(lid.nray, np.int32), np.empty(lid.nray)
    rot = heading_rotation(0.3)
    np.matmul(cam.dirs_local, rot.T, out=vec_c.reshape(-1, 3))
    np.matmul(lid.dirs_local, rot.T, out=vec_l.reshape(-1, 3))
    origin = d.qpos[:3].copy()
    d.ctrl[:] = sim.drone_params.mass * 9.81 / 4
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d, sim.physics_per_step)
        mujoco.mj_multiRay(m, d, origin, vec_c, cam.geomgroup, 1, sim.drone_body, gid_c, dist_c, None, cam.nray,
                           cam.max_range)
        mujoco.mj_multiRay(m, d, origin, vec_l, lid.geomgroup_vertical, 1, sim.drone_body, gid_l, dist_l, None,
                           lid.nray, float(lid.range.max()))
    return steps / (time.perf_counter() - t0)


def profile(cfg, steps, num_envs=8, rows=12):
    """cProfile of ``steps`` drone-steps of one DroneNavEnv with ``num_envs`` batched drones: the
    functions with the most time of their own, as shares of the whole."""
    import cProfile
    import pstats

    env = DroneNavEnv(cfg, num_envs=num_envs)
    env.set_seed(0)
    torch.manual_seed(0)
    env.rollout(5, break_when_any_done=False)
    prof = cProfile.Profile()
    prof.enable()
    env.rollout(max(1, steps // num_envs), break_when_any_done=False)
    prof.disable()
    stats = pstats.Stats(prof).stats
    total = sum(v[2] for v in stats.values())
    print(f"{num_envs} batched drones, {max(1, steps // num_envs)} steps: {total:.2f} s of own time")
    for (path, line, name), (_, calls, own, cum, _) in sorted(stats.items(), key=lambda kv: -kv[1][2])[:rows]:
        where = name if path == "~" else f"{path.split('site-packages/')[-1].split('vertinav/')[-1]}:{line} {name}"
        print(f"  {100 * own / total:5.1f} %  {calls:7d} calls  {where}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--map", default="train")
    ap.add_argument("--profile", action="store_true", help="where the batched env's time goes, then exit")
    args = ap.parse_args()
    if args.steps < 1:
        ap.error(f"--steps must be >= 1, got {args.steps}")
    try:
        load_map(args.map)  # a bad map: one line before anything runs
    except MapError as err:
        ap.error(f"--map: {err}")
    torch.set_num_threads(1)
    if args.profile:
        return profile({"map": args.map}, args.steps)
    results = {}
    for label, cam in (("default", {}), ("128x160", {"height": 128, "width": 160})):
        cfg = {"map": args.map, "camera": cam}
        steps = args.steps if label == "default" else max(200, args.steps // 8)
        core, sim = sim_rate(cfg, steps)
        env = env_rate(cfg, steps)
        batched = batched_rate(cfg, steps)
        par = parallel_rate(cfg, steps)
        floor = floor_rate(sim, steps)
        res = f"{sim.camera.height}x{sim.camera.width}"
        print(f"[{label} {res}] one process: simulator core {core:7.0f} steps/s | TorchRL env, 1 drone "
              f"{env:7.0f} | TorchRL env, 8 drones batched {batched:7.0f} drone-steps/s")
        print(f"    2 workers: ParallelEnv x2 {par:7.0f} steps/s ({par / env:.2f}x one drone) | "
              f"floor (raw mj_multiRay + mj_step) {floor:7.0f} steps/s")
        print(f"    env time / floor time: simulator core {floor / core:.2f}, TorchRL 1 drone {floor / env:.2f}, "
              f"TorchRL 8 drones {floor / batched:.2f}")
        results[label] = (batched, floor / batched)
        if label == "default":  # what the in-flight disturbance (20 OU draws per step) costs the core
            pushed, _ = sim_rate({**cfg, "disturbance": {"force_std": 0.05, "time_constant": 1.0}}, steps)
            print(f"    with the air disturbance: simulator core {pushed:7.0f} steps/s ({pushed / core:.2f}x without)")
            # what evaluation flies (vertinav.eval.protocol): no Lidar read, no reward; the same flights
            # 12 batched drones as a map's 12 trials, the two alternating over 3 rounds (medians)
            ev = {**cfg, "terminate_on_lidar": False}
            full_b, flight_b = [], []
            for _ in range(3):
                full_b.append(batched_rate(ev, steps, num_envs=12))
                flight_b.append(batched_rate({**ev, "flight_only": True}, steps, num_envs=12))
            full_b, flight_b = float(np.median(full_b)), float(np.median(flight_b))
            print(f"    flight only (evaluation), 12 drones batched: {flight_b:7.0f} drone-steps/s against "
                  f"{full_b:7.0f} with Lidars and reward ({flight_b / full_b:.2f}x)")
    rate, ratio = results["default"]
    # the single-process figure: one DroneNavEnv process, its natively batched drones (drone-steps/s)
    print(f"steps_per_s={rate:.0f} floor_ratio={ratio:.2f}")


if __name__ == "__main__":
    main()
