"""Ray-cast sensors: the depth camera and the five Lidars of the paper's Fig. 2.

Both use ``mujoco.mj_multiRay`` from a single origin, GL-free and deterministic.
Sensors are mounted in the *level heading frame* (yaw only): the Bebop 2's
camera is digitally stabilised, and the Lidar zones of §IV-C are defined with
respect to the flight direction, not the body tilt needed to accelerate.
The geometry and its reasoning are in ``docs/lidar_geometry.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np



def heading_rotation(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class DepthCamera:
    """A pinhole depth camera looking along the heading (Bebop 2: ~80 x 50 deg).

    Returns z-depth (distance along the optical axis) in metres, ``max_range``
    where nothing is hit; ``max_range`` is also the ray cull distance.
    """

    def __init__(self, height: int = 48, width: int = 64, hfov_deg: float = 80.0, vfov_deg: float = 50.0,
                 max_range: float = 10.0):
        if height < 1 or width < 1:
            raise ValueError(f"camera resolution must be positive, got {height}x{width}")
        self.height, self.width, self.max_range = height, width, float(max_range)
        u = (np.arange(width) + 0.5) / width * 2 - 1  # -1 (left) .. 1 (right)
        v = (np.arange(height) + 0.5) / height * 2 - 1  # -1 (top) .. 1 (bottom)
        tx, ty = math.tan(math.radians(hfov_deg) / 2), math.tan(math.radians(vfov_deg) / 2)
        uu, vv = np.meshgrid(u, v)
        # heading frame: x forward, y left, z up
        dirs = np.stack([np.ones_like(uu), -uu * tx, -vv * ty], axis=-1).reshape(-1, 3)
        norm = np.linalg.norm(dirs, axis=1)
        self.dirs_local = dirs / norm[:, None]
        self.cos_axis = 1.0 / norm  # z-depth = ray distance * cos(angle to the axis)
        self.nray = height * width
        self._vec = np.empty(self.nray * 3)
        self._dist = np.empty(self.nray)
        self._geomid = np.empty(self.nray, dtype=np.int32)
        self.geomgroup = np.array([1, 0, 1, 0, 0, 0], dtype=np.uint8)  # obstacles + structure

    def render(self, model, data, origin: np.ndarray, yaw: float, exclude_body: int) -> np.ndarray:
        np.matmul(self.dirs_local, heading_rotation(yaw).T, out=self._vec.reshape(-1, 3))
        mujoco.mj_multiRay(model, data, origin, self._vec, self.geomgroup, 1, exclude_body,
                           self._geomid, self._dist, None, self.nray, self.max_range)
        depth = self._dist * self.cos_axis
        depth[self._geomid < 0] = self.max_range
        np.minimum(depth, self.max_range, out=depth)
        return depth.reshape(self.height, self.width).astype(np.float32)


def _fan(az_deg, el_deg) -> np.ndarray:
    az, el = np.meshgrid(np.radians(az_deg), np.radians(el_deg))
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1).reshape(-1, 3)


def _cone(axis_sign: float, half_angle_deg: float, n_ring: int) -> np.ndarray:
    dirs = [[0.0, 0.0, axis_sign]]
    a = math.radians(half_angle_deg)
    for k in range(n_ring):
        phi = 2 * math.pi * k / n_ring
        dirs.append([math.sin(a) * math.cos(phi), math.sin(a) * math.sin(phi), axis_sign * math.cos(a)])
    return np.array(dirs)


@dataclass
class LidarConfig:
    # L1: forward fan, its nearest hit decides high-speed vs turning zone (1.7 m)
    l1_azimuth_deg: tuple = (-30, -20, -10, 0, 10, 20, 30)
    l1_elevation_deg: tuple = (-4, 0, 4)
    l1_range: float = 5.0
    # L2 / L3: upper- and lower-forward fans, their min x decides up / down
    l23_azimuth_deg: tuple = (-20, -10, 0, 10, 20)
    l23_elevation_deg: tuple = (8, 16, 24, 32)  # mirrored (negative) for L3
    l23_range: float = 2.5
    # L4 / L5: up and down cones for ceiling / ground clearance
    l45_half_angle_deg: float = 20.0
    l45_ring: int = 6
    l45_range: float = 3.0


@dataclass
class LidarReading:
    """Summaries the rewards need (all in metres, ``inf`` when nothing is hit).

    d1: nearest L1 hit (Euclidean); min_x2 / min_x3: smallest forward coordinate
    of the L2 / L3 hits; up / down: vertical clearance from L4 / L5; the raw
    hit points of L2 and L3 (heading frame, ``nan`` for misses) for gating.
    """

    d1: float
    min_x2: float
    min_x3: float
    up: float
    down: float
    points2: np.ndarray = field(repr=False)
    points3: np.ndarray = field(repr=False)
    ranges: np.ndarray = field(repr=False)
    points1: np.ndarray | None = field(default=None, repr=False)  # L1 hit points, for path-gated zones

    def as_array(self) -> np.ndarray:
        return np.array([self.d1, self.min_x2, self.min_x3, self.up, self.down], dtype=np.float32)


class Lidars:
    """The five Lidars of Fig. 2, cast with two ``mj_multiRay`` calls.

    L1-L3 see obstacles and walls only (geom group 0; their rays pass through the
    floor and ceiling): those are L4/L5's business, and a downward-looking L3 that
    saw the floor would put every flight in the "lower obstacle" zone. L4/L5 see
    everything.
    """

    def __init__(self, cfg: LidarConfig | None = None):
        cfg = cfg or LidarConfig()
        self.cfg = cfg
        l1 = _fan(cfg.l1_azimuth_deg, cfg.l1_elevation_deg)
        l2 = _fan(cfg.l23_azimuth_deg, cfg.l23_elevation_deg)
        l3 = _fan(cfg.l23_azimuth_deg, [-e for e in cfg.l23_elevation_deg])
        l4 = _cone(+1.0, cfg.l45_half_angle_deg, cfg.l45_ring)
        l5 = _cone(-1.0, cfg.l45_half_angle_deg, cfg.l45_ring)
        parts = [l1, l2, l3, l4, l5]
        self.slices = []
        start = 0
        for p in parts:
            self.slices.append(slice(start, start + len(p)))
            start += len(p)
        self.dirs_local = np.concatenate(parts)
        self.range = np.concatenate([np.full(len(l1), cfg.l1_range), np.full(len(l2) + len(l3), cfg.l23_range),
                                     np.full(len(l4) + len(l5), cfg.l45_range)])
        self.n_forward = len(l1) + len(l2) + len(l3)
        self.nray = len(self.dirs_local)
        self._vec = np.empty(self.nray * 3)
        self._dist = np.empty(self.nray)
        self._geomid = np.empty(self.nray, dtype=np.int32)
        self.geomgroup_forward = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)  # obstacles and walls
        self.geomgroup_vertical = np.array([1, 0, 1, 0, 0, 0], dtype=np.uint8)  # + floor and ceiling

    def read(self, model, data, origin: np.ndarray, yaw: float, exclude_body: int) -> LidarReading:
        np.matmul(self.dirs_local, heading_rotation(yaw).T, out=self._vec.reshape(-1, 3))
        k = self.n_forward
        vec, gid, dist = self._vec.reshape(-1, 3), self._geomid, self._dist
        # L1-L3 rays pass through floor and ceiling (a ray stopped by the ceiling would hide the
        # wall behind it); L4/L5 see everything.
        mujoco.mj_multiRay(model, data, origin, vec[:k].reshape(-1), self.geomgroup_forward, 1, exclude_body,
                           gid[:k], dist[:k], None, k, float(self.range[:k].max()))
        mujoco.mj_multiRay(model, data, origin, vec[k:].reshape(-1), self.geomgroup_vertical, 1, exclude_body,
                           gid[k:], dist[k:], None, self.nray - k, float(self.range[k:].max()))
        dist = dist.copy()
        hit = (gid >= 0) & (dist <= self.range)
        dist[~hit] = np.inf
        s1, s2, s3, s4, s5 = self.slices
        pts = self.dirs_local * np.where(hit, dist, np.nan)[:, None]  # heading-frame hit points
        p2, p3 = pts[s2], pts[s3]
        min_x2 = float(np.nanmin(p2[:, 0])) if np.any(hit[s2]) else math.inf
        min_x3 = float(np.nanmin(p3[:, 0])) if np.any(hit[s3]) else math.inf
        # vertical clearance: the vertical component of the up / down hits
        up = float(np.min(dist[s4] * self.dirs_local[s4, 2])) if np.any(hit[s4]) else math.inf
        down = float(np.min(dist[s5] * -self.dirs_local[s5, 2])) if np.any(hit[s5]) else math.inf
        return LidarReading(float(dist[s1].min()), min_x2, min_x3, up, down, p2, p3, dist, pts[s1])
