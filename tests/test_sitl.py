"""The SITL core without ROS: cmd_vel -> motion with the driver's limits, the camera's rate, latency and drops,
takeoff and landing, contact, and metrics equal to the simulator's and the protocol's."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vertinav.deploy.envelope import Twist, to_twist
from vertinav.deploy.sitl import (GROUND_Z, CameraConfig, SimBebop, TwistLimits, fly_sitl_trials,
                                  launch_parameters, twist_to_velocity)

CKPT = "checkpoints/d3qn_proposed.pt"


def _hold(bebop, twist, seconds):
    for _ in range(int(round(seconds / bebop.dt))):
        bebop.command(twist)
        bebop.step()


def test_twist_to_velocity_inverts_to_twist_and_clips():
    lim = TwistLimits(1.0, math.radians(100.0), 1.0)
    for vx, wz, vz in ((0.2, 0.3, -0.1), (0.1, -0.15, 0.2), (0.0, 0.0, 0.0)):
        v = twist_to_velocity(to_twist((vx, wz, vz), lim.max_linear, lim.max_angular, lim.max_vertical), lim)
        assert (v.vx, v.wz, v.vz) == pytest.approx((vx, wz, vz), abs=1e-12)
    v = twist_to_velocity(Twist(3.0, 0.7, -2.0, float("nan")), TwistLimits(2.0, 1.5, 0.5))
    assert (v.vx, v.wz, v.vz) == (2.0, 0.0, -0.5)  # clipped to full tilt / full speed; NaN -> 0; no lateral


def test_twist_moves_the_drone_at_the_drivers_limits():
    lim = TwistLimits(max_linear=1.0, max_angular=math.radians(100.0), max_vertical=1.0)
    b = SimBebop("map_a", 0, limits=lim, start="air")
    _hold(b, Twist(linear_x=0.3), 4.0)
    vx, vy = b.data.qvel[0], b.data.qvel[1]
    yaw = b.pose()[3]
    assert math.cos(yaw) * vx + math.sin(yaw) * vy == pytest.approx(0.3, abs=0.02)  # 0.3 of full tilt = 0.3 m/s
    _hold(b, Twist(angular_z=0.1), 2.0)
    assert b.data.qvel[5] == pytest.approx(0.1 * math.radians(100.0), abs=0.01)
    _hold(b, Twist(linear_z=-0.2), 1.5)
    assert b.data.qvel[2] == pytest.approx(-0.2, abs=0.02)
    assert not b.contact


def test_an_old_cmd_vel_becomes_hover():
    b = SimBebop("map_a", 0, start="air", cmd_vel_timeout=0.2)
    _hold(b, Twist(linear_x=0.3), 3.0)
    assert b.speed() > 0.25
    b.run(2.0)  # no cmd_vel: the driver's timeout hovers
    assert b.speed() < 0.03


def test_frames_come_at_the_rate_with_latency_and_drops():
    b = SimBebop("map_a", 0, start="air", camera=CameraConfig(rate_hz=30.0, latency=0.1, height=24, width=32))
    got = []
    for _ in range(int(round(2.0 / b.dt))):
        b.step()
        got += [(b.time, f) for f in b.pop_frames()]
    stamps = np.array([f.stamp for _, f in got])
    assert len(got) in (57, 58) and np.allclose(np.diff(stamps), 1 / 30)  # captured at 30 Hz
    delay = np.array([t - f.stamp for t, f in got])
    assert delay.min() >= 0.1 - 1e-9 and delay.max() < 0.1 + b.dt + 1e-9  # delivered 100 ms after capture
    assert got[0][1].depth.shape == (24, 32) and got[0][1].depth.dtype == np.float32
    assert 0.5 < float(got[0][1].depth.min()) and float(got[0][1].depth.max()) <= 6.0  # metric, in range

    b = SimBebop("map_a", 0, start="air", camera=CameraConfig(rate_hz=30.0, drop=0.3, stop_at=8.0), seed=3)
    b.run(10.0)
    n = len(b.pop_frames())
    assert 0.6 * 240 < n < 0.8 * 240  # 30 % of the 240 frames before the camera stopped are lost
    b.run(1.0)
    assert b.pop_frames() == []  # stopped


def test_depth_noise_corrupts_each_frame_as_depthnoise_does_and_is_seeded():
    def frames(noise, seed):
        cam = CameraConfig(rate_hz=10.0, height=24, width=32, depth_noise=noise)
        b = SimBebop("map_a", 0, start="air", camera=cam, seed=seed)
        b.run(1.0)
        return b, [f.depth for f in b.pop_frames()]

    _, exact = frames(None, 0)
    b, noisy = frames({}, 0)  # DepthNoise's defaults: 15 % scale error, edge blur, 3 % noise, 1 % holes
    assert len(noisy) == len(exact) == 11  # 0, 0.1, ..., 1.0 s
    scale = float(b._noise.scale[0])
    assert 0.85 <= scale <= 1.15 and scale != 1.0  # one scale error for the whole flight
    for e, n in zip(exact, noisy):
        assert n.shape == e.shape and n.dtype == np.float32
        assert not np.array_equal(n, e)
        assert float(n.min()) >= 0.0 and float(n.max()) <= b.nav.camera.max_range  # inside the camera's range
        holes = n == 0.0
        assert 0 < holes.sum() < 0.05 * n.size  # ~1 % of pixels lost
        ratio = np.median(n[~holes] / e[~holes])
        assert ratio == pytest.approx(scale, rel=0.03)  # the frame is the exact one times the flight's scale
    _, again = frames({}, 0)
    assert all(np.array_equal(a, n) for a, n in zip(again, noisy))  # the trial seed fixes the noise
    _, other = frames({}, 1)
    assert not np.array_equal(other[0], noisy[0])
    _, drops = frames({"scale_error": 0.0, "edge_blur": 0, "noise_std": 0.0, "hole_prob": 0.0}, 0)
    assert all(np.array_equal(d, e) for d, e in zip(drops, exact))  # no corruption asked: the exact depth
    with pytest.raises(ValueError, match="depth_noise must be a mapping"):
        CameraConfig(depth_noise=0.1)


def test_takeoff_climbs_to_about_one_metre_and_land_lands():
    b = SimBebop("map_a", 0, start="ground", takeoff_height=1.0)
    b.run(1.0)
    assert b.state == "landed" and b.pose()[2] == pytest.approx(GROUND_Z)
    b.takeoff()
    b.run(4.0)
    assert b.state == "flying" and b.pose()[2] == pytest.approx(1.0, abs=0.05)
    assert not b.contact and b.flight_time > 0 and b.travel_distance < 0.05
    b.run(3.0)
    assert b.pose()[2] == pytest.approx(1.0, abs=0.05)  # hovers there without cmd_vel
    b.land()
    b.run(4.0)
    assert b.state == "landed" and b.end == "landed" and b.ended and not b.contact


def test_contact_ends_the_flight():
    b = SimBebop("map_a", 0, start="air")
    for _ in range(int(round(6.0 / b.dt))):
        b.command(Twist(linear_z=1.0))  # straight up into the 3 m ceiling
        b.step()
        if b.ended:
            break
    m = b.metrics()
    assert m["contact"] and m["end"] == "collision" and m["state"] == "crashed" and m["pose"][2] > 2.5


def test_start_poses_and_metrics_equal_the_protocols():
    from vertinav.envs.simulator import NavSimulator
    from vertinav.eval.protocol import add_circuit_progress, policy_flight, trial_env
    from vertinav.policy import load_q_network

    flight = policy_flight(load_q_network(CKPT)[1])
    noise = {"xy": 0.3, "z": 0.15, "yaw_deg": 15.0}
    env = trial_env("map_a", 2, 10.0, noise, flight["image"], flight["frames"], sim=flight["sim"], flight_only=True)
    env.set_seed(1234)
    poses = env.reset()["pose"].numpy()
    for i in range(2):  # trial i of the protocol starts where SITL trial i starts
        b = SimBebop("map_a", i, sim=flight["sim"], start="air", start_noise=noise, seed=1234 + i)
        assert np.allclose(b.start_pose, poses[i], atol=1e-5)
    env.close()

    # the same commands: the simulator's action and the Twist that the driver's limits map to it
    sim = NavSimulator({**flight["sim"], "map": "map_a", "start_noise": noise, "flight_only": True,
                        "terminate_on_lidar": False})
    sim.starts = [sim.map.starts[0]]
    sim.seed(1234)
    sim.reset()
    lim = TwistLimits(max_linear=1.0, max_angular=1.0, max_vertical=1.0)
    b = SimBebop("map_a", 0, sim=flight["sim"], start="air", start_noise=noise, seed=1234, limits=lim)
    plan = [0] * 15 + [2] * 4 + [1] * 10 + [5] * 3 + [8] * 3 + [0] * 10
    path = [sim.pose()[:3]]
    for n, a in enumerate(plan):
        if n % 7 == 3:
            b.metrics()  # asked for during the flight (the ROS node publishes them): the sums are the same
        obs = sim.step(a)
        path.append(obs["pose"][:3].astype(float))
        act = sim.actions[a]
        for _ in range(sim.physics_per_step // sim.decimation):
            b.command(Twist(linear_x=act.vx, linear_z=act.vz, angular_z=act.wz))
            b.step()
    assert not obs["contact"] and not b.contact
    m = b.metrics()
    row = {}
    add_circuit_progress("map_a", [row], [np.array(path)])
    assert m["travel_distance"] == pytest.approx(sim.travel_distance, rel=1e-9)
    assert m["flight_time"] == pytest.approx(sim.flight_time, rel=1e-9)
    assert m["net_progress"] == pytest.approx(row["net_progress"], abs=1e-6)
    assert m["bars_crossed"] == row["bars_crossed"]
    assert np.allclose(m["pose"], sim.pose(), atol=1e-9)


def test_launch_parameters_are_the_launch_files():
    p = launch_parameters()
    assert p["envelope"]["max_vx"] == 0.2 and p["envelope"]["forward_only"] is True
    assert p["twist/max_angular"] == pytest.approx(1.7453) and p["takeoff_settle"] == 5.0
    assert launch_parameters(takeoff_settle=1.5)["takeoff_settle"] == 1.5


def test_headless_runner_writes_trials_rows(tmp_path):
    from vertinav.eval.seed_table import TRIAL_COLUMNS, read_trials, write_trials

    from vertinav.deploy.sitl import load_envelope

    rows = fly_sitl_trials(CKPT, "map_a", trials=2, cap_s=4.0, seed=1234, takeoff_settle=1.0, method="sitl_s0",
                           envelope=load_envelope("ros/sitl_training_envelope.yaml"))
    assert [r["trial"] for r in rows] == [0, 1]
    for r in rows:
        assert set(TRIAL_COLUMNS) <= set(r) and r["end"] == "time cap"
        assert r["flight_time"] == pytest.approx(4.0, abs=0.02) and r["travel_distance"] > 0.5  # the policy flies
    write_trials(tmp_path / "trials.csv", rows)
    back = read_trials([tmp_path / "trials.csv"])
    assert [b["method"] for b in back] == ["sitl_s0", "sitl_s0"]


@pytest.mark.parametrize("ckpt", ["checkpoints/table1_tuned/proposed_s0.pt", "checkpoints/table1_tuned/baseline_s0.pt"])
def test_an_agent_whose_net_sees_a_resized_camera_flies_sitl(ckpt):
    """The final Table I's agents resize their 36 x 48 training camera to 12 x 16 or 24 x 32 for the net: the
    runner takes the camera's frames and resizes them as training did, so the drone flies, with no fault."""
    from vertinav.deploy.runner import PolicyRunner
    from vertinav.deploy.sitl import load_envelope
    from vertinav.policy import load_q_network

    info = load_q_network(ckpt)[1]
    runner = PolicyRunner(ckpt)
    assert runner.input_shape == (info["camera"]["height"], info["camera"]["width"]) != (runner.height, runner.width)
    rows = fly_sitl_trials(ckpt, "map_a", trials=1, cap_s=4.0, seed=1234, takeoff_settle=0.0,
                           envelope=load_envelope("ros/sitl_training_envelope.yaml"))
    assert rows[0]["end"] in ("time cap", "collision") and rows[0]["travel_distance"] > 0.5


def test_stamps_from_clock_stamp_commands_with_the_decision_time():
    from vertinav.deploy.controller import FlightController
    from vertinav.deploy.runner import PolicyRunner

    clock = [10.0]
    runner = PolicyRunner(CKPT, envelope=launch_parameters()["envelope"], inference_timeout=1e9)
    ctl = FlightController(runner, lambda t: None, lambda: None, lambda: None, takeoff_settle=0.0,
                           log=lambda s: None, monotonic=lambda: clock[0], stamps_from_clock=True)
    ctl.engage(9.99)
    ctl.on_timer(9.99)
    depth = np.full((36, 48), 3.0, np.float32)
    stamps = []
    for k in range(8):
        clock[0] = 10.0 + 0.2 * k
        cmd = ctl.on_frame(depth, clock[0] - 0.013)  # the ROS time the event carried: older than the clock
        stamps.append(cmd.stamp)
    assert stamps == pytest.approx([10.0 + 0.2 * k for k in range(8)])  # the clock the decision was timed on
