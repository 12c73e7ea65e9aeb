"""Quadrotor dynamics and its velocity controller (AirSim moveByVelocity stand-in).

Start 0 of the train map is (1, 0, 1.2) facing +x in an open corridor; start 1 is
(7.5, 0, 1.2), 2 m in front of the low bar at s = 9.5 (x = 9.5, 0.4-1.1 m high).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vertinav.envs import NavSimulator
from vertinav.envs.config import DEFAULT_ACTIONS

FORWARD, FORWARD_SLOW, YAW_LEFT, YAW_RIGHT, CLIMB, DESCEND = 0, 1, 2, 3, 6, 7
HOVER = len(DEFAULT_ACTIONS)
ACTIONS = DEFAULT_ACTIONS + [{"name": "hover"}]
NO_NOISE = {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}
DT = 0.2  # 5 Hz control


@pytest.fixture(scope="module")
def sim():
    return NavSimulator({"map": "train", "actions": ACTIONS, "start_noise": NO_NOISE})


@pytest.fixture(scope="module")
def kin():
    return NavSimulator({"map": "train", "actions": ACTIONS, "start_noise": NO_NOISE, "dynamics": "kinematic"})


def _pitch(sim) -> float:
    qw, qx, qy, qz = sim.data.qpos[3:7]
    return math.asin(max(-1.0, min(1.0, 2 * (qw * qy - qz * qx))))


def test_step_time(sim):
    assert sim.step_time == pytest.approx(DT)
    assert sim.physics_per_step == 40


def test_start_pose(sim):
    obs = sim.reset(0)
    np.testing.assert_allclose(obs["pose"], [1.0, 0.0, 1.2, 0.0], atol=1e-6)
    np.testing.assert_allclose(obs["velocity"], 0.0, atol=1e-9)


def test_hover_holds_altitude(sim):
    obs = sim.reset(0)
    x0, y0, z0, yaw0 = obs["pose"]
    for _ in range(10):  # 2 s
        obs = sim.step(HOVER)
        x, y, z, yaw = obs["pose"]
        assert abs(z - z0) < 0.02
        assert math.hypot(x - x0, y - y0) < 0.02
        assert not obs["contact"] and not obs["terminated"]
    assert abs(yaw - yaw0) < 0.01
    assert np.all(np.abs(obs["velocity"]) < 0.02)
    assert obs["flight_time"] == pytest.approx(2.0)
    assert obs["travel_distance"] < 0.05


def test_forward_command_tracks_with_lag(sim):
    obs = sim.reset(0)
    speeds, pitches, noses = [], [], []
    for _ in range(8):
        obs = sim.step(FORWARD)
        speeds.append(float(obs["velocity"][0]))
        pitches.append(_pitch(sim))
        body_x = sim.data.xmat[sim.drone_body].reshape(3, 3)[:, 0]
        noses.append(float(body_x[2]))
        assert not obs["contact"] and not obs["terminated"]
    # a real vehicle: it lags (not a teleported point) ...
    assert 0.0 < speeds[0] < 0.5
    # ... but reaches >= 90 % of the commanded 0.8 m/s within 1 s (5 steps)
    assert max(speeds[:5]) >= 0.9 * 0.8
    assert speeds[4] >= 0.9 * 0.8
    # it overshoots slightly and settles near the command
    assert 0.8 < max(speeds) < 0.8 * 1.2
    assert abs(speeds[-1] - 0.8) < 0.1
    # the forward speed is along the heading: no sideways or vertical drift
    assert abs(obs["velocity"][1]) < 0.01 and abs(obs["velocity"][2]) < 0.02
    assert abs(obs["pose"][2] - 1.2) < 0.02 and abs(obs["pose"][1]) < 0.01
    assert obs["pose"][0] > 1.0 + 0.8
    # it must tilt (nose down: positive pitch, body x axis pointing below the horizon) to accelerate
    assert pitches[0] > math.radians(5)
    assert noses[0] < -0.05
    assert pitches[0] <= math.radians(22) + 1e-6  # max_tilt
    # and levels out again once at speed
    assert abs(pitches[-1]) < pitches[0] / 3


def test_slow_forward(sim):
    sim.reset(0)
    for _ in range(8):
        obs = sim.step(FORWARD_SLOW)
    assert obs["velocity"][0] == pytest.approx(0.4, abs=0.05)


@pytest.mark.parametrize("action, rate", [(YAW_LEFT, 0.5), (YAW_RIGHT, -0.5), (4, 0.25)])
def test_yaw_command(sim, action, rate):
    obs = sim.reset(0)
    yaws = []
    for _ in range(6):
        obs = sim.step(action)
        yaws.append(float(obs["pose"][3]))
    assert obs["velocity"][3] == pytest.approx(rate, abs=0.03)
    # the last steps turn by ~ rate * dt each
    assert yaws[-1] - yaws[-2] == pytest.approx(rate * DT, abs=0.01)
    assert math.copysign(1, yaws[-1]) == math.copysign(1, rate)
    # turning in place: no translation or altitude change
    assert math.hypot(obs["pose"][0] - 1.0, obs["pose"][1]) < 0.02
    assert abs(obs["pose"][2] - 1.2) < 0.02
    assert sim.n_yaw == 6


def test_n_yaw_counts_consecutive_yaws(sim):
    sim.reset(0)
    for k in range(3):
        sim.step(YAW_LEFT)
        assert sim.n_yaw == k + 1
    sim.step(YAW_RIGHT)
    assert sim.n_yaw == 4  # still yawing
    sim.step(HOVER)
    assert sim.n_yaw == 0


def test_climb_and_descend(sim):
    obs = sim.reset(0)
    zs = [1.2]
    for _ in range(5):
        obs = sim.step(CLIMB)
        zs.append(float(obs["pose"][2]))
    assert np.all(np.diff(zs) > 0)
    assert zs[-1] - zs[0] > 0.25  # 1 s at up to 0.4 m/s
    assert zs[-1] - zs[0] < 0.4 * 1.0 + 0.05
    assert obs["velocity"][2] == pytest.approx(0.4, abs=0.05)
    assert math.hypot(obs["pose"][0] - 1.0, obs["pose"][1]) < 0.02
    z_top = zs[-1]
    for _ in range(5):
        obs = sim.step(DESCEND)
    assert obs["pose"][2] < z_top - 0.15
    assert obs["velocity"][2] == pytest.approx(-0.4, abs=0.05)


def test_climb_clears_low_bar(sim):
    obs = sim.reset(1)
    assert obs["pose"][0] == pytest.approx(7.5)
    for _ in range(12):
        obs = sim.step(CLIMB)
        assert not obs["contact"] and not obs["terminated"], obs["lidar"]
        if obs["pose"][2] > 1.85:  # bar top 1.35 m + the 0.4 m clearance rule + the hull
            break
    assert obs["pose"][2] > 1.85
    for _ in range(20):
        obs = sim.step(FORWARD)
        assert not obs["contact"], obs["pose"]
        assert not obs["terminated"], (obs["pose"], obs["lidar"])
        if obs["pose"][0] > 10.5:
            break
    # past the bar (x = 9.5, 0.2 m deep) without touching it
    assert obs["pose"][0] > 10.0
    assert obs["pose"][2] > 1.4


def test_flying_level_into_low_bar_ends_episode(sim):
    obs = sim.reset(1)
    for _ in range(20):
        obs = sim.step(FORWARD)
        if obs["terminated"]:
            break
    assert obs["terminated"]
    assert obs["reward"] == -1.0
    assert obs["pose"][0] < 10.0
    lidar_hit = sim.reward_fn.lidar_collision(sim._lidar)
    assert obs["contact"] or lidar_hit
    assert sim._needs_reset
    with pytest.raises(RuntimeError):
        sim.step(FORWARD)


def test_kinematic_mode_exact(kin):
    obs = kin.reset(0)
    for k in range(1, 4):
        obs = kin.step(FORWARD)
        np.testing.assert_allclose(obs["pose"][:3], [1.0 + 0.8 * DT * k, 0.0, 1.2], atol=1e-5)
    assert obs["travel_distance"] == pytest.approx(3 * 0.8 * DT)
    x = obs["pose"][0]
    obs = kin.step(FORWARD_SLOW)
    assert obs["pose"][0] == pytest.approx(x + 0.4 * DT, abs=1e-5)
    obs = kin.step(CLIMB)
    assert obs["pose"][2] == pytest.approx(1.2 + 0.4 * DT, abs=1e-5)
    obs = kin.step(YAW_LEFT)
    assert obs["pose"][3] == pytest.approx(0.5 * DT, abs=1e-5)
    assert obs["velocity"][0] == 0.0
    np.testing.assert_allclose(obs["velocity"], [0.0, 0.0, 0.0, 0.5], atol=1e-6)


@pytest.mark.parametrize("map_name, start", [("train", 1), ("train", 2), ("map_a", 0)],
                         ids=["train-low-bar", "train-high-bar", "map_a-low-bar"])
def test_bar_blocks_level_flight_without_lidar_rule(map_name, start):
    sim = NavSimulator({"map": map_name, "start_noise": NO_NOISE, "terminate_on_lidar": False})
    obs = sim.reset(start)
    x0 = float(obs["pose"][0])
    for _ in range(90):  # 18 s at 0.8 m/s: well past the first bar (2 m ahead in train, 11 m in map_a)
        obs = sim.step(FORWARD)
        if obs["terminated"]:
            break
    assert obs["contact"], f"flew from x={x0} to x={obs['pose'][0]:.2f} at z={obs['pose'][2]:.2f} untouched"
