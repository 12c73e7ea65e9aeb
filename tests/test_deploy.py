"""Deployment (paper §V-B2, §VI): envelope, Twist scaling, PolicyRunner safety rules, depth estimation,
MCAP recordings, offline replay, the ROS node's flight logic."""

from __future__ import annotations

import csv
import importlib.util
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
import yaml

from vertinav.deploy import (
    PAPER_ENVELOPE,
    EnvelopeAction,
    PolicyRunner,
    SafetyEnvelope,
    Twist,
    Velocity,
    from_twist,
    to_twist,
)
from vertinav.deploy.controller import FLYING, LANDED, TAKING_OFF, FlightController
from vertinav.deploy.recording import FlightRecorder, read_flight, record_sim_flight
from vertinav.envs import DEFAULT_ACTIONS
from vertinav.modules import make_q_network
from vertinav.policy import CheckpointError, save_atomic
from script_loader import load_script

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]
H, W, T = 36, 48, 6
NET_CFG = {"arch": "tsm", "shift": "forward", "channels": [8, 16, 16], "hidden": 32}


def _write_checkpoint(path, seed=1, gain=30.0):
    """A tiny real checkpoint; ``gain`` on the hidden layer makes the greedy action depend on the frames."""
    torch.manual_seed(seed)
    net = make_q_network(NET_CFG, num_actions=10, frames=T, height=H, width=W)
    with torch.no_grad():
        net.head.fc.weight.mul_(gain)
    cfg = {"env": {"frames": T, "image": {"mode": "scale", "min_depth": 0.1, "max_depth": 6.0, "size": None},
                   "sim": {}}, "network": NET_CFG}
    save_atomic({"format": "vertinav-d3qn-1", "config": yaml.safe_dump(cfg), "model": net.state_dict()}, path)
    return path


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("deploy")


@pytest.fixture(scope="module")
def ckpt(workdir):
    return _write_checkpoint(workdir / "checkpoint.pt")


@pytest.fixture
def runner(ckpt):
    return PolicyRunner(ckpt)


try:
    import mcap_ros1  # noqa: F401

    HAVE_MCAP_ROS1 = True
except ImportError:
    HAVE_MCAP_ROS1 = False


@pytest.fixture
def ros1_ok():
    pytest.importorskip("mcap_ros1", reason="mcap-ros1-support (pip install mcap-ros1-support) writes recordings")


@pytest.fixture(scope="module")
def flight(workdir, ckpt):
    pytest.importorskip("mcap_ros1", reason="mcap-ros1-support (pip install mcap-ros1-support) writes recordings")
    path = workdir / "flight.mcap"
    data = record_sim_flight(path, ckpt, steps=30, seed=0, map="map_a", start_index=0, fly="sim")
    return path, data


def _depth(value=3.0, seed=None):
    if seed is None:
        return np.full((H, W), value, np.float32)
    return np.random.default_rng(seed).uniform(0.2, 6.0, (H, W)).astype(np.float32)


def _spy_forward(monkeypatch, runner, fn=None):
    calls = []
    real = runner.net.forward

    def forward(x):
        calls.append(x)
        return fn(x) if fn is not None else real(x)

    monkeypatch.setattr(runner.net, "forward", forward)
    return calls


# ------------------------------------------------------------------- envelope
def test_envelope_maps_all_ten_sim_actions_to_paper_speeds():
    mapped = PAPER_ENVELOPE.map_actions(DEFAULT_ACTIONS)
    table = {a.name: (a.vx, a.wz, a.vz) for a in mapped}
    assert table == {
        "forward_fast": (0.2, 0.0, 0.0), "forward_slow": (0.1, 0.0, 0.0),
        "yaw_left_fast": (0.0, 0.3, 0.0), "yaw_right_fast": (0.0, -0.3, 0.0),
        "yaw_left_slow": (0.0, 0.15, 0.0), "yaw_right_slow": (0.0, -0.15, 0.0),
        "climb_fast": (0.0, 0.0, 0.2), "descend_fast": (0.0, 0.0, -0.2),
        "climb_slow": (0.0, 0.0, 0.1), "descend_slow": (0.0, 0.0, -0.1)}
    assert [a.name for a in mapped] == [a["name"] for a in DEFAULT_ACTIONS]  # order = network output order
    assert (mapped[0].sim_vx, mapped[2].sim_wz, mapped[7].sim_vz) == (0.8, 0.5, -0.4)


def test_envelope_mapping_errors_and_config():
    three_speeds = DEFAULT_ACTIONS + [{"name": "forward_crawl", "vx": 0.1}]
    with pytest.raises(ValueError, match="3 distinct vx magnitudes"):
        PAPER_ENVELOPE.map_actions(three_speeds)
    env = SafetyEnvelope(vx_levels=(0.2, 0.1, 0.05))
    assert env.map_actions(three_speeds)[-1].vx == 0.05
    with pytest.raises(KeyError, match="max_speed"):
        SafetyEnvelope.from_dict({"max_speed": 1.0})
    with pytest.raises(ValueError, match="max_vx"):
        SafetyEnvelope(max_vx=float("nan"))
    with pytest.raises(ValueError, match="fastest first"):
        SafetyEnvelope(wz_levels=(0.1, 0.3))
    assert SafetyEnvelope.from_dict(PAPER_ENVELOPE.as_dict()) == PAPER_ENVELOPE


def test_clamp_clips_any_command_and_zeroes_non_finite():
    env = PAPER_ENVELOPE
    assert env.clamp(Velocity(5.0, -9.0, 1.0)) == Velocity(0.2, -0.3, 0.2)
    assert env.clamp((-5.0, 0.1, -0.15)) == Velocity(-0.2, 0.1, -0.15)
    assert env.clamp({"vx": float("nan"), "wz": float("inf"), "vz": -float("inf")}) == Velocity(0.0, 0.0, 0.0)
    assert env.clamp(SimpleNamespace(vx="fast", wz=None, vz=0.05)) == Velocity(0.0, 0.0, 0.05)
    assert SafetyEnvelope(forward_only=True).clamp((-0.1, 0, 0)).vx == 0.0
    rng = np.random.default_rng(0)
    for v in rng.normal(0, 100, (200, 3)):
        assert env.contains(env.clamp(tuple(v)))
    with pytest.raises(TypeError):
        env.clamp("forward")


def test_to_twist_exact_numbers():
    # defaults: max_linear 1 m/s (full tilt), max_vertical 1 m/s, max_angular 100 deg/s
    assert to_twist(Velocity(0.2, 0.0, 0.0)) == Twist(0.2, 0.0, 0.0, 0.0)
    assert to_twist(Velocity(0.0, 0.0, -0.1)) == Twist(0.0, 0.0, -0.1, 0.0)
    tw = to_twist(Velocity(0.0, 0.3, 0.0))
    assert tw.angular_z == pytest.approx(0.3 / math.radians(100.0), abs=1e-12)
    assert tw.angular_z == pytest.approx(0.171887, abs=1e-6)
    assert to_twist(Velocity(0.0, -0.15, 0.0)).angular_z == pytest.approx(-0.0859437, abs=1e-6)
    # custom normalisers: 0.5 m/s at full tilt, 0.5 m/s vertical, 30 deg/s rotation
    tw = to_twist(Velocity(0.2, 0.3, 0.2), max_linear=0.5, max_angular=math.radians(30), max_vertical=0.5)
    assert tw.as_tuple() == pytest.approx((0.4, 0.0, 0.4, 0.3 / math.radians(30)))
    assert to_twist(Velocity(3.0, -9.0, 2.0)) == Twist(1.0, 0.0, 1.0, -1.0)  # clipped to [-1, 1]
    assert to_twist(Velocity(float("nan"), 0.0, 0.0)).linear_x == 0.0
    with pytest.raises(ValueError, match="max_linear"):
        to_twist(Velocity(), max_linear=0.0)
    back = from_twist(to_twist(Velocity(0.1, -0.15, 0.2)))
    assert (back.vx, back.wz, back.vz) == pytest.approx((0.1, -0.15, 0.2))


# -------------------------------------------------------------- policy runner
def test_runner_loads_checkpoint_and_commands_the_envelope(runner):
    assert (runner.frames, runner.height, runner.width, runner.num_actions) == (T, H, W, 10)
    cmd = runner.step(_depth(seed=0), 0.0)
    assert cmd.status == "ok" and 0 <= cmd.action_index < 10
    act = runner.actions[cmd.action_index]
    assert (cmd.vx, cmd.wz, cmd.vz) == (act.vx, act.wz, act.vz)
    assert cmd.twist == to_twist(cmd.velocity)
    assert cmd.q_values.shape == (10,) and int(np.argmax(cmd.q_values)) == cmd.action_index
    with pytest.raises(CheckpointError):
        PolicyRunner(Path(runner.checkpoint_path).with_name("missing.pt"))


def test_no_command_outside_envelope_with_garbage_network(runner, monkeypatch):
    gen = torch.Generator().manual_seed(0)
    _spy_forward(monkeypatch, runner, lambda x: torch.randn(1, 10, generator=gen) * 1e30)
    for k in range(50):
        cmd = runner.step(_depth(seed=k), k * 0.2)
        assert cmd.status == "ok" and PAPER_ENVELOPE.contains(cmd.velocity)
        assert all(abs(v) <= 1.0 for v in cmd.twist.as_tuple())
    for bad in (torch.full((1, 10), float("nan")), torch.zeros(1, 7), "not a tensor"):
        monkeypatch.setattr(runner.net, "forward", lambda x, bad=bad: bad)
        cmd = runner.step(_depth(), runner.last_stamp + 0.2)
        assert (cmd.status, cmd.reason, cmd.velocity) == ("hover", "inference_error", Velocity())
        runner.faults = 0


def test_envelope_smaller_than_action_set_clamps_every_action(ckpt, monkeypatch):
    small = SafetyEnvelope(max_vx=0.05, max_wz=0.1, max_vz=0.02)
    runner = PolicyRunner(ckpt, envelope=small)
    # the clamp acts after the network AND after the action table: corrupt the table too
    runner.actions[0] = EnvelopeAction("forward_fast", vx=8.0, wz=0.0, vz=0.0)
    runner.actions[3] = EnvelopeAction("yaw_right_fast", vx=0.0, wz=-float("inf"), vz=0.0)
    for i in range(10):  # force each action in turn
        monkeypatch.setattr(runner.net, "forward", lambda x, i=i: torch.nn.functional.one_hot(
            torch.tensor([i]), 10).float())
        cmd = runner.step(_depth(), i * 0.2)
        assert cmd.action_index == i and small.contains(cmd.velocity)
        limit = {"forward": 0.05, "yaw": 0.1, "climb": 0.02, "descend": 0.02}[cmd.action_name.split("_")[0]]
        expect = 0.0 if i == 3 else limit  # non-finite -> 0
        assert max(abs(cmd.vx), abs(cmd.wz), abs(cmd.vz)) == expect
        assert all(abs(v) <= 1.0 for v in cmd.twist.as_tuple())


def test_inference_exception_hovers_then_lands_after_max_faults(runner, monkeypatch):
    assert runner.step(_depth(), 0.0).status == "ok"

    def boom(x):
        raise RuntimeError("CUDA fell off")

    monkeypatch.setattr(runner.net, "forward", boom)
    for k in range(1, 5):
        cmd = runner.step(_depth(), k * 0.2)
        assert (cmd.status, cmd.reason, cmd.action_index) == ("hover", "inference_error", -1)
        assert cmd.twist == Twist() and "CUDA fell off" in cmd.detail
    cmd = runner.step(_depth(), 1.0)
    assert (cmd.status, cmd.reason) == ("land", "max_faults")
    monkeypatch.undo()  # the network works again, but land is latched
    assert runner.step(_depth(), 1.2).status == "land"
    assert runner.tick(1.3).status == "land"
    runner.reset()
    assert runner.step(_depth(), 2.0).status == "ok"


@pytest.mark.parametrize("frame, why", [
    (np.full((H, W + 1), 3.0, np.float32), "shape"),
    (np.full((1, H, W), 3.0, np.float32), "shape"),
    (np.where(np.eye(H, W, dtype=bool), np.nan, 3.0).astype(np.float32), "non-finite"),
    (np.full((H, W), np.inf, np.float32), "non-finite"),
    (np.full((H, W), 1e300), "non-finite"),  # float64 that overflows float32
    (np.full((H, W), 3 + 1j), "dtype"),
    (np.full((H, W), "3.0"), "dtype"),
    (np.full((H, W), None, dtype=object), "dtype"),
    ([[3.0] * W] * H, "numpy array"),
    (None, "numpy array"),
], ids=["wide", "3d", "nan", "inf", "overflow", "complex", "str", "object", "list", "none"])
def test_malformed_frame_is_dropped_and_never_reaches_the_network(runner, monkeypatch, frame, why):
    calls = _spy_forward(monkeypatch, runner)
    runner.step(_depth(1.0), 0.0)
    history = list(runner.history)
    cmd = runner.step(frame, 0.2)
    assert (cmd.status, cmd.reason) == ("hover", "malformed_frame") and why in cmd.detail
    assert cmd.velocity == Velocity() and runner.dropped_frames == 1 and len(calls) == 1
    assert all(torch.equal(a, b) for a, b in zip(runner.history, history))
    assert runner.step(_depth(2.0), 0.4).status == "ok" and len(calls) == 2


def test_int_and_float64_frames_are_accepted(runner):
    assert runner.step(np.full((H, W), 3, np.int32), 0.0).status == "ok"
    assert runner.step(np.full((H, W), 3.0, np.float64), 0.2).status == "ok"
    assert runner.step(torch.full((H, W), 3.0), 0.4).status == "ok"
    assert runner.dropped_frames == 0


def test_fault_count_rises_per_fault_and_falls_per_flown_frame(runner):
    bad = np.full((H, W), np.nan, np.float32)
    for k in range(4):
        assert runner.step(bad, k * 0.2).status == "hover"
    assert runner.faults == 4 and runner.step(_depth(), 0.8).status == "ok" and runner.faults == 3
    assert runner.step(_depth(), 1.0).status == "ok" and runner.faults == 2
    statuses = [runner.step(bad, 1.2 + k * 0.2).status for k in range(5)]
    assert statuses == ["hover"] * 2 + ["land"] * 3
    assert runner.dropped_frames == 7  # the frames after land are not even inspected


def test_alternating_bad_and_good_frames_land(runner):
    """4 bad frames, 1 good, repeated: the count climbs by 3 per cycle and lands; 1 bad in 2 flies on."""
    bad = np.full((H, W), np.nan, np.float32)
    statuses = []
    for k in range(25):
        cmd = runner.step(_depth(seed=k) if k % 5 == 4 else bad, 0.2 * k)
        statuses.append(cmd.status)
        if cmd.status == "land":
            break
    assert statuses == ["hover"] * 4 + ["ok"] + ["hover", "land"]
    # one bad frame in two flies on: the count never passes 1
    runner.reset()
    for k in range(40):
        assert runner.step(_depth(seed=k) if k % 2 else bad, 0.2 * k).status in ("ok", "hover")
    assert runner.faults <= 1 and not runner.landed


def test_a_reset_during_an_inference_discards_its_result(runner, monkeypatch):
    """The controller resets the runner at takeoff while a frame may be in inference (another thread)."""
    import threading
    import time

    real = runner.net.forward
    started = threading.Event()

    def slow(x):
        started.set()
        time.sleep(0.2)
        return real(x)

    monkeypatch.setattr(runner.net, "forward", slow)
    result = {}
    worker = threading.Thread(target=lambda: result.update(cmd=runner.step(_depth(), 0.0)))
    worker.start()
    assert started.wait(5.0)
    runner.reset(0.1)  # the settle ends: history cleared, watchdog armed
    worker.join(5.0)
    assert (result["cmd"].status, result["cmd"].reason) == ("hover", "superseded")
    assert len(runner.history) == 0
    monkeypatch.undo()
    assert runner.step(_depth(), 0.3).status == "ok" and runner._busy_since is None


@pytest.mark.parametrize("frame, why", [
    (np.zeros((H, W), np.float32), "0% of the pixels"),
    (np.full((H, W), -1.0, np.float32), "outside the limits"),
    (np.full((H, W), 3e38, np.float32), "outside the limits"),
    (np.where(np.arange(W) < W // 2 + 2, 0.05, 3.0).astype(np.float32) * np.ones((H, 1), np.float32),
     "of the pixels at or beyond 0.1 m"),
], ids=["zeros", "negative", "huge", "mostly_too_near"])
def test_frames_outside_the_depth_range_are_refused(runner, monkeypatch, frame, why):
    calls = _spy_forward(monkeypatch, runner)
    cmd = runner.step(frame, 0.0)
    assert (cmd.status, cmd.reason) == ("hover", "depth_range") and why in cmd.detail and calls == []
    near = np.full((H, W), 0.1, np.float32)  # every pixel at the lower bound still flies
    assert runner.step(near, 0.2).status == "ok"


@pytest.mark.parametrize("stamp", [1e300, -1.0, 2.0 ** 32, float("inf")])
def test_a_stamp_outside_ros_time_is_refused(runner, stamp):
    runner.step(_depth(), 1.0)
    cmd = runner.step(_depth(), stamp)
    assert (cmd.status, cmd.reason) == ("hover", "bad_stamp") and runner.faults == 1
    assert runner.step(_depth(), 1.2).status == "ok"  # the bad stamp did not become the reference


def test_out_of_order_stamp_is_dropped(runner):
    runner.step(_depth(), 1.0)
    cmd = runner.step(_depth(), 0.95)  # within clock_tolerance: a late frame, not a clock step
    assert (cmd.status, cmd.reason) == ("hover", "out_of_order") and runner.dropped_frames == 1
    assert runner.step(_depth(), float("nan")).reason == "bad_stamp"


def test_a_clock_stepping_backwards_hovers_counts_once_and_recovers(runner):
    """-10 s: one fault, hover, then the frames fly again; neither due() nor tick() freezes on the old time."""
    t = 100.0
    for k in range(5):
        assert runner.step(_depth(seed=k), t + 0.2 * k).status == "ok"
    t = 100.8 - 10.0 + 0.2  # the clock steps back by 10 s
    assert runner.tick(t) is not None
    cmd = runner.last_command
    assert (cmd.status, cmd.reason) == ("hover", "clock_backwards") and runner.faults == 1
    assert runner.tick(t + 0.05).status == "hover"  # no valid frame in the new time base yet
    assert runner.due(t + 0.1)
    flown = [runner.step(_depth(seed=k), t + 0.1 + 0.2 * k).status for k in range(4)]
    assert flown == ["ok"] * 4 and runner.tick(t + 0.75) is None
    # a frame stamped back in time is the step itself: due, counted, then the new time base
    assert runner.due(t - 20.0)
    cmd = runner.step(_depth(), t - 20.0)
    assert (cmd.status, cmd.reason) == ("hover", "clock_backwards")
    assert runner.step(_depth(), t - 19.8).status == "ok" and runner.stats.clock_steps == 2


def test_slow_inference_does_not_block_the_watchdog(runner, monkeypatch):
    """A 1 s inference: tick() answers at once, hovers after inference_timeout, and the late result is dropped."""
    import threading
    import time

    assert runner.step(_depth(), 0.0).status == "ok"
    real = runner.net.forward
    started = threading.Event()

    def slow(x):
        started.set()
        time.sleep(1.0)
        return real(x)

    monkeypatch.setattr(runner.net, "forward", slow)
    result = {}
    worker = threading.Thread(target=lambda: result.update(cmd=runner.step(_depth(seed=1), 0.2)))
    worker.start()
    assert started.wait(5.0)
    t0 = time.monotonic()
    assert runner.tick(0.25) is None  # a fresh frame, inference still within its budget
    assert time.monotonic() - t0 < 0.1  # not blocked by the inference
    time.sleep(runner.inference_timeout + 0.05)
    cmd = runner.tick(0.5)
    assert (cmd.status, cmd.reason) == ("hover", "inference_timeout") and runner.faults == 1
    assert runner.tick(0.55).reason == "inference_timeout" and runner.faults == 1  # counted once
    worker.join(5.0)
    assert (result["cmd"].status, result["cmd"].reason) == ("hover", "inference_timeout")
    assert runner.faults == 1 and runner.stats.inference_timeouts == 1
    monkeypatch.undo()
    assert runner.step(_depth(seed=2), 0.6).status == "ok"


def test_stale_frames_hover_then_land(runner):
    assert (runner.tick(0.0).status, runner.tick(0.0).reason) == ("hover", "waiting") and runner.faults == 0
    assert runner.step(_depth(), 10.0).status == "ok"
    assert runner.tick(10.3) is None and runner.tick(10.5) is None  # age <= frame_timeout
    cmd = runner.tick(10.51)
    assert (cmd.status, cmd.reason, cmd.velocity, cmd.twist) == ("hover", "stale", Velocity(), Twist())
    assert runner.faults == 1
    for _ in range(20):  # ticking often within one period counts once
        assert runner.tick(10.7).status == "hover"
    assert runner.faults == 1
    assert runner.tick(12.2).status == "hover" and runner.faults == 4  # floor(2.2 / 0.5) periods
    assert runner.tick(12.6).status == "land"  # 5 periods = 2.5 s without frames
    assert runner.step(_depth(), 12.7).status == "land"


def test_frame_history_pads_like_catframes_and_resets_after_a_gap(runner):
    frames = [_depth(1.0 + k) for k in range(8)]
    img = [runner._preprocess(f) for f in frames]
    runner.step(frames[0], 0.0)
    assert all(torch.equal(runner.last_input[t], img[0]) for t in range(T))  # "same" padding
    runner.step(frames[1], 0.2)
    runner.step(frames[2], 0.4)
    expect = [img[0]] * 4 + [img[1], img[2]]
    assert all(torch.equal(a, b) for a, b in zip(runner.last_input, expect))
    for k in range(3, 7):
        runner.step(frames[k], 0.2 * k)
    assert all(torch.equal(a, b) for a, b in zip(runner.last_input, img[1:7]))  # newest last
    runner.step(frames[7], 1.2 + 0.51)  # gap > frame_timeout: history restarts from the new frame
    assert all(torch.equal(runner.last_input[t], img[7]) for t in range(T))
    assert runner.stats.history_resets == 1


def test_preprocessing_matches_the_training_pipeline(runner):
    from torchrl.envs.utils import step_mdp

    from vertinav.envs import make_env

    env = make_env({"sim": {"map": "map_a"}})
    env.set_seed(0)
    td = env.reset()
    for k in range(8):
        runner.step(td["depth"].numpy(), 0.2 * k)
        assert torch.equal(runner.last_input, td["pixels"]), f"step {k}"
        td = step_mdp(env.rand_step(td))
        if td["done"].any():
            break
    env.close()


def test_due_thins_a_fast_camera_to_the_control_rate(runner):
    assert runner.control_period == pytest.approx(0.2)
    used = []
    for k in range(31):  # 1 s of a 30 Hz camera
        t = k / 30
        if runner.due(t):
            runner.step(_depth(), t)
            used.append(k)
    assert used == [0, 6, 12, 18, 24, 30]
    # a dropped frame uses up its period too: faults accrue at most at the control rate
    runner.reset()
    assert runner.step(np.full((H, W), np.nan, np.float32), 0.0).reason == "malformed_frame"
    assert not runner.due(1 / 30) and runner.due(0.2)


def test_runner_input_shape_resizes_like_depth_to_image(ckpt):
    big = PolicyRunner(ckpt, input_shape=(72, 96))
    assert big.step(np.full((72, 96), 3.0, np.float32), 0.0).status == "ok"
    assert big.last_input.shape == (T, H, W)
    assert big.step(_depth(), 0.2).reason == "malformed_frame"


# ------------------------------------------------------------ depth estimation
@pytest.fixture
def onnx_ok():
    pytest.importorskip("onnx", reason="onnx (pip install onnx) builds the test depth model")
    pytest.importorskip("onnxruntime", reason="onnxruntime (pip install onnxruntime) runs the depth model")


def _onnx_model(path, channels=3, size=(32, 40), gain=2.5):
    """input [1, C, H, W] float -> output [1, H, W] = gain * mean over channels."""
    import onnx
    from onnx import TensorProto, helper

    x = helper.make_tensor_value_info("rgb", TensorProto.FLOAT, [1, channels, *size])
    y = helper.make_tensor_value_info("inverse_depth", TensorProto.FLOAT, [1, *size])
    k = helper.make_tensor("k", TensorProto.FLOAT, [], [gain])
    graph = helper.make_graph([helper.make_node("ReduceMean", ["rgb"], ["m"], axes=[1], keepdims=0),
                               helper.make_node("Mul", ["m", "k"], ["inverse_depth"])], "tiny", [x], [y], [k])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def test_onnx_estimator_numbers(workdir, onnx_ok):
    from vertinav.deploy.depth_estimation import OnnxDepthEstimator

    model = _onnx_model(workdir / "tiny.onnx")
    est = OnnxDepthEstimator(model, input_size=(32, 40), scale=0.5, shift=0.0, mean=(0, 0, 0), std=(1, 1, 1))
    rgb = np.empty((32, 40, 3), np.uint8)
    rgb[...] = (51, 102, 153)  # /255 = 0.2, 0.4, 0.6 -> mean 0.4 -> out 1.0 -> depth 1 / (0.5 * 1.0) = 2 m
    depth = est(rgb)
    assert depth.shape == (32, 40) and depth.dtype == np.float32
    np.testing.assert_allclose(depth, 2.0, rtol=1e-6)
    # ImageNet normalisation, per pixel, at the model's resolution: compare with numpy
    est = OnnxDepthEstimator(model, input_size=(32, 40), scale=0.8, shift=0.3, max_depth=6.0)
    rgb = np.random.default_rng(0).integers(0, 256, (32, 40, 3), dtype=np.uint8)
    x = (rgb / 255.0 - np.array([0.485, 0.456, 0.406])) / np.array([0.229, 0.224, 0.225])
    expect = np.clip(1.0 / np.maximum(0.8 * 2.5 * x.mean(-1) + 0.3, 1 / 6.0), 0.1, 6.0)
    np.testing.assert_allclose(est(rgb), expect, rtol=1e-5)
    # other image sizes come back at their own size, or at output_size
    assert est(np.zeros((480, 856, 3), np.uint8)).shape == (480, 856)
    assert OnnxDepthEstimator(model, input_size=(32, 40), output_size=(H, W))(rgb).shape == (H, W)


def test_rgb_to_depth_transform_end_to_end(workdir, onnx_ok):
    from tensordict import TensorDict
    from torchrl.data import Bounded, Composite

    from vertinav.deploy.depth_estimation import OnnxDepthEstimator, RGBToDepth

    est = OnnxDepthEstimator(_onnx_model(workdir / "tiny.onnx"), input_size=(32, 40), scale=0.5,
                             mean=(0, 0, 0), std=(1, 1, 1))
    t = RGBToDepth(est, out_size=(H, W))
    rgb = torch.zeros(2, 64, 80, 3, dtype=torch.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 51, 102, 153
    td = t(TensorDict({"rgb": rgb}, batch_size=[2]))
    assert td["depth"].shape == (2, H, W) and td["depth"].dtype == torch.float32
    torch.testing.assert_close(td["depth"], torch.full((2, H, W), 2.0), rtol=1e-5, atol=1e-5)
    spec = t.transform_observation_spec(Composite(rgb=Bounded(0, 255, (64, 80, 3), dtype=torch.uint8)))
    assert spec["depth"].shape == (H, W) and spec["depth"].dtype == torch.float32
    # the estimate feeds the policy runner as a depth frame
    assert t.estimate(rgb[0].numpy()).shape == (H, W)
    with pytest.raises(ValueError, match=r"\[H, W, 3\]"):
        t.estimate(np.zeros((64, 80), np.uint8))
    # any callable is an estimator
    const = RGBToDepth(lambda img: np.full(img.shape[:2], 4.0, np.float32))
    assert float(const(TensorDict({"rgb": rgb[0]}, []))["depth"].mean()) == 4.0


def test_onnx_estimator_clear_errors(workdir, onnx_ok):
    from vertinav.deploy.depth_estimation import OnnxDepthEstimator

    missing = workdir / "nope.onnx"
    with pytest.raises(FileNotFoundError, match=r"nope\.onnx.*\[1, 3, 256, 256\]"):
        OnnxDepthEstimator(missing)
    one_channel = _onnx_model(workdir / "gray.onnx", channels=1)
    with pytest.raises(ValueError, match=r"gray\.onnx.*1 channel\(s\), not 3.*expected float32 \[1, 3, 32, 40\]"):
        OnnxDepthEstimator(one_channel, input_size=(32, 40))
    with pytest.raises(ValueError, match=r"tiny\.onnx.*height 32 but input_size gives 256"):
        OnnxDepthEstimator(_onnx_model(workdir / "tiny.onnx"))
    junk = workdir / "junk.onnx"
    junk.write_bytes(b"not a model")
    with pytest.raises(ValueError, match=r"junk\.onnx is not a loadable ONNX model"):
        OnnxDepthEstimator(junk, input_size=(32, 40))


def test_fit_inverse_depth_recovers_scale_and_shift():
    from vertinav.deploy.depth_estimation import fit_inverse_depth, inverse_to_metric

    d = np.array([0.5, 1.0, 2.0, 4.0])
    out = (1 / d - 0.05) / 0.3  # a model with scale 0.3, shift 0.05
    scale, shift = fit_inverse_depth(out, d)
    assert (scale, shift) == pytest.approx((0.3, 0.05))
    np.testing.assert_allclose(inverse_to_metric(out, scale, shift, 0.1, 6.0), d, rtol=1e-5)


# ------------------------------------------------------------------ recordings
def test_mcap_round_trip_of_a_simulated_flight(flight):
    path, data = flight
    back = read_flight(path)
    n = len(data["depth"])
    assert n >= 10 and data["depth"].shape == (n, H, W) and len(set(data["action"].tolist())) >= 2
    for key, value in data.items():
        if isinstance(value, np.ndarray):
            assert back[key].dtype == value.dtype and back[key].shape == value.shape, key
            np.testing.assert_array_equal(back[key], value, err_msg=key)
    assert back["metadata"]["envelope"] == PAPER_ENVELOPE.as_dict()
    assert back["metadata"]["frame_timeout"] == 0.5 and not back["truncated"]
    np.testing.assert_allclose(back["depth_stamps"], 0.2 * np.arange(n), atol=1e-12)
    assert set(back["status"].tolist()) == {"ok:"}
    # the simulator's channels, in the same format
    assert data["reward_terms"] and back["reward_terms"].keys() == data["reward_terms"].keys()
    for k, v in data["reward_terms"].items():
        np.testing.assert_array_equal(back["reward_terms"][k], v, err_msg=k)
    assert back["lidar"].shape == (n, 5) and back["metadata"]["zone_names"][0] == "high_speed"


def test_recorded_message_types_are_ros_compatible(flight):
    from mcap.reader import make_reader

    with open(flight[0], "rb") as f:
        summary = make_reader(f).get_summary()
    types = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    terms = {t for t in types if t.startswith("/vertinav/reward/")}
    assert terms and all(types[t] == "std_msgs/Float64" for t in terms)
    assert {t: v for t, v in types.items() if t not in terms} == {
        "/vertinav/depth": "sensor_msgs/Image", "/vertinav/pose": "geometry_msgs/PoseStamped",
        "/bebop/cmd_vel": "geometry_msgs/Twist", "/vertinav/command": "geometry_msgs/Twist",
        "/vertinav/action": "std_msgs/Int32", "/vertinav/status": "std_msgs/String",
        "/vertinav/reward": "std_msgs/Float64", "/vertinav/zone": "std_msgs/Int32",
        **{f"/vertinav/lidar/{k}": "sensor_msgs/Range" for k in ("d1", "min_x2", "min_x3", "up", "down")}}
    from vertinav.deploy.recording import message_class

    # MD5 sums of the ROS 1 definitions (what rosbag and rospy check; tests/ros/ compares with ROS's own)
    assert message_class("geometry_msgs/Twist")._md5sum == "9f195f881246fdfa2798d1d3eebca84a"
    assert message_class("sensor_msgs/Image")._md5sum == "060021388200f6f0f447d0fcd9c64743"
    assert message_class("sensor_msgs/Range")._md5sum == "c005c34273dc426c67a020a87bc24148"
    assert message_class("std_msgs/Float64")._md5sum == "fdb28210bfa9d7c91146260178d9a584"


def test_truncated_and_foreign_files_give_clear_errors(flight, workdir, ckpt):
    data = flight[0].read_bytes()
    cut = workdir / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(ValueError, match=r"cut\.mcap is truncated"):
        read_flight(cut)
    text = workdir / "notes.mcap"
    text.write_text("flight notes, not a recording\n")
    with pytest.raises(ValueError, match=r"notes\.mcap is not an MCAP recording"):
        read_flight(text)
    with pytest.raises(ValueError, match=r"checkpoint\.pt is not an MCAP recording"):
        read_flight(ckpt)
    corrupt = workdir / "corrupt.mcap"
    corrupt.write_bytes(data[:200] + bytes(len(data) - 400) + data[-200:])
    with pytest.raises(ValueError, match=r"corrupt\.mcap"):
        read_flight(corrupt)
    with pytest.raises(FileNotFoundError, match=r"absent\.mcap"):
        read_flight(workdir / "absent.mcap")
    from mcap.writer import Writer

    other = workdir / "other.mcap"
    with open(other, "wb") as f:
        w = Writer(f)
        w.start()
        ch = w.register_channel("/chatter", "json", w.register_schema("msg", "jsonschema", b"{}"))
        w.add_message(ch, 0, b"{}", 0)
        w.finish()
    with pytest.raises(ValueError, match=r"other\.mcap holds none of the flight topics.*/chatter"):
        read_flight(other)


def test_truncated_recording_recovers_complete_chunks(workdir, ros1_ok):
    path = workdir / "crash.mcap"
    with FlightRecorder(path, chunk_size=8192) as rec:
        for k in range(40):
            rec.write_depth(0.2 * k, _depth(seed=k))
            rec.write_twist(0.2 * k, Twist(0.1, 0.0, 0.0, 0.0))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    got = read_flight(path, allow_truncated=True)
    assert got["truncated"] and 5 <= len(got["depth"]) < 40
    for k, frame in enumerate(got["depth"]):
        np.testing.assert_array_equal(frame, _depth(seed=k))


# ---------------------------------------------------------------------- replay
def _replay_module():
    return load_script("recipes/replay.py")


def test_replay_writes_csv_and_plot_and_reproduces_the_flight(flight, ckpt, workdir, capsys):
    path, data = flight
    out = workdir / "replay"
    res = _replay_module().main([f"recording={path}", f"checkpoint={ckpt}", f"out={out}"])
    rows = list(csv.DictReader(open(out / "commands.csv")))
    assert len(rows) == len(data["depth"]) and res["agreement"] == 1.0
    assert [int(r["action_index"]) for r in rows] == data["action"].tolist()
    assert [float(r["linear_x"]) for r in rows] == pytest.approx(data["twist"][:, 0].tolist(), abs=1e-6)
    assert float(rows[0]["rec_vx"]) == pytest.approx(float(rows[0]["vx"]), abs=1e-6)
    png = out / "commands.png"
    assert png.stat().st_size > 5000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert capsys.readouterr().out.strip().splitlines()[-1] == f"replay_commands={len(rows)} agreement=1.0000"


def test_replay_compares_a_frame_with_its_own_decision_not_a_watchdog_hover_at_its_stamp(flight, ckpt, workdir):
    """Under a simulated clock the node's watchdog can hover at a frame's own stamp (an inference that overran
    inference_timeout): the frame is compared with its decision, and a decision that differs still counts."""
    path, _ = flight
    got = read_flight(path)
    stamps = got["depth_stamps"]
    acts = dict(zip(got["action_stamps_ns"].tolist(), got["action"].tolist()))
    vels = dict(zip(got["command_stamps_ns"].tolist(), got["command"].tolist()))
    ns = np.round(np.asarray(stamps) * 1e9).astype(np.int64)

    def rewrite(name, action_at_5, hover_at_5):
        """The flight again, frame 5's decision as ``action_at_5``, then (``hover_at_5``) a watchdog hover at its stamp."""
        out = workdir / name
        with FlightRecorder(out) as rec:
            for k, (t, n) in enumerate(zip(stamps, ns.tolist())):
                rec.write_depth(float(t), got["depth"][k])
                if n in acts:
                    rec.write_velocity(float(t), *vels[n])
                    rec.write_action(float(t), action_at_5(acts[n]) if k == 5 else acts[n])
                if k == 5 and hover_at_5:
                    rec.write_velocity(float(t), 0.0, 0.0, 0.0)
                    rec.write_action(float(t), -1, "hover", "inference_timeout")
        return out

    moved = rewrite("hover_at_a_frame.mcap", lambda a: a, hover_at_5=True)
    res = _replay_module().main([f"recording={moved}", f"checkpoint={ckpt}", f"out={workdir / 'hover_replay'}",
                                 "plot=false"])
    frames = [r for r in res["rows"] if r["source"] == "frame"]
    five = next(r for r in frames if r["stamp"] == pytest.approx(float(stamps[5])))
    assert five["rec_action"] == acts[int(ns[5])] == five["action_index"]
    assert five["rec_vx"] == pytest.approx(vels[int(ns[5])][0])
    assert res["agreement"] == 1.0
    # a recorded decision that is not the policy's is still a disagreement
    wrong = rewrite("a_wrong_decision.mcap", lambda a: (a + 1) % 10, hover_at_5=False)
    res = _replay_module().main([f"recording={wrong}", f"checkpoint={ckpt}", f"out={workdir / 'wrong_replay'}",
                                 "plot=false"])
    decided = [r for r in res["rows"] if r["source"] == "frame" and r["rec_action"] != ""]
    assert res["agreement"] == pytest.approx((len(decided) - 1) / len(decided))


def test_replay_respects_timestamps(workdir, ckpt, ros1_ok):
    path = workdir / "gappy.mcap"
    # a 1.4 s gap (hover, history restarts), a frame 0.1 s after the last (not due at 5 Hz), a 3.1 s gap (land)
    stamps = [0.0, 0.2, 0.4, 0.6, 2.0, 2.2, 2.4, 2.5, 5.5]
    with FlightRecorder(path) as rec:
        for k, t in enumerate(stamps):
            rec.write_depth(t, _depth(seed=k))
    out = workdir / "gappy_replay"
    res = _replay_module().main([f"recording={path}", f"checkpoint={ckpt}", f"out={out}", "plot=false"])
    rows = res["rows"]
    frames = [(r["stamp"], r["status"]) for r in rows if r["source"] == "frame"]
    assert frames == [(t, "ok") for t in stamps[:7]] + [(5.5, "land")]
    watchdog = [(r["stamp"], r["status"], r["reason"]) for r in rows if r["source"] == "watchdog"]
    assert watchdog and {w[1] for w in watchdog} == {"hover", "land"}
    assert all(1.1 - 1e-6 < t < 2.0 or 2.9 - 1e-6 < t < 5.5 for t, _, _ in watchdog)  # only when stale
    first_land = min(t for t, status, _ in watchdog if status == "land")
    assert first_land == pytest.approx(2.4 + 2.5, abs=0.11)  # 5 x frame_timeout without frames
    assert res["runner"].stats.history_resets == 1 and math.isnan(res["agreement"])
    assert (out / "commands.csv").exists() and not (out / "commands.png").exists()


def test_a_recording_with_refused_frames_reads_and_replays(ckpt, workdir, ros1_ok):
    """Frames the runner refused (another size, zeros) are recorded apart and replayed in their place."""
    path = workdir / "refused.mcap"
    drone = _FakeDrone()
    runner = PolicyRunner(ckpt)
    ctl = drone.controller(runner, recorder=FlightRecorder(path), takeoff_settle=0.0)
    _fly(ctl)
    odd = {3: np.full((40, 40), 2.0, np.float32), 4: np.full((40, 40), 2.0, np.float32),
           6: np.zeros((H, W), np.float32)}
    for k in range(10):
        ctl.on_frame(odd.get(k, _depth(seed=k)), 0.2 * k)
    ctl.shutdown()
    got = read_flight(path)
    assert got["depth"].shape == (7, H, W) and [r.shape for r in got["rejected"]] == [(40, 40), (40, 40), (H, W)]
    np.testing.assert_allclose(got["rejected_stamps"], [0.6, 0.8, 1.2])
    res = _replay_module().main([f"recording={path}", f"checkpoint={ckpt}", f"out={workdir / 'refused_replay'}",
                                 "plot=false"])
    frames = [(round(r["stamp"], 3), r["status"], r["reason"]) for r in res["rows"] if r["source"] == "frame"]
    assert frames[3:7] == [(0.6, "hover", "malformed_frame"), (0.8, "hover", "malformed_frame"),
                           (1.0, "ok", ""), (1.2, "hover", "depth_range")]
    assert res["agreement"] == 1.0  # the replayed decisions are the flown ones, faults included
    # a file from another writer whose depth topic changes size reads too: the odd frames join "rejected"
    mixed = workdir / "mixed.mcap"
    with FlightRecorder(mixed) as rec:
        for k in range(5):
            rec.write_depth(0.2 * k, _depth(seed=k) if k != 2 else np.ones((40, 40), np.float32))
    got = read_flight(mixed)
    assert got["depth"].shape == (4, H, W) and [r.shape for r in got["rejected"]] == [(40, 40)]


def test_replay_reads_an_evaluation_trial(ckpt, workdir):
    """An evaluation trial (the simulator's recording, same format) replays: frames, recorded commands."""
    from vertinav.envs.simulator import parse_actions
    from vertinav.eval.trial_recorder import TrialRecorder

    actions = parse_actions(DEFAULT_ACTIONS)
    steps = [{"time": 0.2 * (k + 1), "depth": _depth(seed=k), "pose": np.array([k * 0.1, 0, 1.2, 0], np.float32),
              "action": k % 10, "reward": 0.1 * k, "terms": {"high_speed": 0.1 * k}, "zone": 0,
              "lidar": np.array([1.0, np.inf, 2.0, 1.5, 1.2], np.float32)} for k in range(12)]
    path = workdir / "trial.mcap"
    TrialRecorder(workdir / "trial", 1, "map_a", actions, video=False).write(path, steps, 0)
    res = _replay_module().main([f"recording={path}", f"checkpoint={ckpt}", f"out={workdir / 'trial_replay'}",
                                 "plot=false"])
    frames = [r for r in res["rows"] if r["source"] == "frame"]
    assert len(frames) == 12 and all(r["status"] == "ok" for r in frames)
    assert [r["rec_action"] for r in frames] == [k % 10 for k in range(12)]
    assert [r["rec_vx"] for r in frames] == [actions[k % 10].vx for k in range(12)]  # /vertinav/command


# ------------------------------------------------------------- the ROS node's logic
class _FakeDrone:
    def __init__(self):
        self.twists, self.events = [], []
        self.mono = 0.0  # the controller's monotonic clock: follows the times the test passes
        self.logs = []

    def controller(self, runner, follow_clock=True, **kwargs) -> FlightController:
        ctl = FlightController(runner, self.twist, self.takeoff, self.land, log=kwargs.pop("log", self.logs.append),
                               monotonic=lambda: self.mono, **kwargs)
        for name in ("on_frame", "on_timer", "on_fault", "engage") if follow_clock else ():
            real = getattr(ctl, name)

            def timed(*args, real=real, name=name):
                self.mono = args[1] if name == "on_frame" else args[0]
                return real(*args)

            setattr(ctl, name, timed)
        return ctl

    def twist(self, t):
        self.twists.append(t)

    def takeoff(self):
        self.events.append("takeoff")

    def land(self):
        self.events.append("land")


def test_flight_controller_takeoff_fly_watchdog_and_land(runner, workdir):
    drone = _FakeDrone()
    rec = FlightRecorder(workdir / "node.mcap") if HAVE_MCAP_ROS1 else None
    ctl = drone.controller(runner, recorder=rec, takeoff_settle=1.0)
    ctl.on_frame(_depth(), 0.0)  # idle: processed, nothing sent
    assert drone.twists == [] and drone.events == []
    ctl.engage(1.0)
    assert drone.events == ["takeoff"] and ctl.state == TAKING_OFF
    ctl.on_frame(_depth(), 1.5)
    ctl.on_timer(1.6)
    assert drone.twists == []  # settling
    ctl.on_timer(2.05)
    assert ctl.state == FLYING
    cmd = ctl.on_frame(_depth(seed=1), 2.1)
    assert cmd.status == "ok" and drone.twists[-1] == cmd.twist
    ctl.on_timer(2.15)  # keep-alive: the same command again (bebop's cmd_vel_timeout is 0.2 s)
    assert drone.twists[-1] == cmd.twist and len(drone.twists) >= 2
    ctl.on_timer(2.7)  # 0.6 s without a frame: hover
    assert drone.twists[-1] == Twist()
    ctl.on_timer(4.7)  # 2.6 s: land, once
    assert drone.events == ["takeoff", "land"] and ctl.state == LANDED
    ctl.on_timer(5.0)
    ctl.on_frame(_depth(), 5.1)
    assert drone.events == ["takeoff", "land"]
    ctl.shutdown()
    if rec is not None:  # the node's recording: the frames it saw and every command, up to land
        got = read_flight(workdir / "node.mcap")
        assert len(got["depth"]) == 3 and got["status"][-1] == "land:max_faults"


def test_flight_controller_estimator_failure_and_shutdown(runner):
    drone = _FakeDrone()

    def broken(rgb):
        raise RuntimeError("model exploded")

    ctl = drone.controller(runner, estimator=broken, takeoff_settle=0.0)
    ctl.engage(0.0)
    ctl.on_timer(0.0)
    cmd = ctl.on_frame(np.zeros((480, 856, 3), np.uint8), 0.1)
    assert (cmd.status, cmd.reason) == ("hover", "depth_estimation") and drone.twists[-1] == Twist()
    ctl.shutdown()
    assert drone.events == ["takeoff", "land"]


def _fly(ctl, t0=0.0):
    ctl.engage(t0)
    ctl.on_timer(t0 + ctl.takeoff_settle)
    assert ctl.state == FLYING


def test_undecodable_frames_are_thinned_before_they_count(runner):
    """30 Hz of undecodable frames: one fault per control period; 5 of them in 0.13 s only hover."""
    drone = _FakeDrone()
    ctl = drone.controller(runner, takeoff_settle=0.0)
    _fly(ctl)
    t = 0.0
    for k in range(3):  # 0.1 s of good frames
        t = k / 30
        ctl.on_frame(_depth(seed=k), t)
    faults = [ctl.on_fault(t + (k + 1) / 30, "malformed_frame", "unsupported image encoding 'yuv422'")
              for k in range(5)]  # 5 bad messages in 0.13 s
    assert sum(f is not None for f in faults) == 1 and ctl.state == FLYING and runner.faults == 1
    t += 5 / 30
    landed_at = None
    for k in range(1, 60):  # sustained: lands at the 5th due bad frame
        ctl.on_fault(t + k / 30, "malformed_frame", "yuv422")
        if ctl.state == LANDED:
            landed_at = k / 30
            break
    assert landed_at is not None and 0.5 < landed_at <= 1.0 and drone.events == ["takeoff", "land"]


def test_no_frames_after_takeoff_lands_after_the_timeout(runner):
    drone = _FakeDrone()
    ctl = drone.controller(runner, takeoff_settle=5.0)
    ctl.engage(0.0)
    t, landed_at = 0.0, None
    while t < 20.0:
        t = round(t + 0.05, 2)
        ctl.on_timer(t)
        if ctl.state == LANDED:
            landed_at = t
            break
    # the watchdog starts at the end of the settle (5 s): 5 periods of 0.5 s without a frame
    assert landed_at == pytest.approx(5.0 + 2.5, abs=0.06) and drone.events == ["takeoff", "land"]
    assert set(drone.twists) == {Twist()}


@pytest.mark.parametrize("jump", [-10.0, +10.0])
def test_a_ros_clock_step_changes_no_decision_and_only_restamps(runner, jump):
    """ROS time steps against the monotonic clock: no hover, no fault, no frozen command; it is logged once.

    The commands go on at 5 Hz on the monotonic clock; those returned after the step carry the new ROS time.
    """
    drone = _FakeDrone()
    ctl = drone.controller(runner, follow_clock=False, takeoff_settle=0.0)
    drone.mono = 100.0
    _fly(ctl, 100.0)
    got = []
    for k in range(1, 61):  # 2 s of a 30 Hz camera and a watchdog call per frame; the clock steps at 1 s
        drone.mono = 100.0 + k / 30
        now = drone.mono + (jump if k > 30 else 0.0)
        n = len(drone.twists)
        got.append((k, now, ctl.on_frame(_depth(seed=k), now), drone.twists[n:]))
        n = len(drone.twists)
        timer = ctl.on_timer(now)
        assert timer is None and len(drone.twists) == n + 1 and drone.twists[-1] == ctl.last_command.twist, k
        assert drone.twists[-1] != Twist(), k  # the watchdog re-sends the latest command: no freeze, no hover
    assert ctl.state == FLYING and drone.events == ["takeoff"] and runner.faults == 0
    assert runner.stats.clock_steps == 0 and ctl.clock_steps == 1
    assert [line for line in drone.logs if "ROS clock stepped" in line] == [
        f"vertinav: the ROS clock stepped {jump:+.3f} s against the monotonic clock (1 steps so far); "
        f"it only stamps, flight timing is monotonic"]
    decided = [(k, now, c, sent) for k, now, c, sent in got if c is not None]
    assert [c.status for _, _, c, _ in decided] == ["ok"] * 10  # every 6th frame of 60, across the step
    assert [k for k, _, _, _ in decided] == list(range(1, 61, 6))
    assert all(sent == [c.twist] for _, _, c, sent in decided)  # each sent at once
    assert all(c.stamp == now for _, now, c, _ in decided)  # stamped with ROS time, before and after the step


def test_a_twist_scale_beyond_the_envelope_is_refused(ckpt):
    with pytest.raises(ValueError, match=r"forward_fast: cmd_vel linear_x = 20 exceeds the envelope's "
                                         r"max_twist_linear_x = 0.25 with twist scale max_linear = 0.01"):
        PolicyRunner(ckpt, twist_scale={"max_linear": 0.01})
    with pytest.raises(ValueError, match=r"max_twist_angular_z must be a fraction in \[0, 1\]"):
        SafetyEnvelope(max_twist_angular_z=1.5)
    # the clamp on the normalised command, whatever produced it
    env = SafetyEnvelope(max_twist_linear_x=0.1)
    assert env.clamp_twist(Twist(1.0, 0.5, -1.0, float("nan"))) == Twist(0.1, 0.0, -0.25, 0.0)
    runner = PolicyRunner(ckpt, envelope={"max_twist_linear_x": 0.2, "max_twist_linear_z": 0.2,
                                          "max_twist_angular_z": 0.2})
    for i in range(10):
        runner.actions[i] = EnvelopeAction(runner.actions[i].name, vx=5.0, wz=5.0, vz=5.0)
        t = runner._make(0.0, "ok", index=i).twist
        assert max(abs(t.linear_x), abs(t.linear_z), abs(t.angular_z)) <= 0.2


def test_ros_node_imports_without_ros_and_decodes_images():
    import subprocess

    # neither the library nor the node module imports ROS (checked in a fresh interpreter: tests/ros imports it)
    probe = ("import importlib.util, sys; import vertinav.deploy, vertinav.deploy.controller, vertinav.deploy.recording; "
             f"spec = importlib.util.spec_from_file_location('n', {str(ROOT / 'ros' / 'vertinav_bebop_node.py')!r}); "
             "spec.loader.exec_module(importlib.util.module_from_spec(spec)); print('rospy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "False", out.stderr
    spec = importlib.util.spec_from_file_location("vertinav_bebop_node", ROOT / "ros" / "vertinav_bebop_node.py")
    node = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(node)
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)

    def msg(arr, enc):
        return SimpleNamespace(height=arr.shape[0], width=arr.shape[1], step=arr.strides[0], encoding=enc,
                               is_bigendian=0, data=arr.tobytes())

    np.testing.assert_array_equal(node.image_msg_to_array(msg(rgb, "rgb8")), rgb)
    np.testing.assert_array_equal(node.image_msg_to_array(msg(rgb[..., ::-1].copy(), "bgr8")), rgb)
    depth = _depth(seed=3)
    np.testing.assert_array_equal(node.image_msg_to_array(msg(depth, "32FC1")), depth)
    with pytest.raises(ValueError, match="yuv422"):
        node.image_msg_to_array(msg(rgb, "yuv422"))


def test_latency_benchmark_runs():
    spec = importlib.util.spec_from_file_location("deploy_latency", ROOT / "benchmarks" / "deploy_latency.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    res = bench.main(["--frames", "30", "--warmup", "5"])
    assert res["median_ms"] > 0 and res["p99_ms"] >= res["median_ms"]
