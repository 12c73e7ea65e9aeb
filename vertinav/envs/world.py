"""World builder: a map's named parts assembled with MuJoCo's ``MjSpec``.

Each obstacle kind of the paper's training maze (Fig. 3) -- corridor walls, floor,
ceiling, pillars, columns, cylinders, panels, human figures and horizontal bars --
is one ``add_*`` function, in the spirit of dm_control's composer entities.

Geom groups (used by the ray casts to choose what each sensor sees):
  0: obstacles and corridor walls, 1: the drone, 2: floor and ceiling,
  3: visual-only decoration (never collides, never hit by rays).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from vertinav.envs.maps import WALL_THICKNESS, MapSpec, Obstacle, load_map
from vertinav.envs.quadrotor import QuadrotorParams, add_quadrotor

GROUP_OBSTACLE, GROUP_DRONE, GROUP_STRUCTURE, GROUP_VISUAL = 0, 1, 2, 3

COLORS = {
    "wall": [0.75, 0.75, 0.72, 1], "floor": [0.35, 0.38, 0.40, 1], "ceiling": [0.6, 0.6, 0.6, 1],
    "pillar": [0.55, 0.45, 0.35, 1], "column": [0.5, 0.5, 0.55, 1], "cylinder": [0.2, 0.45, 0.7, 1],
    "panel": [0.7, 0.6, 0.4, 1], "human": [0.85, 0.65, 0.5, 1], "bar": [0.85, 0.2, 0.15, 1],
}


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def _static_geom(body, name, kind, gtype, size, pos, quat=None, group=GROUP_OBSTACLE):
    geom = body.add_geom(name=name, type=gtype, size=list(size), pos=list(pos), rgba=COLORS[kind], group=group)
    if quat is not None:
        geom.quat = quat
    # Static scenery collides with the drone only (conaffinity 1 = drone's contype).
    geom.contype, geom.conaffinity = 2, 1
    return geom


def add_floor_and_ceiling(spec: mujoco.MjSpec, center, extent, height):
    world = spec.worldbody
    _static_geom(world, "floor", "floor", mujoco.mjtGeom.mjGEOM_PLANE, [extent, extent, 0.1],
                 [center[0], center[1], 0.0], group=GROUP_STRUCTURE)
    _static_geom(world, "ceiling", "ceiling", mujoco.mjtGeom.mjGEOM_BOX, [extent, extent, 0.05],
                 [center[0], center[1], height + 0.05], group=GROUP_STRUCTURE)


def add_corridor_walls(spec: mujoco.MjSpec, map_spec: MapSpec):
    """Boxes along both mitred sides of the centre line; inner faces sit on the lines.

    Each box spans its segment exactly; a square post at every vertex, outside
    both adjacent walls, closes the gap at outer corners (at inner corners it
    lies behind the walls), so no wall end sticks into the corridor. The boxes are
    ``Corridor.wall_boxes()``, the ones the map checks test the corridor against.
    """
    h = map_spec.height
    for box in map_spec.corridor.wall_boxes(WALL_THICKNESS):
        _static_geom(spec.worldbody, box.name, "wall", mujoco.mjtGeom.mjGEOM_BOX,
                     [box.half_length, box.half_thickness, h / 2], [box.centre[0], box.centre[1], h / 2],
                     _yaw_quat(box.yaw))


def add_pillar(spec, name, ob: Obstacle, height):
    r = ob.params["radius"]
    _static_geom(spec.worldbody, name, "pillar", mujoco.mjtGeom.mjGEOM_CYLINDER, [r, height / 2],
                 [ob.xy[0], ob.xy[1], height / 2])


def add_cylinder(spec, name, ob: Obstacle, height):
    r, h = ob.params["radius"], min(ob.params["height"], height)
    _static_geom(spec.worldbody, name, "cylinder", mujoco.mjtGeom.mjGEOM_CYLINDER, [r, h / 2],
                 [ob.xy[0], ob.xy[1], h / 2])


def add_column(spec, name, ob: Obstacle, height):
    a = ob.params["size"] / 2
    _static_geom(spec.worldbody, name, "column", mujoco.mjtGeom.mjGEOM_BOX, [a, a, height / 2],
                 [ob.xy[0], ob.xy[1], height / 2], _yaw_quat(ob.heading))


def add_panel(spec, name, ob: Obstacle, height):
    p = ob.params
    h = min(p["height"], height)
    yaw = ob.heading + math.radians(p["yaw"])
    _static_geom(spec.worldbody, name, "panel", mujoco.mjtGeom.mjGEOM_BOX,
                 [p["length"] / 2, p["thickness"] / 2, h / 2], [ob.xy[0], ob.xy[1], h / 2], _yaw_quat(yaw))


def add_human(spec, name, ob: Obstacle, height):
    """A standing person from capsules and a sphere, scaled to ``height``."""
    k = ob.params["height"] / 1.75
    yaw = ob.heading + math.radians(ob.params["yaw"])
    body = spec.worldbody.add_body(name=name, pos=[ob.xy[0], ob.xy[1], 0.0], quat=_yaw_quat(yaw))
    cap = mujoco.mjtGeom.mjGEOM_CAPSULE
    for side, dy in (("l", 0.1), ("r", -0.1)):
        _static_geom(body, f"{name}_leg_{side}", "human", cap, [0.07 * k, 0.4 * k], [0, dy * k, 0.45 * k])
        _static_geom(body, f"{name}_arm_{side}", "human", cap, [0.05 * k, 0.3 * k], [0, 2.3 * dy * k, 1.15 * k])
    _static_geom(body, f"{name}_torso", "human", cap, [0.16 * k, 0.25 * k], [0, 0, 1.2 * k])
    _static_geom(body, f"{name}_head", "human", mujoco.mjtGeom.mjGEOM_SPHERE, [0.11 * k], [0, 0, 1.62 * k])


def add_bar(spec, name, ob: Obstacle, height, corridor_width):
    """Horizontal bar spanning the corridor, across the local corridor direction."""
    p = ob.params
    half_t = p["thickness"] / 2
    z = float(np.clip(p["z"], half_t, height - half_t))
    _static_geom(spec.worldbody, name, "bar", mujoco.mjtGeom.mjGEOM_BOX,
                 [p["depth"] / 2, corridor_width / 2 + WALL_THICKNESS, half_t],
                 [ob.xy[0], ob.xy[1], z], _yaw_quat(ob.heading))


BUILDERS = {"pillar": add_pillar, "cylinder": add_cylinder, "column": add_column,
            "panel": add_panel, "human": add_human}


def build_world_spec(map_spec: MapSpec, drone: QuadrotorParams, timestep: float = 0.005) -> mujoco.MjSpec:
    """The MuJoCo spec of a map (a ``MapSpec``, or anything ``load_map`` takes: checked first)."""
    map_spec = load_map(map_spec)
    if isinstance(timestep, bool) or not isinstance(timestep, (int, float)) or not 0 < timestep <= 0.1:
        raise ValueError(f"physics timestep must be a number in (0, 0.1] s, got {timestep!r}")
    spec = mujoco.MjSpec()
    spec.modelname = f"vertinav_{map_spec.name}"
    spec.option.timestep = timestep
    spec.option.gravity = [0, 0, -9.81]
    spec.visual.headlight.ambient = [0.45, 0.45, 0.45]  # evenly lit RGB pictures (the policy sees depth)
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    spec.option.density = 1.225  # air: MuJoCo's inertia-box model adds body drag
    lo, hi = map_spec.corridor.loop.min(0), map_spec.corridor.loop.max(0)
    centre = (lo + hi) / 2
    extent = float(np.max(hi - lo)) / 2 + map_spec.corridor.width + 2.0
    add_floor_and_ceiling(spec, centre, extent, map_spec.height)
    add_corridor_walls(spec, map_spec)
    for i, ob in enumerate(map_spec.obstacles):
        name = f"{ob.kind}_{i}"
        if ob.kind == "bar":
            add_bar(spec, name, ob, map_spec.height, map_spec.corridor.width)
        else:
            BUILDERS[ob.kind](spec, name, ob, map_spec.height)
    spec.worldbody.add_light(name="top", pos=[centre[0], centre[1], map_spec.height - 0.1],
                             dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    add_quadrotor(spec, drone)
    return spec


def build_world(map_spec: MapSpec, drone: QuadrotorParams, timestep: float = 0.005) -> mujoco.MjModel:
    return build_world_spec(map_spec, drone, timestep).compile()
