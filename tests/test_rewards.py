"""Every reward equation of §IV-C (Eqs. 7-9 and the collision reward) and §IV-D (Eq. 10),
pinned with hand-built Lidar readings and hand-computed numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vertinav.envs.rewards import (
    ZONE_COLLISION,
    ZONE_DOWN,
    ZONE_HIGH_SPEED,
    ZONE_TURNING,
    ZONE_UP,
    BaselineReward,
    ProposedReward,
    make_reward,
)
from vertinav.envs.sensors import LidarReading

N23 = 20  # rays per L2 / L3 fan (5 azimuths x 4 elevations), like the default Lidars
INF = math.inf


def _points(hits) -> np.ndarray:
    """[N23, 3] heading-frame hit points: the given rows, nan rows for misses."""
    pts = np.full((N23, 3), np.nan)
    for i, p in enumerate(hits):
        pts[i] = p
    return pts


def reading(d1=INF, l2=(), l3=(), up=1.8, down=1.2, l1=None) -> LidarReading:
    """A LidarReading whose min_x2 / min_x3 match its L2 / L3 hit points (and d1 its L1 points, if given)."""
    p2, p3 = _points(l2), _points(l3)
    min_x2 = min((p[0] for p in l2), default=INF)
    min_x3 = min((p[0] for p in l3), default=INF)
    p1 = None
    if l1 is not None:
        p1 = np.full((21, 3), np.nan)
        p1[:len(l1)] = l1
        d1 = min((float(np.linalg.norm(p)) for p in l1), default=INF)
    return LidarReading(d1, min_x2, min_x3, up, down, p2, p3, np.full(71, INF), p1)


OPEN = reading(d1=3.0)  # nothing within 1.7 m: the high-speed zone
NEAR_WALL = reading(d1=1.2)  # a wall ahead, nothing above or below: turning zone


@pytest.fixture
def proposed():
    """The default proposed reward: Eqs. 7-9 with the clearance gating and cruise-altitude readings."""
    return make_reward("proposed")


def readings(**spec) -> ProposedReward:
    """The paper's reward with the named readings only (``name={params}``)."""
    return make_reward("proposed", {}, spec)


def _one_term(terms: dict, name: str, value: float):
    nonzero = {k: v for k, v in terms.items() if v != 0.0}
    assert nonzero == {name: pytest.approx(value)}, terms


# ------------------------------------------------------------------ Eq. 7


@pytest.mark.parametrize("vx, wz, vz, expected", [
    (0.8, 0.0, 0.0, 0.8),
    (0.4, 0.0, 0.0, 0.4),
    (0.0, 0.5, 0.0, -0.5),
    (0.0, -0.25, 0.0, -0.25),
    (0.0, 0.0, 0.4, -0.8),  # lambda = 2 (= beta)
    (0.0, 0.0, -0.2, -0.4),
    (0.5, -0.1, 0.1, 0.5 - 0.1 - 2 * 0.1),
])
def test_eq7_high_speed(proposed, vx, wz, vz, expected):
    assert proposed.high_speed(vx, wz, vz) == pytest.approx(expected)
    r, terms, zone = proposed(vx, wz, vz, OPEN, contact=False, n_yaw=1)
    assert zone == ZONE_HIGH_SPEED
    assert r == pytest.approx(expected)
    _one_term(terms, "high_speed", expected)


def test_eq7_lambda_weights_vertical_speed():
    r = make_reward("proposed", {"lam": 2.5})
    assert r.high_speed(0.8, 0.0, -0.4) == pytest.approx(0.8 - 2.5 * 0.4)
    assert r(0.0, 0.0, 0.4, OPEN, False, 0)[0] == pytest.approx(-1.0)


# ------------------------------------------------------------------ Eq. 8


@pytest.mark.parametrize("vx, wz, vz, n_yaw, expected", [
    (0.0, 0.5, 0.0, 1, 0.5),  # the first yaw gets its full |omega|
    (0.0, -0.5, 0.0, 1, 0.5),
    (0.0, 0.5, 0.0, 2, 0.5 * 0.9),  # alpha = 0.1
    (0.0, 0.25, 0.0, 4, 0.25 * 0.7),
    (0.0, 0.5, 0.0, 11, 0.0),  # 1 - 0.1 * 10 = 0
    (0.0, 0.5, 0.0, 21, -0.5),  # excessive yawing turns negative
    (0.8, 0.0, 0.0, 0, -0.8),  # moving forward towards the wall is penalised
    (0.0, 0.0, 0.4, 0, -0.8),  # lambda = 2
    (0.0, 0.0, -0.2, 0, -0.4),
])
def test_eq8_turning(proposed, vx, wz, vz, n_yaw, expected):
    assert proposed.turning(vx, wz, vz, n_yaw) == pytest.approx(expected)
    r, terms, zone = proposed(vx, wz, vz, NEAR_WALL, contact=False, n_yaw=n_yaw)
    assert zone == ZONE_TURNING
    assert r == pytest.approx(expected)
    if expected != 0.0:
        _one_term(terms, "turning", expected)
    else:
        assert all(v == 0.0 for v in terms.values())


def test_eq8_large_n_yaw_is_negative(proposed):
    assert proposed.turning(0.0, 0.5, 0.0, 50) == pytest.approx(0.5 * (1 - 0.1 * 49))
    assert proposed.turning(0.0, 0.5, 0.0, 50) < 0
    r = make_reward("proposed", {"alpha": 0.5})
    assert r.turning(0.0, 0.5, 0.0, 3) == pytest.approx(0.0)
    assert r.turning(0.0, 0.5, 0.0, 4) == pytest.approx(-0.25)


# ------------------------------------------------------------------ Eq. 9

LOWER = reading(d1=3.0, l3=[(1.0, 0.0, -0.3), (1.2, 0.2, -0.35)])  # obstacle below: min_x3 < min_x2 = inf
UPPER = reading(d1=3.0, l2=[(1.1, 0.0, 0.3)])  # obstacle above: min_x2 < min_x3 = inf
BOTH_LOWER_NEARER = reading(d1=3.0, l2=[(1.5, 0.0, 0.3)], l3=[(1.0, 0.0, -0.3)])
BOTH_UPPER_NEARER = reading(d1=3.0, l2=[(0.9, 0.0, 0.3)], l3=[(1.4, 0.0, -0.3)])


@pytest.mark.parametrize("lidar", [LOWER, BOTH_LOWER_NEARER], ids=["lower-only", "lower-nearer"])
@pytest.mark.parametrize("vx, wz, vz, expected", [
    (0.0, 0.0, 0.4, 2.0 * 0.4),  # climbing over a lower obstacle is rewarded, beta = 2
    (0.0, 0.0, 0.2, 0.4),
    (0.0, 0.0, -0.4, -0.8),  # descending onto it is penalised
    (0.8, 0.0, 0.0, -0.8),
    (0.0, 0.5, 0.0, -0.5),
])
def test_eq9_up(proposed, lidar, vx, wz, vz, expected):
    assert proposed.zone(lidar) == ZONE_UP
    assert proposed.up_down(vx, wz, vz, lower=True) == pytest.approx(expected)
    r, terms, zone = proposed(vx, wz, vz, lidar, contact=False, n_yaw=0)
    assert zone == ZONE_UP
    assert r == pytest.approx(expected)
    _one_term(terms, "up_down", expected)


@pytest.mark.parametrize("lidar", [UPPER, BOTH_UPPER_NEARER], ids=["upper-only", "upper-nearer"])
@pytest.mark.parametrize("vx, wz, vz, expected", [
    (0.0, 0.0, -0.4, 0.8),  # ducking under an upper obstacle is rewarded: -beta * v_z
    (0.0, 0.0, -0.2, 0.4),
    (0.0, 0.0, 0.4, -0.8),  # climbing into it is penalised
    (0.4, 0.0, 0.0, -0.4),
    (0.0, -0.25, 0.0, -0.25),
])
def test_eq9_down(proposed, lidar, vx, wz, vz, expected):
    assert proposed.zone(lidar) == ZONE_DOWN
    assert proposed.up_down(vx, wz, vz, lower=False) == pytest.approx(expected)
    r, terms, zone = proposed(vx, wz, vz, lidar, contact=False, n_yaw=0)
    assert zone == ZONE_DOWN
    assert r == pytest.approx(expected)
    _one_term(terms, "up_down", expected)


def test_eq9_beta_parameter():
    r = make_reward("proposed", {"beta": 3.0})
    assert r(0.0, 0.0, 0.4, LOWER, False, 0)[0] == pytest.approx(1.2)
    assert r(0.0, 0.0, -0.4, UPPER, False, 0)[0] == pytest.approx(1.2)


# ------------------------------------------------------------------ zones


def test_zone_turning_distance_boundary(proposed):
    assert proposed.zone(reading(d1=1.7)) == ZONE_HIGH_SPEED  # d1 >= 1.7
    assert proposed.zone(reading(d1=1.71)) == ZONE_HIGH_SPEED
    assert proposed.zone(reading(d1=INF)) == ZONE_HIGH_SPEED
    assert proposed.zone(reading(d1=1.69)) == ZONE_TURNING  # both min_x inf -> turning
    assert proposed.zone(reading(d1=0.9)) == ZONE_TURNING


def test_zone_equal_min_x_is_turning(proposed):
    # min_x2 ~ min_x3 within equal_tolerance (0.15 m): no way over or under
    same = reading(d1=1.2, l2=[(1.2, 0.0, 0.3)], l3=[(1.3, 0.0, -0.3)])
    assert proposed.zone(same) == ZONE_TURNING
    exact = reading(d1=1.2, l2=[(1.2, 0.0, 0.3)], l3=[(1.2, 0.1, -0.3)])
    assert proposed.zone(exact) == ZONE_TURNING
    # just outside the tolerance: lower nearer -> up, upper nearer -> down
    assert proposed.zone(reading(d1=1.2, l2=[(1.4, 0.0, 0.3)], l3=[(1.2, 0.0, -0.3)])) == ZONE_UP
    assert proposed.zone(reading(d1=1.2, l2=[(1.2, 0.0, 0.3)], l3=[(1.4, 0.0, -0.3)])) == ZONE_DOWN
    loose = make_reward("proposed", {"equal_tolerance": 0.3})
    assert loose.zone(reading(d1=1.2, l2=[(1.4, 0.0, 0.3)], l3=[(1.2, 0.0, -0.3)])) == ZONE_TURNING


def test_zone_near_l23_hit_leaves_high_speed_zone(proposed):
    # d1 sees nothing close, but an L3 hit 1.0 m ahead is nearer than 1.7 m
    lid = reading(d1=4.0, l3=[(1.0, 0.0, -0.2)])
    near, min_x2, min_x3 = proposed.zone_inputs(lid)
    assert near == pytest.approx(math.hypot(1.0, 0.2))
    assert min_x2 == INF and min_x3 == pytest.approx(1.0)
    assert proposed.zone(lid) == ZONE_UP
    # far L2/L3 hits do not
    assert proposed.zone(reading(d1=4.0, l3=[(2.0, 0.0, -0.2)])) == ZONE_HIGH_SPEED


def test_clearance_gating_vs_literal():
    clearance = readings(clearance_gating={})
    literal = readings()
    # margin = vertical_clearance 0.4 + hull_half_height 0.05 = 0.45 m
    # A ceiling-level beam 1.0 m above the flight level, 1.0 m ahead: the drone
    # passes under it with room to spare.
    high_beam = reading(d1=4.0, l2=[(1.0, 0.0, 1.0), (1.2, 0.3, 1.1)])
    assert literal.zone_inputs(high_beam) == (pytest.approx(math.sqrt(2.0)), pytest.approx(1.0), INF)
    assert literal.zone(high_beam) == ZONE_DOWN
    assert clearance.zone_inputs(high_beam) == (4.0, INF, INF)
    assert clearance.zone(high_beam) == ZONE_HIGH_SPEED
    assert literal(0.8, 0, 0, high_beam, False, 0)[0] == pytest.approx(-0.8)
    assert clearance(0.8, 0, 0, high_beam, False, 0)[0] == pytest.approx(0.8)
    # hits just inside the margin count for both
    in_margin = reading(d1=4.0, l2=[(1.0, 0.0, 0.44)])
    assert clearance.zone(in_margin) == literal.zone(in_margin) == ZONE_DOWN
    # a low hit 0.6 m below gated out, a bar top 0.3 m below kept: clearance sees
    # the nearer obstacle only through the kept point
    mixed = reading(d1=1.5, l2=[(1.0, 0.0, 0.3)], l3=[(0.8, 0.0, -0.6)])
    assert literal.zone(mixed) == ZONE_UP  # min_x3 0.8 < min_x2 1.0
    assert clearance.zone(mixed) == ZONE_DOWN  # L3 hit gated: min_x3 inf > min_x2


def test_clearance_gating_bad_values_rejected():
    with pytest.raises(ValueError, match="hull_half_height"):
        readings(clearance_gating={"hull_half_height": -0.1})
    with pytest.raises(ValueError, match="unknown parameter"):
        readings(clearance_gating={"margin": 0.5})


# ------------------------------------------------------------------ collision


@pytest.mark.parametrize("lidar, contact", [
    (reading(d1=0.79), False),
    (reading(d1=0.3), False),
    (reading(d1=3.0, up=0.39), False),
    (reading(d1=3.0, down=0.39), False),
    (reading(d1=3.0, down=0.05), False),
    (OPEN, True),
    (LOWER, True),
])
def test_collision_reward(proposed, lidar, contact):
    for vx, wz, vz in ((0.8, 0, 0), (0, 0.5, 0), (0, 0, 0.4)):
        r, terms, zone = proposed(vx, wz, vz, lidar, contact=contact, n_yaw=3)
        assert r == -1.0
        assert zone == ZONE_COLLISION
        _one_term(terms, "collision", -1.0)


def test_collision_thresholds_are_strict(proposed):
    assert not proposed.lidar_collision(reading(d1=0.8, up=0.4, down=0.4))
    assert proposed.lidar_collision(reading(d1=0.7999))
    assert proposed.lidar_collision(reading(d1=3.0, up=0.3999))
    assert proposed.lidar_collision(reading(d1=3.0, down=0.3999))
    assert not proposed.lidar_collision(reading(d1=INF, up=INF, down=INF))
    # 0.8 <= d1 < 1.7 is turning, not collision
    assert proposed(0.0, 0.5, 0.0, reading(d1=0.8), False, 1)[2] == ZONE_TURNING


def test_collision_reward_parameter():
    r = make_reward("proposed", {"collision_reward": -5.0, "collision_distance": 1.0})
    assert r(0.8, 0, 0, reading(d1=0.95), False, 0)[0] == -5.0


# ------------------------------------------------------------------ Eq. 10 baseline


@pytest.mark.parametrize("vx, wz, vz, expected, term", [
    (0.8, 0.0, 0.0, 0.8, "forward"),
    (0.4, 0.0, 0.0, 0.4, "forward"),
    (0.0, 0.5, 0.0, 0.6, "maneuver"),  # 1.2 * 0.5
    (0.0, -0.5, 0.0, 0.6, "maneuver"),
    (0.0, 0.25, 0.0, 0.3, "maneuver"),
    (0.0, 0.0, 0.4, 0.6, "maneuver"),  # 1.2 * 1.25 * 0.4
    (0.0, 0.0, -0.4, 0.6, "maneuver"),
    (0.0, 0.0, 0.2, 0.3, "maneuver"),
])
def test_eq10_baseline(vx, wz, vz, expected, term):
    base = BaselineReward()
    for lidar in (OPEN, reading(d1=0.1, up=0.1, down=0.1), LOWER):  # Lidar is ignored
        r, terms, zone = base(vx, wz, vz, lidar, contact=False, n_yaw=5)
        assert r == pytest.approx(expected)
        _one_term(terms, term, expected)
        assert not base.lidar_collision(lidar)


def test_eq10_hover_gives_zero():
    r, terms, _ = BaselineReward()(0.0, 0.0, 0.0, OPEN, False, 0)
    assert r == 0.0 and all(v == 0.0 for v in terms.values())


def test_eq10_contact():
    r, terms, zone = BaselineReward()(0.8, 0.0, 0.0, OPEN, contact=True, n_yaw=0)
    assert r == -10.0
    assert zone == ZONE_COLLISION
    _one_term(terms, "collision", -10.0)


def test_eq10_forward_cap_exceeds_maneuver_cap():
    # §IV-D: forward reward max 0.8 > maneuver max 0.6 with the default action caps
    base = BaselineReward()
    assert base(0.8, 0, 0, OPEN, False, 0)[0] > base(0, 0.5, 0, OPEN, False, 0)[0]
    assert base(0.8, 0, 0, OPEN, False, 0)[0] > base(0, 0, 0.4, OPEN, False, 0)[0]


# ------------------------------------------------------------------ make_reward


def test_make_reward():
    r = make_reward("proposed", {"beta": 3.0, "lam": 0.5})
    assert isinstance(r, ProposedReward)
    assert r.cfg.beta == 3.0 and r.cfg.lam == 0.5
    assert isinstance(make_reward("baseline"), BaselineReward)
    assert make_reward("baseline", {"collision_reward": -3.0}).cfg.collision_reward == -3.0


def test_make_reward_unknown_name():
    with pytest.raises(ValueError, match="'nope'") as err:
        make_reward("nope")
    assert "proposed" in str(err.value) and "baseline" in str(err.value)


def test_make_reward_unknown_param():
    with pytest.raises(ValueError, match="gamma_x"):
        make_reward("proposed", {"gamma_x": 1.0})
    with pytest.raises(ValueError, match="beta"):  # beta is not a baseline parameter
        make_reward("baseline", {"beta": 2.0})


def test_no_altitude_cycle_pays(proposed):
    """lambda = beta: climbing in the up zone earns exactly what descending in the clear costs."""
    cfg = proposed.cfg
    assert cfg.lam == cfg.beta
    for up, down in ((0.4, -0.4), (0.4, -0.2), (0.2, -0.4)):
        gain = proposed.up_down(0.0, 0.0, up, lower=True) / up  # reward per metre climbed
        cost = proposed.high_speed(0.0, 0.0, down) / abs(down)  # reward per metre descended
        assert gain + cost == pytest.approx(0.0)


# ------------------------------------------------------ cruise-altitude term


@pytest.mark.parametrize("lidar, zone, base", [
    (OPEN, ZONE_HIGH_SPEED, 0.8),  # Eq. 7 with v_x = 0.8
    (NEAR_WALL, ZONE_TURNING, -0.8),  # Eq. 8: flying at a wall costs v_x
])
def test_altitude_term_outside_the_up_down_zones(proposed, lidar, zone, base):
    mu = proposed.reading["cruise_altitude"].weight
    assert mu == 0.1  # the default (docs/interpretations.md)
    for z in (1.2, 1.9, 0.5):
        r, terms, got = proposed(0.8, 0.0, 0.0, lidar, contact=False, n_yaw=0, altitude=z)
        assert got == zone
        assert terms["altitude"] == pytest.approx(-mu * abs(z - 1.2))
        assert r == pytest.approx(base - mu * abs(z - 1.2))


@pytest.mark.parametrize("lidar", [LOWER, UPPER])
def test_altitude_term_not_in_up_down_zone(proposed, lidar):
    """The vertical manoeuvre of Eq. 9 is what leaves the cruise altitude: it is not charged."""
    r, terms, zone = proposed(0.0, 0.0, 0.4, lidar, contact=False, n_yaw=0, altitude=1.6)
    assert zone in (ZONE_UP, ZONE_DOWN)
    assert terms["altitude"] == 0.0
    assert r == pytest.approx(proposed.up_down(0.0, 0.0, 0.4, lower=zone == ZONE_UP))


def test_altitude_term_not_on_collision(proposed):
    r, terms, zone = proposed(0.8, 0.0, 0.0, OPEN, contact=True, n_yaw=0, altitude=2.5)
    assert (r, zone, terms["altitude"]) == (-1.0, ZONE_COLLISION, 0.0)


def test_altitude_term_disabled_or_without_altitude():
    literal = readings(clearance_gating={})
    r, terms, _ = literal(0.8, 0.0, 0.0, OPEN, contact=False, n_yaw=0, altitude=2.5)
    assert r == pytest.approx(0.8) and "altitude" not in terms and "altitude" not in literal.TERMS
    r, terms, _ = make_reward("proposed")(0.8, 0.0, 0.0, OPEN, contact=False, n_yaw=0)  # altitude unknown
    assert r == pytest.approx(0.8) and terms["altitude"] == 0.0
    heavy = readings(cruise_altitude={"altitude": 1.0, "weight": 2.0})
    assert heavy(0.0, 0.0, 0.0, OPEN, contact=False, n_yaw=0, altitude=1.5)[0] == pytest.approx(-1.0)


def test_altitude_term_makes_every_bob_cost(proposed):
    """Climb 0.6 m in the up zone, then descend back in the clear: with the altitude
    term the cycle loses (without it, lambda = beta makes it exactly zero-sum)."""
    step_z, total, z = 0.4 * 0.2, 0.0, 1.2
    for _ in range(8):  # climb_fast in front of a low bar
        total += proposed(0.0, 0.0, 0.4, LOWER, contact=False, n_yaw=0, altitude=z)[0]
        z += step_z
    for _ in range(8):  # descend_fast back, the bar no longer in the gated band
        total += proposed(0.0, 0.0, -0.4, OPEN, contact=False, n_yaw=0, altitude=z)[0]
        z -= step_z
    assert z == pytest.approx(1.2)
    assert total < 0.0


# ------------------------------------------------- what ends a run of yaws (n_yaw)


def test_count_yaws_literal():
    """yaw, yaw, climb, yaw, forward, yaw: any action without yaw ends the run (Eq. 8's n_yaw)."""
    r, n, got = make_reward("proposed"), 0, []
    for vx, wz in [(0.0, 0.5), (0.0, -0.25), (0.0, 0.0), (0.0, 0.5), (0.4, 0.0), (0.0, -0.5)]:
        n = r.count_yaws(n, vx, wz)
        got.append(n)
    assert got == [1, 2, 0, 1, 0, 1]


class _RewardSpy:
    """The real reward, recording the arguments the simulator gives it."""

    def __init__(self, real):
        self.real, self.calls = real, []

    def __getattr__(self, name):
        return getattr(self.real, name)

    def __call__(self, *args, **kw):
        self.calls.append((args, kw))
        return self.real(*args, **kw)


def test_simulator_counts_yaws_with_the_rewards_rule():
    from vertinav.envs.simulator import NavSimulator

    sim = NavSimulator({"camera": {"height": 12, "width": 16}, "terminate_on_lidar": False})
    sim.reward_fn = spy = _RewardSpy(sim.reward_fn)
    sim.reset(0)
    names = [a.name for a in sim.actions]
    for name in ("yaw_left_fast", "yaw_right_slow", "climb_slow", "yaw_left_fast", "forward_slow", "yaw_right_fast"):
        sim.step(names.index(name))
    assert [args[5] for args, _ in spy.calls] == [1, 2, 0, 1, 0, 1]  # the n_yaw argument
    assert all(kw["altitude"] > 0.5 for _, kw in spy.calls)


def test_removed_options_name_the_readings():
    """The flat options of the one-module reward give an error that points at reward_readings."""
    for old in ({"altitude_weight": 0.1}, {"zone_gating": "literal"}, {"turning_path_half_width": 0.5}):
        with pytest.raises(ValueError, match="reward_readings"):
            make_reward("proposed", old)
    with pytest.raises(ValueError, match="unknown reward reading"):
        make_reward("proposed", {}, {"reversal_penalty": {"weight": 1.0}})


# ------------------------------------------- off the flight level: a face is not a wall

# a flat face 1.2 m ahead, seen by both L2 and L3 (Turning condition 2), as a high bar
# looks from 2.2 m or a low bar from 0.7 m
FACE = reading(d1=1.2, l2=[(1.2, 0.0, 0.3)], l3=[(1.2, 0.0, -0.3)])


def test_off_level_face_literal_by_default(proposed):
    assert "face_toward_cruise" not in proposed.reading
    for z in (0.6, 1.2, 2.2, None):
        assert proposed.zone(FACE, z) == ZONE_TURNING


def test_off_level_face_toward_cruise_leads_back_to_the_flight_level():
    reward = readings(cruise_altitude={}, face_toward_cruise={"min_span_deg": None})
    band = reward.reading["face_toward_cruise"].band
    assert reward.zone(FACE, 2.2) == ZONE_DOWN  # above: Eq. 9's upper zone, descending pays
    assert reward.zone(FACE, 0.7) == ZONE_UP  # below: the lower zone, climbing pays
    assert reward.zone(FACE, 1.2 + 0.9 * band) == ZONE_TURNING  # within the band: Eq. 8
    assert reward.zone(FACE, 1.2 - 0.9 * band) == ZONE_TURNING
    assert reward.zone(FACE) == ZONE_TURNING  # no altitude: literal
    # nothing in L2/L3 (a pillar at the side of L1's wider fan) stays turning at any height
    assert reward.zone(NEAR_WALL, 2.2) == ZONE_TURNING
    # the reward follows the zone: at 2.2 m a descent earns +beta |v_z|, a yaw costs |omega|
    r, terms, zone = reward(0.0, 0.0, -0.4, FACE, contact=False, n_yaw=0, altitude=2.2)
    assert zone == ZONE_DOWN and r == pytest.approx(reward.cfg.beta * 0.4)
    _one_term(terms, "up_down", reward.cfg.beta * 0.4)
    r, _, _ = reward(0.0, 0.5, 0.0, FACE, contact=False, n_yaw=1, altitude=2.2)
    assert r == pytest.approx(-0.5)


def test_off_level_face_bobbing_is_not_paid():
    """Climbing out of the band and back in front of a face sums to at most zero: outside
    the band Eq. 9 charges the climb what it pays for the descent, inside Eq. 8 charges both."""
    reward = readings(cruise_altitude={}, face_toward_cruise={"min_span_deg": None})
    total, z = 0.0, 1.2
    for vz in [0.4] * 8 + [-0.4] * 8:
        total += reward(0.0, 0.0, vz, FACE, contact=False, n_yaw=0, altitude=z)[0]
        z += vz * 0.2
    assert total < -1.0


def test_off_level_face_bad_values_rejected():
    with pytest.raises(ValueError, match="needs the cruise_altitude reading"):
        readings(face_toward_cruise={})
    with pytest.raises(ValueError, match="band"):
        readings(cruise_altitude={}, face_toward_cruise={"band": 0.0})


def test_face_min_span_keeps_a_narrow_face_a_turning_zone():
    """With face_min_span_deg, only a face across the fans (a bar, a wall) leads back to the
    flight level; a pillar in mid-corridor fills a few azimuths and stays Eq. 8's turning zone."""
    reward = readings(cruise_altitude={}, face_toward_cruise={"min_span_deg": 36.0})
    span = reward.reading["face_toward_cruise"].face_span_deg
    def at(az_deg, z):
        a = math.radians(az_deg)
        return (1.2, 1.2 * math.tan(a), z)
    wide = reading(d1=1.2, l2=[at(a, 0.3) for a in (-20, -10, 0, 10, 20)], l3=[at(a, -0.3) for a in (-20, 0, 20)])
    narrow = reading(d1=1.2, l2=[at(a, 0.3) for a in (-10, 0, 10)], l3=[at(a, -0.3) for a in (-10, 0, 10)])
    assert span(reward, wide) == pytest.approx(40.0)
    assert span(reward, narrow) == pytest.approx(20.0)
    assert span(reward, NEAR_WALL) == 0.0
    assert reward.zone(wide, 2.2) == ZONE_DOWN
    assert reward.zone(narrow, 2.2) == ZONE_TURNING
    any_face = readings(cruise_altitude={}, face_toward_cruise={"min_span_deg": None})
    assert any_face.zone(narrow, 2.2) == ZONE_DOWN
    with pytest.raises(ValueError, match="min_span_deg"):
        readings(cruise_altitude={}, face_toward_cruise={"min_span_deg": 0.0})


# ------------------------------------------------------------------ swept-path zones (ours)


def _ray(az_deg, dist, z=0.0):
    a = math.radians(az_deg)
    return (dist * math.cos(a), dist * math.sin(a), z)


def test_swept_path_literal_by_default(proposed):
    """A wall 0.6 m to the side, hit by L1's 30 deg ray at 1.2 m: the turning zone, literally."""
    beside = reading(l1=[_ray(30, 1.2)])
    assert beside.d1 == pytest.approx(1.2)
    assert proposed.zone(beside) == ZONE_TURNING


def test_swept_path_ignores_hits_beside_the_path():
    """swept_path: only hits within the swept path decide the zone; a pillar dead
    ahead still does, and the collision rule (d1 < 0.8 m, any ray) is unchanged."""
    reward = make_reward("proposed", {}, {"clearance_gating": {}, "cruise_altitude": {}, "swept_path": {"half_width": 0.5}})
    wall_beside = [_ray(30, 1.2)]  # lateral 0.6 m
    assert reward.zone(reading(l1=wall_beside)) == ZONE_HIGH_SPEED
    assert reward.zone(reading(l1=wall_beside + [_ray(0, 1.5)])) == ZONE_TURNING
    assert reward.ahead_distance(reading(l1=wall_beside + [_ray(0, 1.5)])) == pytest.approx(1.5)
    # the same wall in L2 and L3 (Turning condition 2 under the literal reading) is beside the path too
    side = reading(l1=wall_beside, l2=[_ray(20, 1.6, 0.3)], l3=[_ray(20, 1.6, -0.3)])
    assert make_reward("proposed").zone(side) == ZONE_TURNING
    assert reward.zone(side) == ZONE_HIGH_SPEED
    # a low bar ahead, in L3 only, is still the up zone
    bar = reading(l1=wall_beside, l3=[_ray(0, 1.2, -0.3)])
    assert reward.zone(bar) == ZONE_UP
    r, terms, zone = reward(0.5, 0.0, 0.0, reading(l1=[_ray(30, 0.7)]), contact=False, n_yaw=0)
    assert zone == ZONE_COLLISION and r == -1.0


def test_swept_path_needs_the_l1_points_and_a_positive_width():
    reward = make_reward("proposed", {}, {"clearance_gating": {}, "cruise_altitude": {}, "swept_path": {"half_width": 0.5}})
    with pytest.raises(ValueError, match="points1"):
        reward.zone(NEAR_WALL)
    with pytest.raises(ValueError, match="half_width"):
        readings(swept_path={"half_width": 0.0})
