"""The in-flight air disturbance (vertinav/envs/disturbance.py) and its wiring."""

import math

import numpy as np
import pytest

from vertinav.envs.disturbance import AirDisturbance
from vertinav.envs.simulator import NavSimulator

PUSH = {"force_std": 0.05, "time_constant": 1.0}
YAW_LEFT_SLOW = 4  # DEFAULT_ACTIONS index: yaws in place, so any displacement is the push's


def fly(disturbance, seed, actions, start=0):
    sim = NavSimulator({"map": "map_a", "disturbance": disturbance, "max_steps": 10_000, "terminate_on_lidar": False})
    sim.seed(seed)
    poses = [sim.reset(start)["pose"].copy()]
    for a in actions:
        poses.append(sim.step(a)["pose"].copy())
    return np.array(poses)


def test_ou_force_has_the_configured_std_and_correlation_time():
    d = AirDisturbance(force_std=0.2, time_constant=0.5)
    d.seed(0)
    d.reset()
    f = d.forces(200_000, 0.01)  # 2000 s at 100 Hz: ~4000 correlation times
    assert f.std(axis=0) == pytest.approx([0.2] * 3, rel=0.05)
    lag = 50  # 0.5 s = one time constant
    corr = [np.corrcoef(f[:-lag, i], f[lag:, i])[0, 1] for i in range(3)]
    assert corr == pytest.approx([math.exp(-1)] * 3, abs=0.05)
    # the three axes are independent
    assert abs(np.corrcoef(f[:, 0], f[:, 1])[0, 1]) < 0.05


def test_zero_force_changes_nothing():
    actions = [0, 0, 2, 6, 0, 7, 3, 0] * 4
    off = fly(None, 3, actions)
    zero = fly({"force_std": 0.0, "time_constant": 1.0}, 3, actions)
    np.testing.assert_array_equal(off, zero)


def test_push_moves_a_drone_yawing_in_place_and_the_controller_holds_it():
    still = fly(None, 0, [YAW_LEFT_SLOW] * 25)
    assert np.abs(still[:, :3] - still[0, :3]).max() < 1e-6  # deterministic and in place without it
    drifts = [np.linalg.norm(fly(PUSH, s, [YAW_LEFT_SLOW] * 25)[-1, :3] - still[0, :3]) for s in range(4)]
    assert min(drifts) > 0.01  # the push is felt...
    assert max(drifts) < 0.5  # ...and the velocity controller keeps it to a draft's drift


def test_same_seed_same_flight_other_seed_other_flight_same_start():
    actions = [0, 0, 2, 0, 6, 0] * 5
    a, b, c = fly(PUSH, 7, actions), fly(PUSH, 7, actions), fly(PUSH, 8, actions)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3
    # the push draws from its own stream: the seeded start pose is the one without it
    np.testing.assert_array_equal(a[0], fly(None, 7, [])[0])


@pytest.mark.parametrize("bad, message", [
    ({"force_std": 0.05}, "missing"),
    ({"force_std": 0.05, "time_constant": 1.0, "gust": 2}, "unknown"),
    ({"force_std": -0.1, "time_constant": 1.0}, "force_std must be >= 0"),
    ({"force_std": 0.05, "time_constant": 0.0}, "time_constant must be > 0"),
    ({"force_std": "strong", "time_constant": 1.0}, "finite number"),
    (0.05, "expected null or"),
])
def test_malformed_disturbance_is_a_clear_error(bad, message):
    with pytest.raises(ValueError, match=message):
        NavSimulator({"map": "map_a", "disturbance": bad})


def test_kinematic_point_cannot_be_disturbed():
    with pytest.raises(ValueError, match="dynamics 'quadrotor'"):
        NavSimulator({"map": "map_a", "dynamics": "kinematic", "disturbance": PUSH})


def test_unrolled_blocks_equal_the_plain_recursion():
    d = AirDisturbance(force_std=0.2, time_constant=0.5)
    d.seed(3)
    d.reset()
    f = d.force.copy()
    out = np.vstack([d.forces(20, 0.01), d.forces(150, 0.01), d.forces(1, 0.01)])  # 150 > BLOCK
    rng = np.random.default_rng([3, 0xD157])
    rng.standard_normal(3)  # the reset's draw
    decay = math.exp(-0.01 / 0.5)
    kick = 0.2 * math.sqrt(1 - decay * decay)
    ref = []
    for n in (20, 64, 64, 22, 1):  # the blocks draw in this order
        for xi in rng.standard_normal((n, 3)):
            f = f * decay + kick * xi
            ref.append(f)
    np.testing.assert_allclose(out, np.array(ref), rtol=0, atol=1e-12)
