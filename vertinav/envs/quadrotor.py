"""A Parrot Bebop 2-sized quadrotor and its onboard cascaded velocity controller.

The drone is a free rigid body (0.5 kg, 0.33 m across) lifted by four rotor
thrust actuators; each rotor's drag torque (gear ``k_m``) is what yaws it. The
controller tracks the commanded forward speed v_x (level heading frame), yaw
rate omega and vertical speed v_z, as AirSim's ``moveByVelocity`` does for the paper:

    velocity PI  ->  desired tilt and collective thrust  ->  attitude P
    ->  body-rate P  ->  motor mixer (thrust, roll/pitch/yaw torques -> 4 rotor forces)

So the drone must tilt to accelerate; it lags its commands and overshoots
slightly. The scalar Python arithmetic here is deliberate: for 4 motors it is
faster than numpy, and it runs at the control rate (100 Hz by default).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass
class QuadrotorParams:
    mass: float = 0.5  # kg, Bebop 2 with hull ~0.50
    arm: float = 0.09  # m, rotor offset along body x and y (X layout)
    body_size: tuple = (0.165, 0.165, 0.045)  # half sizes of the collision box: 0.33 m across
    inertia: tuple = (1.6e-3, 1.6e-3, 2.8e-3)  # kg m^2
    max_thrust: float = 3.0  # N per rotor (thrust/weight ~ 2.4)
    k_m: float = 0.016  # rotor drag torque per newton of thrust (m)
    # Controller gains.
    kp_vel_xy: float = 2.5
    ki_vel_xy: float = 0.6
    kp_vel_z: float = 4.0
    ki_vel_z: float = 1.5
    max_tilt: float = math.radians(22.0)
    max_accel_z: float = 4.0
    kp_att: float = 9.0
    kp_rate: float = 22.0
    kp_yaw_rate: float = 10.0


def add_quadrotor(spec: mujoco.MjSpec, p: QuadrotorParams):
    """Add the drone body ``drone`` with a free joint and 4 rotor thrust actuators."""
    body = spec.worldbody.add_body(name="drone", pos=[0, 0, 1.0])
    body.add_freejoint(name="drone_free")
    body.mass = p.mass
    body.ipos = [0.0, 0.0, 0.0]  # centre of mass at the body origin (explicit inertial)
    body.inertia = list(p.inertia)
    body.explicitinertial = True
    box = body.add_geom(name="drone_hull", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(p.body_size),
                        rgba=[0.15, 0.15, 0.18, 1], group=1, mass=0)
    box.contype, box.conaffinity = 1, 2
    spins = (+1, -1, +1, -1)  # FL, FR, RR, RL; diagonal rotors turn the same way
    positions = ((p.arm, p.arm), (p.arm, -p.arm), (-p.arm, -p.arm), (-p.arm, p.arm))
    for i, ((x, y), s) in enumerate(zip(positions, spins)):
        body.add_site(name=f"rotor{i}", pos=[x, y, 0.03])
        disc = body.add_geom(name=f"prop{i}", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.07, 0.004],
                             pos=[x, y, 0.05], rgba=[0.7, 0.7, 0.7, 0.5], group=3, mass=0)
        disc.contype = disc.conaffinity = 0
        act = spec.add_actuator(name=f"thrust{i}", target=f"rotor{i}", trntype=mujoco.mjtTrn.mjTRN_SITE)
        act.gear = [0, 0, 1, 0, 0, s * p.k_m]
        act.ctrllimited = True
        act.ctrlrange = [0.0, p.max_thrust]
    body.add_site(name="camera", pos=[0.12, 0, 0.0])
    # RGB camera for pictures and videos (MuJoCo cameras look along -z with +y up: turn it to face +x)
    body.add_camera(name="fpv", pos=[0.12, 0, 0.0], xyaxes=[0, -1, 0, 0, 0, 1], fovy=50.0)
    return body


class VelocityController:
    """Cascaded velocity -> attitude -> rate -> mixer controller (see module docstring)."""

    def __init__(self, model: mujoco.MjModel, p: QuadrotorParams, g: float = 9.81):
        self.p, self.g = p, g
        a, k = p.arm, p.k_m
        spins = (+1, -1, +1, -1)
        positions = ((a, a), (a, -a), (-a, -a), (-a, a))
        # rows: collective thrust, roll torque (x), pitch torque (y), yaw torque (z)
        mix = np.array([[1.0] * 4, [y for _, y in positions], [-x for x, _ in positions],
                        [s * k for s in spins]])
        self.unmix = np.linalg.inv(mix).tolist()
        self.reset()

    def reset(self):
        self.int_x = self.int_y = self.int_z = 0.0

    def __call__(self, qpos, qvel, cmd_vx: float, cmd_wz: float, cmd_vz: float, dt: float):
        """Rotor forces for the state (qpos[0:7], qvel[0:6] of the free joint)."""
        p, g = self.p, self.g
        _, _, _, qw, qx, qy, qz = qpos
        vx, vy, vz, wx, wy, wz = qvel
        roll = math.atan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (qw * qy - qz * qx))))
        yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        cy, sy = math.cos(yaw), math.sin(yaw)
        # velocity error in the level heading frame (forward f, left l)
        vf, vl = cy * vx + sy * vy, -sy * vx + cy * vy
        ef, el, ez = cmd_vx - vf, -vl, cmd_vz - vz
        self.int_x = max(-1.0, min(1.0, self.int_x + ef * dt))
        self.int_y = max(-1.0, min(1.0, self.int_y + el * dt))
        self.int_z = max(-2.0, min(2.0, self.int_z + ez * dt))
        af = p.kp_vel_xy * ef + p.ki_vel_xy * self.int_x
        al = p.kp_vel_xy * el + p.ki_vel_xy * self.int_y
        az = max(-p.max_accel_z, min(p.max_accel_z, p.kp_vel_z * ez + p.ki_vel_z * self.int_z))
        lift = g + az
        pitch_des = max(-p.max_tilt, min(p.max_tilt, math.atan2(af, lift)))
        roll_des = max(-p.max_tilt, min(p.max_tilt, -math.atan2(al, lift)))
        thrust = p.mass * lift / max(0.5, math.cos(roll) * math.cos(pitch))
        ix, iy, iz = p.inertia
        tx = ix * p.kp_rate * (p.kp_att * (roll_des - roll) - wx)
        ty = iy * p.kp_rate * (p.kp_att * (pitch_des - pitch) - wy)
        tz = iz * p.kp_yaw_rate * (cmd_wz - wz)
        u = self.unmix
        fmax = p.max_thrust
        return [max(0.0, min(fmax, r[0] * thrust + r[1] * tx + r[2] * ty + r[3] * tz)) for r in u]
