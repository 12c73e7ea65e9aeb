"""The shipped maps (paper §V-A, Figs. 3-4), procedural maps and map pictures."""

from __future__ import annotations

import hashlib
import math

import mujoco
import numpy as np
import pytest

from vertinav.envs import NavSimulator, available_maps, load_map
from vertinav.envs.config import DEFAULT_ACTIONS
from vertinav.envs.mapviz import save_map_picture
from vertinav.envs.maps import DRONE_HALF_HEIGHT, DRONE_RADIUS, WALL_THICKNESS, Obstacle, parse_map
from vertinav.envs.procedural import generate_map
from vertinav.envs.quadrotor import QuadrotorParams
from vertinav.envs.world import build_world

SHIPPED = ["map_a", "map_b", "map_c", "train"]
HOVER = len(DEFAULT_ACTIONS)  # index of the zero action appended below
ACTIONS = DEFAULT_ACTIONS + [{"name": "hover"}]
NO_NOISE = {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}


def _kinds(m):
    out = {}
    for ob in m.obstacles:
        out[ob.kind] = out.get(ob.kind, 0) + 1
    return out


def _sim(map_name):
    return NavSimulator({"map": map_name, "actions": ACTIONS, "start_noise": NO_NOISE})


@pytest.fixture(scope="module")
def maps():
    return {name: load_map(name) for name in SHIPPED}


def test_available_maps():
    assert set(SHIPPED) <= set(available_maps())


def test_train_map(maps):
    m = maps["train"]
    assert m.name == "train"
    assert len(m.starts) == 10  # paper Fig. 3: 10 red dots
    kinds = _kinds(m)
    # every obstacle kind of §V-A: cylinders, planar walls, pillars, humans, bars
    for kind in ("pillar", "cylinder", "column", "panel", "human", "bar"):
        assert kinds.get(kind, 0) >= 1, kind
    bars = [ob for ob in m.obstacles if ob.kind == "bar"]
    low = [b for b in bars if b.params["z"] < m.height / 2]   # climb over
    high = [b for b in bars if b.params["z"] > m.height / 2]  # duck under
    assert low and high and len(low) + len(high) == len(bars)
    # §V-A: some starts right in front of the horizontal bars
    bar_s = [m.corridor.project(b.xy)[0] for b in bars]
    in_front = []
    for st in m.starts:
        s, d = m.corridor.project(st[:2])
        ahead = [bs - s for bs in bar_s if 0.0 < bs - s <= 2.5]
        if ahead:
            in_front.append(min(ahead))
            # facing along the corridor, towards the bar
            _, heading = m.corridor.point(s)
            assert math.cos(st[3] - heading) > 0.99
    assert len(in_front) >= 4, in_front
    assert all(1.5 <= a <= 2.5 for a in in_front)


def test_test_maps_contents(maps):
    a, b, c = (_kinds(maps[n]) for n in ("map_a", "map_b", "map_c"))
    # Test map A: pillars and horizontal bars, no humans
    assert a.get("pillar", 0) > 0 and a.get("bar", 0) > 0
    assert a.get("human", 0) == 0
    assert set(a) == {"pillar", "bar"}
    # map B: map A plus humans
    assert b.get("human", 0) > 0
    assert b["pillar"] == a["pillar"] and b["bar"] == a["bar"]
    # map C: more bars and more humans than map B
    assert c["bar"] > b["bar"]
    assert c["human"] > b["human"]
    # A's obstacles all appear in B (same positions)
    pos_a = {(ob.kind, round(ob.xy[0], 3), round(ob.xy[1], 3)) for ob in maps["map_a"].obstacles}
    pos_b = {(ob.kind, round(ob.xy[0], 3), round(ob.xy[1], 3)) for ob in maps["map_b"].obstacles}
    assert pos_a <= pos_b


def test_bar_heights(maps):
    """Every bar blocks level flight at the 1.2 m start height and leaves a way over or under it."""
    for m in maps.values():
        for ob in m.obstacles:
            if ob.kind != "bar":
                continue
            bottom = ob.params["z"] - ob.params["thickness"] / 2
            top = ob.params["z"] + ob.params["thickness"] / 2
            assert 0.0 <= bottom < top <= m.height
            assert bottom < 1.2 < top
            # room above (climb) or below (duck) for the hull plus the 0.4 m clearance on both sides
            assert (m.height - top >= 2 * 0.4 + 0.09) or (bottom >= 2 * 0.4 + 0.09)


HULL_HEIGHT = 2 * QuadrotorParams().body_size[2]


@pytest.mark.parametrize("name", SHIPPED + ["procedural:80001", "procedural:90002", "procedural:5"])
def test_every_bar_leaves_exactly_one_passage(name):
    """A low bar can only be climbed over and a high bar only ducked under: no sneaking round the other side.

    (A bar that left a gap to the ceiling was flown over: a baseline agent lapped map C at
    2.8-2.9 m, above 2.6 m high bars under a 3.0 m ceiling. Bars reach the ceiling / floor.)
    """
    m = load_map(name)
    bars = [ob for ob in m.obstacles if ob.kind == "bar"]
    assert bars or name.startswith("procedural")
    for ob in bars:
        below, above = m.bar_gaps(ob)
        open_gaps = [g for g in (below, above) if g > HULL_HEIGHT]
        assert len(open_gaps) == 1, (name, ob.params, below, above)
        assert open_gaps[0] >= 2 * 0.4 + HULL_HEIGHT  # the one passage fits the hull plus the clearance


def test_bar_gaps_match_the_built_world():
    """bar_gaps reads the same geometry MuJoCo builds (the builder clamps a bar into the room)."""
    m = load_map({"name": "gaps", "height": 3.0, "corridor": {"loop": [[0, 0], [20, 0], [20, 10], [0, 10]], "width": 3.0},
                  "obstacles": [{"type": "bar", "s": 5.0, "z": 0.5, "thickness": 1.4},
                                {"type": "bar", "s": 12.0, "z": 2.9, "thickness": 0.6}],
                  "starts": [{"s": 1.0, "z": 1.2}]})
    assert m.bar_gaps(m.obstacles[0]) == pytest.approx((0.0, 1.6))
    assert m.bar_gaps(m.obstacles[1]) == pytest.approx((2.4, 0.0))  # clamped to the ceiling
    model = build_world(m, QuadrotorParams())
    for i, ob in enumerate(m.obstacles):
        geom = model.geom(f"bar_{i}")
        bottom, top = geom.pos[2] - geom.size[2], geom.pos[2] + geom.size[2]
        assert (bottom, m.height - top) == pytest.approx(m.bar_gaps(ob))
    with pytest.raises(ValueError, match="needs a bar"):
        m.bar_gaps(Obstacle("pillar", np.zeros(2), 0.0, {"radius": 0.2}))


def _check_closed(m):
    cor = m.corridor
    assert cor.length > 0
    # the closing segment (last vertex -> first) is part of the circuit
    closing = np.linalg.norm(cor.loop[0] - cor.loop[-1])
    assert closing > 0
    assert cor.length == pytest.approx(float(np.sum(np.linalg.norm(np.roll(cor.loop, -1, 0) - cor.loop, axis=1))))
    assert cor.seg_len[-1] == pytest.approx(closing)
    # walking the whole length comes back to the start
    p0, h0 = cor.point(0.0)
    p1, h1 = cor.point(cor.length)
    np.testing.assert_allclose(p0, p1, atol=1e-9)
    assert h0 == pytest.approx(h1)
    end, _ = cor.point(cor.length - 1e-6)
    np.testing.assert_allclose(end, cor.loop[0], atol=1e-5)
    # corridor sides are closed polygons with one vertex per centre-line vertex
    left, right = cor.side_polygons()
    assert left.shape == right.shape == cor.loop.shape


@pytest.mark.parametrize("name", SHIPPED)
def test_maps_are_closed_circuits(maps, name):
    _check_closed(maps[name])


def _check_starts_collision_free(sim):
    m = sim.map
    for i, (x, y, z, yaw) in enumerate(m.starts):
        sim.set_pose(x, y, z, yaw)
        mujoco.mj_forward(sim.model, sim.data)
        assert sim.data.ncon == 0, f"{m.name} start {i} overlaps geometry"
        # inside the corridor, clear of floor and ceiling
        s, d = m.corridor.project(np.array([x, y]))
        assert abs(d) < m.corridor.width / 2 - 0.3, (m.name, i, d)
        assert 0.4 < z < m.height - 0.4
        obs = sim.reset(i)
        np.testing.assert_allclose(obs["pose"], [x, y, z, math.atan2(math.sin(yaw), math.cos(yaw))], atol=1e-5)
        assert not sim.reward_fn.lidar_collision(sim._lidar), (m.name, i, obs["lidar"])
        obs = sim.step(HOVER)
        assert not obs["contact"], (m.name, i)
        assert not obs["terminated"], (m.name, i, obs["lidar"])
        assert sim.data.ncon == 0


@pytest.mark.parametrize("name", SHIPPED)
def test_start_poses_collision_free(name):
    _check_starts_collision_free(_sim(name))


# ------------------------------------------------------------------ procedural


def test_procedural_same_seed_same_map():
    assert generate_map(3) == generate_map(3)
    assert load_map("procedural:3").name == "procedural_3"


def test_procedural_different_seeds_differ():
    maps = [generate_map(s) for s in range(5)]
    for i in range(5):
        for j in range(i + 1, 5):
            assert maps[i] != maps[j]
    assert len({tuple(map(tuple, m["corridor"]["loop"])) for m in maps}) == 5


def test_procedural_mix():
    m = generate_map(1, mix={"pillar": 1.0})
    assert m["obstacles"] and all(o["type"] == "pillar" for o in m["obstacles"])
    m = generate_map(1, mix={"low_bar": 1.0})
    assert all(o["type"] == "bar" and o["z"] == 0.675 for o in m["obstacles"])


@pytest.mark.parametrize("seed", range(5))
def test_procedural_map_builds_and_starts_are_free(seed):
    data = generate_map(seed)
    spec = load_map(data)
    assert spec.name == f"procedural_{seed}"
    assert len(spec.starts) >= 1
    _check_closed(spec)
    sim = NavSimulator({"map": f"procedural:{seed}", "actions": ACTIONS, "start_noise": NO_NOISE})
    assert sim.model.ngeom > 20
    _check_starts_collision_free(sim)


# ------------------------------------------------------------------ the checks accept what ships


def _fingerprint(m) -> str:
    """A map's loaded geometry (to 1e-9 m / rad): corridor, every obstacle's kind, params and pose, the starts."""
    def r(a):
        return np.round(np.asarray(a, dtype=np.float64), 9).tolist()

    parts = [m.name, round(m.height, 9), round(m.corridor.width, 9), r(m.corridor.loop),
             [(ob.kind, sorted((k, round(v, 9)) for k, v in ob.params.items()), round(ob.heading, 9), r(ob.xy))
              for ob in m.obstacles],
             [r(st) for st in m.starts]]
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:16]


# Recorded with the loader as it was before maps were checked (no geometry checks, no notch rule).
GEOMETRY_BEFORE_CHECKS = {
    "train": "7015b5d3129f1213", "map_a": "a32e64dec7c533bc", "map_b": "d00461b9f58c9f90",
    "map_c": "70c8ae311852a4bb", "procedural:0": "20d40f36cdeda3a9", "procedural:1": "95fe50f4ac6c7004",
    "procedural:2": "025a41adf594c4a0", "procedural:3": "4d0a644fde2b0624", "procedural:4": "35935484b6d9ca70",
    "procedural:5": "192c0aeecceb5dd5", "procedural:7": "5277bb84d3d08599", "procedural:80001": "fe721ba4a2fe41c1",
    "procedural:80002": "0f9bba3ff81ece2a", "procedural:90001": "777f7a7e987c0f17",
    "procedural:90002": "bee732b181e91dc6", "procedural:90003": "f370310c3f159d4c",
}
# Seeds 0-299 whose U notch was narrower than the corridor plus a wall (its arms overlapped): now widened.
REPAIRED_SEEDS = {35, 53, 126, 295}
SEEDS_0_299_BEFORE_CHECKS = "0790be62700bbce4"  # the other 296 seeds' fingerprints, hashed in order


@pytest.mark.parametrize("name", list(GEOMETRY_BEFORE_CHECKS))
def test_checks_accept_the_shipped_and_used_maps_unchanged(name):
    """Every map the project ships or evaluates on passes the checks with the geometry it always had."""
    assert _fingerprint(load_map(name)) == GEOMETRY_BEFORE_CHECKS[name]


def test_checks_accept_300_procedural_seeds_and_change_only_the_broken_ones():
    h = hashlib.sha256()
    for seed in range(300):
        m = load_map(f"procedural:{seed}")  # every one passes the checks
        if seed not in REPAIRED_SEEDS:
            h.update(_fingerprint(m).encode())
    assert h.hexdigest()[:16] == SEEDS_0_299_BEFORE_CHECKS


@pytest.mark.parametrize("seed", sorted(REPAIRED_SEEDS))
def test_repaired_seeds_have_a_notch_wide_enough(seed):
    loop = generate_map(seed)["corridor"]["loop"]
    assert len(loop) == 8  # a U
    assert loop[3][0] - loop[5][0] >= 3.0 + WALL_THICKNESS


@pytest.mark.parametrize("loop", [
    [[0, 0], [20, 0], [20, 10], [18, 10], [18, 16], [0, 16]],  # a jog sideways shorter than the width
    [[15 * math.cos(a), 15 * math.sin(a)] for a in np.linspace(0, 2 * math.pi, 36, endpoint=False)],  # a round track
    [[0, 0], [30, 0], [30, 16], [16.2, 16], [16.2, 6], [13, 6], [13, 16], [0, 16]],  # a U notch of width + wall
    [[0, 0], [20, 0], [20, 10], [0, 10], [0, 5]],  # a vertex on a straight side
])
def test_corridor_shapes_the_checks_accept(loop):
    m = parse_map({"name": "shape", "corridor": {"loop": loop, "width": 3.0}, "starts": [{"s": 1.0, "z": 1.2}]})
    build_world(m, QuadrotorParams())


@pytest.mark.parametrize("name", SHIPPED)
def test_checked_wall_boxes_are_the_built_walls(maps, name):
    """The map checks test the corridor against the very boxes the world builder makes."""
    m = maps[name]
    model = build_world(m, QuadrotorParams())
    for box in m.corridor.wall_boxes():
        geom = model.geom(box.name)
        np.testing.assert_allclose(geom.pos[:2], box.centre, atol=1e-9)
        np.testing.assert_allclose(geom.size, [box.half_length, box.half_thickness, m.height / 2], atol=1e-9)


def test_drone_constants_match_the_quadrotor():
    p = QuadrotorParams()
    assert DRONE_HALF_HEIGHT == p.body_size[2]
    assert DRONE_RADIUS == pytest.approx(math.hypot(p.body_size[0], p.body_size[1]))
    # the props (arm + disc radius) stay inside the hull's circle
    assert math.hypot(p.arm, p.arm) + 0.07 < DRONE_RADIUS


# ------------------------------------------------------------------ pictures


def test_save_map_picture(tmp_path):
    path = tmp_path / "train.png"
    t = np.linspace(0, 1, 50)
    traj = np.stack([1 + 25 * t, 0.3 * np.sin(6 * t)], axis=1)
    save_map_picture("train", str(path), trajectories=[traj], title="train with a trajectory")
    assert path.exists()
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 10_000
