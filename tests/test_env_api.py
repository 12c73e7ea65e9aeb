"""TorchRL and Gymnasium front ends: specs, seeding, batching, partial resets, transforms."""

from __future__ import annotations

from functools import partial

import gymnasium
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import CatFrames, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

import vertinav.envs  # noqa: F401  (registers vertinav/DroneNav-v0)
from vertinav.envs import DepthNoise, DepthToImage, DroneNavEnv, make_env
from vertinav.envs.gym_env import DroneNavGymEnv
from vertinav.envs.maps import load_map
from vertinav.envs.rewards.readings import CruiseAltitude
from vertinav.envs.simulator import NavSimulator

torch.set_num_threads(1)

H, W = 36, 48  # default camera
SMALL_CAM = {"camera": {"height": 12, "width": 16}}


def _fixed_rollout(env, steps, seed):
    env.set_seed(seed)
    torch.manual_seed(seed)
    return env.rollout(steps, break_when_any_done=False)


# ------------------------------------------------------------------ specs


def test_check_env_specs_base():
    env = DroneNavEnv()
    check_env_specs(env, seed=0)
    assert env.batch_size == torch.Size([])
    assert env.action_spec.shape == (10,)
    assert env.observation_spec["depth"].shape == (H, W)
    assert set(env.observation_spec["reward_terms"].keys()) == {"high_speed", "turning", "up_down", "altitude", "collision"}
    assert len(env.action_names) == 10 and env.action_names[0] == "forward_fast"


def test_check_env_specs_baseline_reward():
    env = DroneNavEnv({"reward": "baseline", "terminate_on_lidar": False, **SMALL_CAM})
    check_env_specs(env, seed=0)
    assert set(env.observation_spec["reward_terms"].keys()) == {"forward", "maneuver", "collision"}


def test_a_flight_only_simulator_flies_the_same_flight_without_lidar_or_reward():
    """``flight_only`` (what evaluation flies): the same poses, distances, times and contacts step by step, on a
    flight that ends at a real contact; the Lidars are NaN and the reward 0. TorchRL's spec check holds."""
    cfg = {"map": "map_c", "terminate_on_lidar": False, "max_steps": 400, "start_noise": {"xy": 0.3, "z": 0.1,
                                                                                          "yaw_deg": 5.0}}
    full, fast = NavSimulator(cfg), NavSimulator({**cfg, "flight_only": True})
    actions = np.random.default_rng(3).choice([0, 0, 0, 1, 2, 3, 6, 7], size=400)
    for sim in (full, fast):
        sim.seed(11)
    a, b = full.reset(2), fast.reset(2)
    ended = False
    for act in actions:
        a, b = full.step(int(act)), fast.step(int(act))
        for key in ("pose", "velocity", "depth"):
            np.testing.assert_array_equal(a[key], b[key])
        for key in ("travel_distance", "flight_time", "contact", "terminated", "truncated"):
            assert a[key] == b[key], key
        assert np.isnan(b["lidar"]).all() and np.isfinite(a["lidar"][:1]).all()
        assert b["reward"] == 0.0 and set(b["terms"].values()) == {0.0} and b["zone"] == -1
        if a["terminated"]:
            ended = True
            break
    assert ended and a["contact"], "the flight should end at a real contact within 400 steps"
    check_env_specs(DroneNavEnv({**cfg, "flight_only": True, **SMALL_CAM}), seed=0)


def test_a_flight_only_simulator_cannot_end_episodes_on_the_lidar():
    from vertinav.envs.config import ConfigError

    with pytest.raises(ConfigError, match="flight_only reads no Lidar.*terminate_on_lidar"):
        NavSimulator({"flight_only": True})  # terminate_on_lidar defaults to true
    with pytest.raises(ConfigError, match="flight_only must be"):
        NavSimulator({"flight_only": "yes", "terminate_on_lidar": False})


def test_check_env_specs_make_env():
    env = make_env()
    check_env_specs(env, seed=0)
    spec = env.observation_spec["pixels"]
    assert spec.shape == (6, H, W) and spec.dtype == torch.uint8
    td = env.reset()
    assert td["pixels"].shape == (6, H, W) and td["pixels"].dtype == torch.uint8
    assert td["depth"].shape == (H, W)
    # after reset the stack is the first frame repeated
    assert all(torch.equal(td["pixels"][k], td["pixels"][-1]) for k in range(6))


def test_make_env_default_six_frames():
    env = make_env(None)
    cats = [t for t in env.transform if isinstance(t, CatFrames)]
    assert len(cats) == 1 and cats[0].N == 6
    assert env.observation_spec["pixels"].shape[0] == 6
    env2 = make_env({"frames": 3, "image": {"size": [18, 24]}, "sim": SMALL_CAM})
    assert env2.observation_spec["pixels"].shape == (3, 18, 24)
    assert env2.reset()["pixels"].shape == (3, 18, 24)


def test_step_contents():
    env = DroneNavEnv({"start_noise": {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}, "start_indices": [0], **SMALL_CAM})
    env.set_seed(0)
    td = env.reset()
    np.testing.assert_allclose(td["pose"].numpy(), [1.0, 0.0, 1.2, 0.0], atol=1e-6)
    assert td["zone"].item() == -1 and not td["done"].item()
    a = torch.zeros(10, dtype=torch.long)
    a[0] = 1
    td["action"] = a
    out = env.step(td)["next"]
    assert out["reward"].shape == (1,)
    # high-speed zone: Eq. 7 with the commanded v_x, plus the cruise-altitude term
    altitude_term = -CruiseAltitude().weight * abs(out["pose"][2].item() - CruiseAltitude().altitude)
    assert out["reward_terms", "high_speed"].item() == pytest.approx(0.8)
    assert out["reward_terms", "altitude"].item() == pytest.approx(altitude_term, abs=1e-6)
    assert out["reward"].item() == pytest.approx(0.8 + altitude_term, abs=1e-6)
    assert out["reward_terms", "turning"].item() == 0.0
    assert out["flight_time"].item() == pytest.approx(0.2)
    assert out["travel_distance"].item() > 0.0
    assert out["pose"][0].item() > 1.0


# ------------------------------------------------------------------ seeding


def test_same_seed_same_rollout():
    cfg = SMALL_CAM
    a = _fixed_rollout(make_env({"sim": cfg}), 30, seed=7)
    b = _fixed_rollout(make_env({"sim": cfg}), 30, seed=7)
    assert a.batch_size == torch.Size([30])
    for key in ("pose", "pixels", "depth", "lidar"):
        assert torch.equal(a["next", key], b["next", key]), key
    assert torch.equal(a["action"], b["action"])
    assert torch.equal(a["next", "reward"], b["next", "reward"])
    assert torch.equal(a["pose"], b["pose"])
    # the actions vary (a random policy), and the drone moved
    assert len({int(i) for i in a["action"].float().argmax(-1)}) > 3
    assert not torch.equal(a["pose"][0], a["next", "pose"][-1])


def test_different_seed_different_rollout():
    cfg = SMALL_CAM
    a = _fixed_rollout(DroneNavEnv(cfg), 30, seed=1)
    b = _fixed_rollout(DroneNavEnv(cfg), 30, seed=2)
    assert not torch.equal(a["next", "pose"], b["next", "pose"])
    # same torch seed, different env seed: same actions, different start poses
    c = _fixed_rollout(DroneNavEnv(cfg), 30, seed=1)
    env = DroneNavEnv(cfg)
    env.set_seed(3)
    torch.manual_seed(1)
    d = env.rollout(30, break_when_any_done=False)
    assert torch.equal(c["action"], d["action"])
    assert not torch.equal(c["pose"][0], d["pose"][0])


# ------------------------------------------------------------------ batching


def test_serial_env():
    env = SerialEnv(2, partial(DroneNavEnv, SMALL_CAM))
    try:
        check_env_specs(env, seed=0)
        td = env.rollout(5, break_when_any_done=False)
        assert td.batch_size == torch.Size([2, 5])
        assert td["next", "depth"].shape == (2, 5, 12, 16)
        # worker seeds differ: the two drones start differently
        assert not torch.equal(td["pose"][0, 0], td["pose"][1, 0])
    finally:
        env.close()


def test_parallel_env():
    env = ParallelEnv(2, partial(DroneNavEnv, SMALL_CAM))
    try:
        env.set_seed(0)
        td = env.reset()
        assert td.batch_size == torch.Size([2])
        torch.manual_seed(0)
        td = env.rollout(4, break_when_any_done=False)
        assert td.batch_size == torch.Size([2, 4])
        assert td["next", "depth"].shape == (2, 4, 12, 16)
        assert torch.all(td["next", "flight_time"][:, 0] > 0)
    finally:
        env.close()


CLIMB = 6  # never ends an episode within a few steps from any start


def _step_all(env, td, action=CLIMB):
    td["action"] = env.action_spec.zero()
    td["action"][..., action] = 1
    return env.step(td)["next"].exclude("reward", "done", "terminated", "truncated")


def _partial_reset_check(env):
    env.set_seed(0)
    td = env.reset()
    for _ in range(3):
        td = _step_all(env, td)
    assert torch.allclose(td["flight_time"], torch.tensor([[0.6], [0.6]]))
    before = td.clone()
    # 1) only "_reset" given: torchrl zero-pads the entries that were not reset, but
    #    only the first simulator restarts, as the next step shows
    out = env.reset(TensorDict({"_reset": torch.tensor([[True], [False]])}, batch_size=[2]))
    assert out["flight_time"][0].item() == 0.0
    nxt = _step_all(env, before.clone())
    assert nxt["flight_time"][0].item() == pytest.approx(0.2)  # restarted
    assert nxt["flight_time"][1].item() == pytest.approx(0.8)  # kept flying
    assert not torch.equal(nxt["pose"][0], before["pose"][0])
    assert nxt["pose"][1, 2] > before["pose"][1, 2]  # still climbing from where it was
    # 2) "_reset" in the current tensordict: the kept entries come back unchanged
    cur = nxt.clone()
    cur["_reset"] = torch.tensor([[False], [True]])
    out = env.reset(cur)
    assert out["flight_time"][0].item() == pytest.approx(0.2)
    assert torch.equal(out["pose"][0], nxt["pose"][0])
    assert out["flight_time"][1].item() == 0.0
    assert not torch.equal(out["pose"][1], nxt["pose"][1])
    return out, nxt


def test_make_env_serial_partial_reset():
    env = make_env({"num_workers": 2, "parallel": False, "sim": SMALL_CAM})
    try:
        assert env.batch_size == torch.Size([2])
        assert isinstance(env.base_env, SerialEnv)
        assert env.observation_spec["pixels"].shape == (2, 6, 12, 16)
        out, before = _partial_reset_check(env)
        # CatFrames: the reset env's stack is its new frame repeated; the other keeps its history
        assert all(torch.equal(out["pixels"][1, k], out["pixels"][1, -1]) for k in range(6))
        assert torch.equal(out["pixels"][0], before["pixels"][0])
        assert not torch.equal(out["pixels"][0, 0], out["pixels"][0, -1])
    finally:
        env.close()


def test_native_batch_partial_reset():
    env = DroneNavEnv(SMALL_CAM, num_envs=2)
    check_env_specs(env, seed=0)
    assert env.batch_size == torch.Size([2])
    _partial_reset_check(env)


def test_native_batch_matches_single_envs():
    """DroneNavEnv(num_envs=2) with seed s flies like two single envs seeded s and s + 1."""
    batched = DroneNavEnv(SMALL_CAM, num_envs=2)
    batched.set_seed(5)
    tdb = batched.reset()
    singles = [DroneNavEnv(SMALL_CAM) for _ in range(2)]
    for i, e in enumerate(singles):
        e.set_seed(5 + i)
        assert torch.equal(e.reset()["pose"], tdb["pose"][i])


def test_one_map_per_drone():
    env = DroneNavEnv({**SMALL_CAM, "map": ["train", "map_a", "procedural:7"]}, num_envs=4)
    assert [sim.map.name for sim in env.sims][:3] == ["train", "map_a", load_map("procedural:7").name]
    assert env.sims[3].map.name == "train"  # cycled
    check_env_specs(env, seed=0)
    with pytest.raises(ValueError, match="empty list"):
        DroneNavEnv({**SMALL_CAM, "map": []}, num_envs=2)
    with pytest.raises(ValueError, match="num_envs"):
        NavSimulator({**SMALL_CAM, "map": ["train", "map_a"]})


# ------------------------------------------------------------------ transforms


def test_catframes_stacks_consecutive_frames():
    env = make_env({"sim": {**SMALL_CAM, "start_indices": [0]}})
    img = DepthToImage()  # the pipeline's defaults
    env.set_seed(0)
    td = env.reset()
    for action in (0, 0, 2, 6, 1):
        prev = td["pixels"].clone()
        td["action"] = torch.nn.functional.one_hot(torch.tensor(action), 10)
        nxt = env.step(td)["next"]
        frame = img(TensorDict({"depth": nxt["depth"]}, batch_size=[]))["pixels"]
        assert frame.shape == (1, 12, 16)
        assert torch.equal(nxt["pixels"][-1:], frame)
        assert torch.equal(nxt["pixels"][:5], prev[1:])
        td = nxt.exclude("reward", "done", "terminated", "truncated")
    # the frames really change while flying
    assert not torch.equal(td["pixels"][0], td["pixels"][-1])


@pytest.mark.parametrize("mode, near, far", [("scale", 0, 255), ("invert", 255, 0)])
def test_depth_to_image_modes(mode, near, far):
    t = DepthToImage(min_depth=0.5, max_depth=4.5, mode=mode)
    depth = torch.tensor([[0.5, 4.5, 0.1, 10.0, 2.5]])  # min, max, below, above, middle
    out = t(TensorDict({"depth": depth}, batch_size=[]))["pixels"]
    assert out.dtype == torch.uint8 and out.shape == (1, 1, 5)
    v = out[0, 0].tolist()
    assert v[0] == near and v[1] == far
    assert v[2] == near and v[3] == far  # clipped
    assert v[4] in (127, 128)


def test_depth_to_image_resize():
    t = DepthToImage(size=(6, 8))
    depth = torch.full((3, 12, 16), 6.0)
    depth[:, :6, :8] = 0.1  # one quadrant near
    out = t(TensorDict({"depth": depth}, batch_size=[3]))["pixels"]
    assert out.shape == (3, 1, 6, 8)
    assert torch.all(out[:, 0, :3, :4] == 0) and torch.all(out[:, 0, 3:, 4:] == 255)
    # the spec follows
    from torchrl.data import Bounded, Composite

    spec = t.transform_observation_spec(Composite(depth=Bounded(0.0, 6.0, (12, 16))))
    assert spec["pixels"].shape == (1, 6, 8) and spec["pixels"].dtype == torch.uint8


def test_depth_to_image_bad_args():
    with pytest.raises(ValueError, match="mode"):
        DepthToImage(mode="log")
    with pytest.raises(ValueError, match="min_depth"):
        DepthToImage(min_depth=3.0, max_depth=2.0)


def _noisy(seed, depth):
    t = DepthNoise(seed=seed)
    return t(TensorDict({"depth": depth.clone()}, batch_size=[]))["depth"]


def _noisy_rollout(seed, noise):
    env = make_env({"depth_noise": noise, "num_envs": 2, "sim": SMALL_CAM})
    return _fixed_rollout(env, 4, seed)["next", "pixels"]


def test_depth_noise_follows_the_env_seed():
    """The training env's set_seed seeds its DepthNoise (TorchRL's seeds the base env only): the same seed
    gives the same noisy frames, another seed others; a DepthNoise seed of its own is kept."""
    a, b, c = (_noisy_rollout(s, {"scale_error": 0.15}) for s in (3, 3, 4))
    clean = _noisy_rollout(3, None)
    assert torch.equal(a, b)
    assert not torch.equal(a, c) and not torch.equal(a, clean)
    own = [_noisy_rollout(s, {"scale_error": 0.15, "seed": 7}) for s in (3, 3)]
    assert torch.equal(own[0], own[1]) and not torch.equal(own[0], a)


def test_depth_noise():
    depth = torch.linspace(0.3, 6.0, 12 * 16).reshape(12, 16).contiguous()
    depth[:, 8:] = 1.0  # a depth edge
    a, b, c = _noisy(3, depth), _noisy(3, depth), _noisy(4, depth)
    assert a.shape == depth.shape and a.dtype == torch.float32
    assert not torch.allclose(a, depth)
    assert torch.equal(a, b)  # reproducible with a seed
    assert not torch.equal(a, c)
    assert torch.all(a >= 0)
    # holes only: exact zeros where dropped, otherwise identical
    t = DepthNoise(scale_error=0.0, edge_blur=0, noise_std=0.0, hole_prob=0.3, seed=0)
    out = t(TensorDict({"depth": depth.clone()}, batch_size=[]))["depth"]
    dropped = out == 0
    assert 0 < int(dropped.sum()) < depth.numel()
    assert torch.equal(out[~dropped], depth[~dropped])
    # scale only: one global factor within +-15 %
    t = DepthNoise(scale_error=0.15, edge_blur=0, noise_std=0.0, hole_prob=0.0, seed=0)
    out = t(TensorDict({"depth": depth.clone()}, batch_size=[]))["depth"]
    ratio = out / depth
    assert torch.allclose(ratio, ratio.flatten()[0].expand_as(ratio), atol=1e-5)
    assert 0.85 <= ratio.flatten()[0].item() <= 1.15 and ratio.flatten()[0].item() != 1.0
    with pytest.raises(ValueError, match="odd"):
        DepthNoise(edge_blur=4)


def test_depth_noise_in_pipeline():
    env = make_env({"depth_noise": {"seed": 0}, "sim": SMALL_CAM})
    env.set_seed(0)
    td = env.rollout(5, break_when_any_done=False)
    assert torch.all(td["next", "depth"] >= 0)
    assert td["next", "pixels"].dtype == torch.uint8 and td["next", "pixels"].shape == (5, 6, 12, 16)
    clean = make_env({"sim": SMALL_CAM})
    clean.set_seed(0)
    ref = clean.rollout(5, break_when_any_done=False)
    assert torch.equal(td["pose"][0], ref["pose"][0])  # same start pose ...
    assert not torch.equal(td["depth"][0], ref["depth"][0])  # ... but noisy depth


def test_depth_noise_pipeline_respects_depth_spec():
    env = make_env({"depth_noise": {"seed": 0}, "sim": SMALL_CAM})
    spec = env.observation_spec["depth"]
    env.set_seed(0)
    torch.manual_seed(0)
    td = env.rollout(20, break_when_any_done=False)
    assert spec.is_in(td["depth"][0]), float(td["depth"].max())
    assert float(td["next", "depth"].max()) <= float(spec.space.high.max())


# ------------------------------------------------------------------ Gymnasium


def test_gymnasium_make_and_check_env():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("vertinav/DroneNav-v0", cfg=SMALL_CAM)
    assert isinstance(env.unwrapped, DroneNavGymEnv)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs.shape == (12, 16) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(0)
    for term in ("high_speed", "turning", "up_down", "altitude", "collision"):
        assert f"reward_{term}" in info
    assert sum(info[f"reward_{t}"] for t in ("high_speed", "turning", "up_down", "altitude", "collision")) == \
        pytest.approx(reward)
    for key in ("pose", "velocity", "lidar", "travel_distance", "flight_time", "zone", "contact"):
        assert key in info
    env.close()


def test_gymnasium_default_config_and_seeding():
    env = gymnasium.make("vertinav/DroneNav-v0")
    o1, i1 = env.reset(seed=11)
    o2, i2 = env.reset(seed=11)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(i1["pose"], i2["pose"])
    assert o1.shape == (H, W)
    env.close()


def test_gymnasium_render():
    env = DroneNavGymEnv(SMALL_CAM, render_mode="depth_array")
    obs, _ = env.reset(seed=0, options={"start_index": 0})
    np.testing.assert_array_equal(env.render(), obs)
    np.testing.assert_allclose(env.sim.pose()[:3], [1.0, 0.0, 1.2], atol=0.2)
