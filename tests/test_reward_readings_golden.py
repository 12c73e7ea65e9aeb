"""The reward split into the paper and named readings gives the same per-term values as before it.

``tests/data/reward_golden.npz`` holds 1264 Lidar readings (1096 from flights in the training
maze and on maps A and C, 168 hand-built faces at several distances and altitudes), six
commands, with and without contact, and the total, zone and every term that the single-module
reward (vertinav/envs/rewards.py, commit fbf9df7) returned for five parameter sets. Each set is
rebuilt here from the paper's parameters and named readings.
"""

from pathlib import Path

import numpy as np
import pytest

from vertinav.envs.rewards import make_reward
from vertinav.envs.sensors import LidarReading

GOLDEN = Path(__file__).parent / "data" / "reward_golden.npz"

# old flat parameters -> readings (the old default was clearance gating + cruise altitude 1.2 m at 0.1)
CASES = {
    "paper": {},
    "proposed": {"clearance_gating": {}, "cruise_altitude": {"weight": 0.1}},
    "combined": {"clearance_gating": {}, "cruise_altitude": {}, "swept_path": {"half_width": 0.5},
                 "face_toward_cruise": {"min_span_deg": 36}},
    "combined_anyspan": {"clearance_gating": {}, "cruise_altitude": {}, "swept_path": {"half_width": 0.5},
                         "face_toward_cruise": {"min_span_deg": None}},
    "swept_only": {"swept_path": {"half_width": 0.5}},
}
OLD_TERMS = {"proposed": ("high_speed", "turning", "up_down", "altitude", "collision"),
             "baseline": ("forward", "maneuver", "collision")}


@pytest.fixture(scope="module")
def golden():
    data = np.load(GOLDEN)
    readings = []
    for i in range(len(data["d1"])):
        pts = [data[k][i] for k in ("points1", "points2", "points3")]
        # all-nan rows are misses (or padding to the longest fan): neither counts in a reward
        readings.append(LidarReading(float(data["d1"][i]), float(data["min_x2"][i]), float(data["min_x3"][i]),
                                     float(data["up"][i]), float(data["down"][i]), pts[1], pts[2], np.zeros(1),
                                     pts[0]))
    return data, readings


def _flown(reward, data, readings):
    out = np.zeros((len(readings), len(data["actions"]), 2, 2 + len(OLD_TERMS[
        "baseline" if "forward" in reward.TERMS else "proposed"])))
    old_terms = OLD_TERMS["baseline" if "forward" in reward.TERMS else "proposed"]
    for i, r in enumerate(readings):
        for j, (vx, wz, vz) in enumerate(data["actions"]):
            for c, contact in enumerate([False, True]):
                total, terms, zone = reward(float(vx), float(wz), float(vz), r, contact, 3,
                                            altitude=float(data["altitude"][i]))
                assert set(terms) <= set(old_terms)
                out[i, j, c] = [total, zone] + [terms.get(t, 0.0) for t in old_terms]
    return out


@pytest.mark.parametrize("case", sorted(CASES))
def test_proposed_reward_per_term_values_unchanged_by_the_split(golden, case):
    data, readings = golden
    got = _flown(make_reward("proposed", {}, CASES[case]), data, readings)
    want = data["expected_" + case]
    zones = np.bincount(want[:, 0, 0, 1].astype(int), minlength=5)
    assert np.all(zones > 0), f"the golden set should visit every zone, got {zones}"
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_baseline_reward_unchanged_by_the_split(golden):
    data, readings = golden
    np.testing.assert_allclose(_flown(make_reward("baseline", {}, {}), data, readings), data["expected_baseline"],
                               rtol=0, atol=1e-12)


def test_the_readings_change_the_zones_of_the_golden_set(golden):
    """The cases are not all the same reward: each pair of sets differs somewhere."""
    data, _ = golden
    names = sorted(CASES)
    for a in names:
        for b in names:
            if a < b:
                assert not np.array_equal(data["expected_" + a], data["expected_" + b]), (a, b)
