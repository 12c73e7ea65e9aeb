"""The ray-cast depth camera and the five Lidars (paper Fig. 2), against known geometry.

A tiny rectangular circuit: centre line (0,0) -> (30,0) -> (30,12) -> (0,12), 3 m
wide, 3 m high. The inner faces of the corridor walls lie on the mitred side
lines, +-1.5 m from the centre line; along the first segment that is y = +-1.5,
and the outer wall of the second segment is x = 31.5.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from vertinav.envs import NavSimulator
from vertinav.envs.sensors import DepthCamera, Lidars
from vertinav.envs.world import build_world

HEIGHT, WIDTH = 3.0, 3.0
LOW_BAR_S, HIGH_BAR_S, PILLAR_S = 10.0, 20.0, 5.0
TINY = {
    "name": "tiny",
    "height": HEIGHT,
    "corridor": {"loop": [[0, 0], [30, 0], [30, 12], [0, 12]], "width": WIDTH},
    "obstacles": [
        {"type": "bar", "s": LOW_BAR_S, "z": 0.75, "thickness": 0.7},  # 0.4 .. 1.1 m, faces x = 9.9, 10.1
        {"type": "bar", "s": HIGH_BAR_S, "z": 1.9, "thickness": 0.8},  # 1.5 .. 2.3 m, faces x = 19.9, 20.1
        {"type": "pillar", "pos": [0.0, 6.0], "radius": 0.25},  # on the last segment, out of the way
    ],
    "starts": [{"s": 3.0, "z": 1.2}],
}
CAM = {"height": 12, "width": 16, "hfov_deg": 80.0, "vfov_deg": 50.0, "max_range": 6.0}
OFFSET = 0.12
INF = math.inf


@pytest.fixture(scope="module")
def sim():
    s = NavSimulator({"map": TINY, "camera": CAM, "start_noise": {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}})
    assert s.camera_offset == OFFSET
    s.reset(0)  # _observe() reads the episode counters
    return s


def _depth(sim, x, y, z, yaw):
    sim.set_pose(x, y, z, yaw)
    return sim._observe()["depth"]


def _lidar(sim, x, y, z, yaw):
    sim.set_pose(x, y, z, yaw)
    return sim.lidars.read(sim.model, sim.data, sim.data.qpos[:3].copy(), yaw, sim.drone_body)


# ------------------------------------------------------------------ depth camera


@pytest.mark.parametrize("pose, distance", [
    ((5.0, 0.0, 1.2, -math.pi / 2), 1.5 - OFFSET),  # facing the right wall (y = -1.5)
    ((5.0, 0.0, 1.2, math.pi / 2), 1.5 - OFFSET),  # facing the left wall (y = +1.5)
    ((5.0, 0.5, 1.2, math.pi / 2), 1.0 - OFFSET),
    ((5.0, -0.7, 1.4, -math.pi / 2), 0.8 - OFFSET),
    ((29.0, 6.0, 1.2, 0.0), 31.5 - 29.0 - OFFSET),  # the outer wall of the second segment
    ((30.0, 11.0, 1.0, 0.0), 1.5 - OFFSET),
], ids=["right", "left", "left-off-centre", "right-off-centre", "segment2-outer", "segment2-near-corner"])
def test_depth_flat_wall(sim, pose, distance):
    depth = _depth(sim, *pose)
    assert depth.shape == (CAM["height"], CAM["width"]) and depth.dtype == np.float32
    h, w = depth.shape
    centre = depth[h // 2 - 1: h // 2 + 1, w // 2 - 1: w // 2 + 1]
    np.testing.assert_allclose(centre, distance, atol=1e-3)
    # z-depth, not ray length: every pixel on the perpendicular wall has the same depth
    np.testing.assert_allclose(depth, distance, atol=1e-3)


def test_depth_sees_floor_and_ceiling_nearer_at_edges(sim):
    # facing the outer wall 2.38 m away but from low down: the bottom rows see the floor
    depth = _depth(sim, 29.0, 6.0, 0.5, 0.0)
    wall = 31.5 - 29.0 - OFFSET
    assert depth[-1].max() < wall - 0.1  # floor, nearer than the wall
    np.testing.assert_allclose(depth[0], wall, atol=1e-3)  # top rows: the wall
    # bottom row ray: elevation of the pixel centre below the axis
    v = (CAM["height"] - 0.5) / CAM["height"] * 2 - 1
    tan_el = v * math.tan(math.radians(CAM["vfov_deg"]) / 2)
    np.testing.assert_allclose(depth[-1], 0.5 / tan_el, rtol=1e-4)  # floor at z-depth z / tan(el)


def test_depth_max_range(sim):
    # looking down the 30 m first segment: nothing within 6 m on the axis
    depth = _depth(sim, 1.0, 0.0, 1.2, 0.0)
    h, w = depth.shape
    np.testing.assert_array_equal(depth[h // 2 - 1: h // 2 + 1, w // 2 - 1: w // 2 + 1], 6.0)
    assert depth.max() == 6.0
    assert depth.min() < 6.0  # the side walls at the image edges
    # side columns see the side walls at lateral 1.5 m: z-depth = 1.5 / tan(azimuth)
    u = (0.5) / CAM["width"] * 2 - 1
    tan_az = abs(u) * math.tan(math.radians(CAM["hfov_deg"]) / 2)
    np.testing.assert_allclose(depth[h // 2, 0], 1.5 / tan_az, rtol=1e-4)  # measured from the camera


def test_depth_deterministic(sim):
    a = _depth(sim, 8.5, 0.3, 1.2, 0.1)
    b = _depth(sim, 8.5, 0.3, 1.2, 0.1)
    np.testing.assert_array_equal(a, b)
    # and the bar ahead is in view (nearer than the walls straight ahead)
    assert a.min() < 2.0


def test_depth_camera_direct():
    """DepthCamera + build_world without the simulator."""
    from vertinav.envs.maps import load_map
    from vertinav.envs.quadrotor import QuadrotorParams

    model = build_world(load_map(TINY), QuadrotorParams())
    data = mujoco.MjData(model)
    drone = model.body("drone").id
    data.qpos[:7] = [5.0, 0.0, 1.2, 1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(model, data)
    cam = DepthCamera(8, 10, max_range=4.0)
    # origin 1 m from the left wall, looking at it
    depth = cam.render(model, data, np.array([5.0, 0.5, 1.2]), math.pi / 2, drone)
    np.testing.assert_allclose(depth, 1.0, atol=1e-3)
    # looking along the corridor: centre beyond range
    depth = cam.render(model, data, np.array([5.0, 0.0, 1.2]), 0.0, drone)
    assert depth[3:5, 4:6].min() == 4.0
    # the drone itself is excluded
    depth = cam.render(model, data, np.array([4.9, 0.0, 1.2]), 0.0, drone)
    assert depth[3:5, 4:6].min() == 4.0
    with pytest.raises(ValueError, match="resolution"):
        DepthCamera(0, 10)


# ------------------------------------------------------------------ Lidars


def test_lidar_ray_count():
    lid = Lidars()
    assert [s.stop - s.start for s in lid.slices] == [21, 20, 20, 7, 7]
    assert lid.nray == 75
    np.testing.assert_allclose(np.linalg.norm(lid.dirs_local, axis=1), 1.0)


@pytest.mark.parametrize("z", [0.6, 1.2, 1.9])
def test_lidar_up_down(sim, z):
    r = _lidar(sim, 5.0, 0.0, z, 0.0)
    assert r.down == pytest.approx(z, abs=0.01)  # L5: the floor
    assert r.up == pytest.approx(HEIGHT - z, abs=0.01)  # L4: the ceiling
    # as reported in the observation
    obs = sim._observe()
    np.testing.assert_allclose(obs["lidar"], r.as_array())
    assert obs["lidar"][4] == pytest.approx(z, abs=0.01)
    assert obs["lidar"][3] == pytest.approx(HEIGHT - z, abs=0.01)


def test_lidar_up_down_out_of_range(sim):
    # 0.2 m under the ceiling: the floor is 2.8 m down, within L5's 3 m
    r = _lidar(sim, 5.0, 0.0, 2.8, 0.0)
    assert r.up == pytest.approx(0.2, abs=0.01)
    assert r.down == pytest.approx(2.8, abs=0.01)


@pytest.mark.parametrize("pose, d1", [
    ((5.0, 0.0, 1.2, -math.pi / 2), 1.5),
    ((5.0, 0.0, 1.2, math.pi / 2), 1.5),
    ((5.0, 0.6, 1.2, math.pi / 2), 0.9),
    ((29.0, 6.0, 1.2, 0.0), 2.5),
])
def test_lidar_l1_wall_ahead(sim, pose, d1):
    r = _lidar(sim, *pose)
    assert r.d1 == pytest.approx(d1, abs=1e-4)


def test_lidar_open_corridor(sim):
    r = _lidar(sim, 1.0, 0.0, 1.2, 0.0)
    # L1: the +-30 deg rays reach the side walls at 1.5 / sin(30 deg) = 3 m
    assert r.d1 == pytest.approx(3.0, abs=1e-4)
    # the floor is 1.2 m down, within L3's 2.5 m reach, but L3 does not see it
    assert r.min_x3 == INF and r.min_x2 == INF
    assert np.all(np.isnan(r.points2)) and np.all(np.isnan(r.points3))
    assert r.points2.shape == r.points3.shape == (20, 3)
    # L1's hit points: the +-20 and +-30 deg rays reach the side walls (4.4 m and 3 m, within the 5 m
    # range), 1.5 m to either side, on all three elevations; the +-10 and 0 deg rays see nothing
    assert r.points1.shape == (21, 3)
    hit = ~np.isnan(r.points1[:, 0])
    assert hit.sum() == 12 and np.allclose(np.abs(r.points1[hit, 1]), 1.5, atol=0.01)


def test_lidar_low_bar_in_l3_only(sim):
    # just above the low bar's top (1.1 m), its front face x = 9.9 is 1.4 m ahead
    r = _lidar(sim, 8.5, 0.0, 1.3, 0.0)
    assert r.min_x3 == pytest.approx(1.4, abs=1e-4)
    assert r.min_x2 == INF
    hits = r.points3[~np.isnan(r.points3[:, 0])]
    assert len(hits) > 0
    assert np.all(hits[:, 2] <= 1.1 - 1.3 + 1e-6)  # all at or below the bar top
    assert np.all(hits[:, 0] >= 1.4 - 1e-6)


def test_lidar_low_bar_below_level_of_l1(sim):
    # at the start height 1.2 m the same bar shows in L3 too, and not in L2
    r = _lidar(sim, 8.5, 0.0, 1.2, 0.0)
    assert r.min_x3 == pytest.approx(1.4, abs=1e-4)
    assert r.min_x2 == INF


def test_lidar_high_bar_in_l2_only(sim):
    # below the high bar (bottom 1.5 m), its front face x = 19.9 is 1.4 m ahead
    r = _lidar(sim, 18.5, 0.0, 1.2, 0.0)
    assert r.min_x2 == pytest.approx(1.4, abs=1e-4)
    assert r.min_x3 == INF
    hits = r.points2[~np.isnan(r.points2[:, 0])]
    assert np.all(hits[:, 2] >= 1.5 - 1.2 - 1e-6)


def test_lidar_bar_overhead_and_underneath(sim):
    # right over the low bar: L5 reads the bar top, not the floor
    r = _lidar(sim, LOW_BAR_S, 0.0, 1.6, 0.0)
    assert r.down == pytest.approx(1.6 - 1.1, abs=0.01)
    # right under the high bar: L4 reads its underside
    r = _lidar(sim, HIGH_BAR_S, 0.0, 1.0, 0.0)
    assert r.up == pytest.approx(1.5 - 1.0, abs=0.01)


def test_lidar_wall_ahead_in_both_l2_and_l3(sim):
    # a flat wall: every elevation hits it at the same forward x (turning condition 2)
    r = _lidar(sim, 5.0, 0.0, 1.2, -math.pi / 2)
    assert r.min_x2 == pytest.approx(1.5, abs=1e-4)
    assert r.min_x3 == pytest.approx(1.5, abs=1e-4)


def test_lidar_yaw_rotates_with_heading(sim):
    a = _lidar(sim, 18.5, 0.0, 1.2, 0.0)
    b = _lidar(sim, 21.5, 0.0, 1.2, math.pi)  # from the other side, facing back (-x)
    assert b.min_x2 == pytest.approx(1.4, abs=1e-4)
    assert a.min_x3 == b.min_x3 == INF


def test_lidar_deterministic(sim):
    a = _lidar(sim, 8.7, 0.2, 1.25, 0.05)
    b = _lidar(sim, 8.7, 0.2, 1.25, 0.05)
    np.testing.assert_array_equal(a.as_array(), b.as_array())
    np.testing.assert_array_equal(a.ranges, b.ranges)


# ------------------------------------------------------------------ corridor corners


def _ray(sim, origin, direction):
    geomid = np.zeros(1, np.int32)
    dist = mujoco.mj_ray(sim.model, sim.data, np.asarray(origin, float), np.asarray(direction, float),
                         np.array([1, 0, 1, 0, 0, 0], np.uint8), 1, sim.drone_body, geomid)
    return dist, sim.model.geom(geomid[0]).name if geomid[0] >= 0 else None


def test_outer_corner_is_closed(sim):
    # the outer corner of the first turn, (31.5, -1.5): no gap between the two walls
    sim.set_pose(29.0, -0.5, 1.2, 0.0)
    for angle in np.radians([-60, -45, -30]):
        dist, name = _ray(sim, [29.0, -0.5, 1.2], [math.cos(angle), math.sin(angle), 0.0])
        assert name is not None and name.startswith("wall_") and dist < 4.0


def test_inner_corner_walls_on_side_lines(sim):
    sim.set_pose(5.0, 0.0, 1.2, 0.0)
    # along the first segment, up to the inner corner vertex (28.5, 1.5), the wall is at y = 1.5
    for x in (27.0, 28.2, 28.35, 28.45):
        dist, name = _ray(sim, [x, 0.5, 1.2], [0.0, 1.0, 0.0])
        assert 0.5 + dist == pytest.approx(1.5, abs=1e-6), (x, name)
    # past it, x in (28.5, 31.5) is the second segment's corridor: open towards +y
    dist, name = _ray(sim, [28.55, 0.5, 1.2], [0.0, 1.0, 0.0])
    assert 0.5 + dist > 10.0, (dist, name)


def test_hull_inside_corridor_near_inner_corner_is_free(sim):
    sim.set_pose(28.4, 1.25, 1.2, 0.0)  # hull spans y 1.085 .. 1.415 < 1.5, x 28.235 .. 28.565
    mujoco.mj_forward(sim.model, sim.data)
    assert sim.data.ncon == 0


def test_rgb_render_from_the_drone_camera():
    """RGB pictures through mujoco.Renderer (needs GL: MUJOCO_GL=egl headless, set by .ci/run)."""
    import os

    if os.environ.get("MUJOCO_GL") not in ("egl", "osmesa"):
        pytest.skip("set MUJOCO_GL=egl (or osmesa) for headless RGB rendering")
    from vertinav.envs import NavSimulator

    sim = NavSimulator({"start_noise": {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}})
    sim.reset(start_index=1)  # a low bar 2 m ahead fills the lower half of the view
    img = sim.render_rgb(60, 80)
    assert img.shape == (60, 80, 3) and img.dtype.name == "uint8"
    lower, upper = img[40:].astype(float), img[:15].astype(float)
    assert lower[..., 0].mean() > lower[..., 2].mean() + 40  # the red bar
    assert abs(upper[..., 0].mean() - upper[..., 2].mean()) < 30  # grey walls / ceiling
