"""The drone navigation simulator: physics, sensors and rewards, framework-free.

``NavSimulator`` is what both front ends wrap: the TorchRL ``DroneNavEnv`` and
the Gymnasium ``DroneNavGymEnv``. It works in numpy and plain floats.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from vertinav.envs.config import ConfigError, check_actions, env_config
from vertinav.envs.disturbance import AirDisturbance
from vertinav.envs.maps import load_map, short
from vertinav.envs.quadrotor import QuadrotorParams, VelocityController
from vertinav.envs.rewards import make_reward
from vertinav.envs.sensors import DepthCamera, LidarConfig, Lidars
from vertinav.envs.world import build_world


_NO_LIDAR = np.full(5, np.nan, dtype=np.float32)  # the obs "lidar" of a flight-only simulator: not read
_NO_LIDAR.setflags(write=False)


@dataclass(frozen=True)
class Action:
    name: str
    vx: float = 0.0  # forward speed, level heading frame (m/s)
    wz: float = 0.0  # yaw rate, counter-clockwise (rad/s)
    vz: float = 0.0  # vertical speed, up (m/s)


def parse_actions(items) -> list[Action]:
    """Actions from the config list (checked by ``config.check_actions``: ``ConfigError`` names the entry)."""
    return [Action(str(item.get("name", f"action{i}")), float(item.get("vx", 0.0)), float(item.get("wz", 0.0)),
                   float(item.get("vz", 0.0))) for i, item in enumerate(check_actions("env.actions", items))]


class NavSimulator:
    """One drone in one map. ``reset()`` then ``step(action_index)``; both return an obs dict."""

    def __init__(self, cfg: dict | None = None):
        self.cfg = cfg = env_config(cfg)
        # every value was checked by env_config (ConfigError); the map by load_map (MapError)
        if not isinstance(cfg["map"], (str, Path, Mapping)):
            raise ConfigError(f"env.map: one simulator flies one map, got the list {short(list(cfg['map']))}; "
                              "a list of maps needs DroneNavEnv(cfg, num_envs=N) (one map per drone)")
        try:  # the reward's own checks (rewards/), before the world is built
            self.reward_fn = make_reward(cfg["reward"], cfg["reward_params"], cfg["reward_readings"])
        except (ValueError, TypeError) as err:
            raise ConfigError(f"env.reward / reward_params / reward_readings: {err}") from None
        self.map = load_map(cfg["map"])
        starts = self.map.starts
        idx = cfg["start_indices"]
        if idx is not None:
            bad = [i for i in idx if not 0 <= i < len(starts)]
            if bad:
                raise ConfigError(f"env.start_indices {short(bad)} out of range: map {self.map.name} has "
                                  f"{len(starts)} starts")
            starts = [starts[i] for i in idx]
        self.starts = starts
        self.drone_params = QuadrotorParams()
        self.disturbance = AirDisturbance.from_config(cfg["disturbance"])
        self.model = build_world(self.map, self.drone_params, timestep=cfg["physics_dt"])
        self.data = mujoco.MjData(self.model)
        self.drone_body = self.model.body("drone").id
        self.controller = VelocityController(self.model, self.drone_params)
        self.actions = parse_actions(cfg["actions"])
        step_time = 1.0 / cfg["control_hz"]
        self.physics_per_step = max(1, round(step_time / cfg["physics_dt"]))
        self.decimation = int(cfg["controller_decimation"])
        self.step_time = self.physics_per_step * cfg["physics_dt"]
        cam = cfg["camera"]
        self.camera = DepthCamera(cam["height"], cam["width"], cam["hfov_deg"], cam["vfov_deg"], cam["max_range"])
        self.lidars = Lidars(LidarConfig(**{k: tuple(v) if isinstance(v, list) else v
                                            for k, v in cfg["lidar"].items()}))
        self.camera_offset = 0.12  # m ahead of the body centre
        self.rng = np.random.default_rng()
        self._needs_reset = True

    @property
    def num_actions(self) -> int:
        return len(self.actions)

    def seed(self, seed: int | None):
        self.rng = np.random.default_rng(seed)
        if self.disturbance is not None:
            self.disturbance.seed(seed)

    # ------------------------------------------------------------------ state
    def pose(self) -> np.ndarray:
        x, y, z, qw, qx, qy, qz = self.data.qpos[:7].tolist()
        yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        return np.array([x, y, z, yaw])

    def velocity(self) -> np.ndarray:
        """Measured (forward, left, up) speed in the heading frame and yaw rate."""
        vx, vy, vz = self.data.qvel[:3].tolist()
        yaw = self.pose()[3]
        c, s = math.cos(yaw), math.sin(yaw)
        # the free joint's angular velocity is in the body frame; its z is the yaw rate when level
        return np.array([c * vx + s * vy, -s * vx + c * vy, vz, self.data.qvel[5]])

    def set_pose(self, x, y, z, yaw):
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:7] = [x, y, z, math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
        # hover thrust so the first control tick starts from equilibrium
        d.ctrl[:] = self.drone_params.mass * 9.81 / 4
        mujoco.mj_forward(self.model, d)
        self.controller.reset()

    # ------------------------------------------------------------- episodes
    def reset(self, start_index: int | None = None) -> dict:
        if start_index is None:
            i = int(self.rng.integers(len(self.starts)))
        elif isinstance(start_index, (bool, np.bool_)) or not isinstance(start_index, (int, np.integer)) \
                or not 0 <= start_index < len(self.starts):
            raise ValueError(f"invalid start_index {start_index!r}: map {self.map.name} has {len(self.starts)} "
                             f"start poses (0..{len(self.starts) - 1})")
        else:
            i = int(start_index)
        x, y, z, yaw = self.starts[i]
        n = self.cfg["start_noise"]
        x += self.rng.uniform(-n["xy"], n["xy"])
        y += self.rng.uniform(-n["xy"], n["xy"])
        z += self.rng.uniform(-n["z"], n["z"])
        yaw += math.radians(self.rng.uniform(-n["yaw_deg"], n["yaw_deg"]))
        self.set_pose(x, y, z, yaw)
        if self.disturbance is not None:
            self.disturbance.reset()
        self.steps, self.n_yaw = 0, 0
        self.travel_distance, self.flight_time = 0.0, 0.0
        self.start_index = i
        self._needs_reset = False
        obs = self._observe()
        obs.update(self._no_reward(obs))
        return obs

    def _zero_reward(self) -> tuple[float, dict, int]:
        """``(reward, terms, zone)`` of a reset and of a flight-only step: no reward, every term 0, no zone."""
        return 0.0, dict.fromkeys(self.reward_fn.TERMS, 0.0), -1

    def _no_reward(self, obs):
        reward, terms, zone = self._zero_reward()
        return {"reward": reward, "terms": terms, "zone": zone,
                "contact": False, "terminated": False, "truncated": False, "action_index": -1}

    def step(self, action_index: int) -> dict:
        if self._needs_reset:
            raise RuntimeError("NavSimulator.step() called before reset() or after the episode ended")
        if isinstance(action_index, (bool, np.bool_)) or not isinstance(action_index, (int, np.integer)) \
                or not 0 <= action_index < len(self.actions):
            raise ValueError(f"invalid action {action_index!r}: expected an integer in [0, {len(self.actions)})")
        act = self.actions[int(action_index)]
        self.n_yaw = self.reward_fn.count_yaws(self.n_yaw, act.vx, act.wz)
        contact = self._advance(act)
        self.steps += 1
        self.flight_time += self.step_time
        obs = self._observe()
        if self.cfg["flight_only"]:  # no Lidar, no reward: the flight alone (evaluation)
            reward, terms, zone = self._zero_reward()
        else:
            if self.cfg["velocity_source"] == "command":
                vx, wz, vz = act.vx, act.wz, act.vz
            else:
                v = obs["velocity"]
                vx, wz, vz = float(v[0]), float(v[3]), float(v[2])
            reward, terms, zone = self.reward_fn(vx, wz, vz, self._lidar, contact, self.n_yaw,
                                                 altitude=float(obs["pose"][2]))
        # flight_only implies terminate_on_lidar false (env_config): the Lidar is never asked for
        terminated = contact or (self.cfg["terminate_on_lidar"] and self.reward_fn.lidar_collision(self._lidar))
        truncated = (not terminated) and self.steps >= self.cfg["max_steps"]
        self._needs_reset = terminated or truncated
        obs.update(reward=float(reward), terms=terms, zone=zone, contact=contact, terminated=bool(terminated),
                   truncated=bool(truncated), action_index=int(action_index))
        return obs

    def _advance(self, act: Action) -> bool:
        """Run the physics for one control period; True on real contact."""
        m, d = self.model, self.data
        ticks = self.physics_per_step // self.decimation
        dt_ctrl = self.decimation * m.opt.timestep
        qpos, qvel = d.qpos, d.qvel
        last = qpos[:2].copy()
        push = None if self.disturbance is None else self.disturbance.forces(ticks, dt_ctrl)
        for k in range(ticks):
            if push is not None:
                d.xfrc_applied[self.drone_body, :3] = push[k]
            if self.cfg["dynamics"] == "quadrotor":
                d.ctrl[:] = self.controller(qpos[:7].tolist(), qvel[:6].tolist(), act.vx, act.wz, act.vz, dt_ctrl)
                mujoco.mj_step(m, d, self.decimation)
            else:
                self._kinematic_tick(act, dt_ctrl)
            now = qpos[:2]  # horizontal path length: climbing or bobbing in place is no travel
            self.travel_distance += math.dist(now.tolist(), last.tolist())
            last[:] = now
            if d.ncon:
                return True
        return False

    def _kinematic_tick(self, act: Action, dt: float):
        x, y, z, yaw = self.pose()
        yaw += act.wz * dt
        x += math.cos(yaw) * act.vx * dt
        y += math.sin(yaw) * act.vx * dt
        z += act.vz * dt
        d = self.data
        d.qpos[:7] = [x, y, z, math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
        d.qvel[:6] = [math.cos(yaw) * act.vx, math.sin(yaw) * act.vx, act.vz, 0, 0, act.wz]
        mujoco.mj_forward(self.model, d)
        d.time += dt

    def render_rgb(self, height: int = 240, width: int = 320, camera: str = "fpv") -> np.ndarray:
        """An RGB picture from the drone's camera (``fpv``) with ``mujoco.Renderer``.

        Needs an OpenGL context: headless, set ``MUJOCO_GL=egl`` before importing mujoco.
        For pictures and videos only; the policy sees the ray-cast depth.
        """
        if getattr(self, "_renderer", None) is None or self._renderer.height != height \
                or self._renderer.width != width:
            self._renderer = mujoco.Renderer(self.model, height, width)
        self._renderer.update_scene(self.data, camera=camera)
        return self._renderer.render().copy()

    def _observe(self) -> dict:
        pose = self.pose()
        origin = self.data.qpos[:3].copy()
        self._lidar = None if self.cfg["flight_only"] else self.lidars.read(self.model, self.data, origin, pose[3],
                                                                            self.drone_body)
        cam_origin = origin + self.camera_offset * np.array([math.cos(pose[3]), math.sin(pose[3]), 0.0])
        depth = self.camera.render(self.model, self.data, cam_origin, pose[3], self.drone_body)
        lidar = _NO_LIDAR if self._lidar is None else self._lidar.as_array()
        return {"depth": depth, "lidar": lidar, "pose": pose.astype(np.float32),
                "velocity": self.velocity().astype(np.float32),
                "travel_distance": self.travel_distance, "flight_time": self.flight_time}
