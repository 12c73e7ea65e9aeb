"""Software in the loop: a simulated Parrot Bebop 2 over any vertinav map, and a headless trial runner.

:class:`SimBebop` is the ROS-free core: the library's simulator (``NavSimulator``: the MuJoCo world
of the map, the quadrotor and its velocity controller, the ray-cast depth camera) driven the way
bebop_autonomy drives a Bebop:

- ``cmd_vel`` (:meth:`SimBebop.command`): normalised fractions in ``[-1, 1]`` (clipped), turned into
  the velocity controller's set point with the driver's limits, the inverse of
  :func:`vertinav.deploy.envelope.to_twist` (:func:`twist_to_velocity`): forward speed
  ``linear.x * max_linear`` (full tilt = ``max_linear`` m/s of steady forward speed), yaw rate
  ``angular.z * max_angular`` and vertical speed ``linear.z * max_vertical``. ``linear.y`` is not
  flown (the simulated controller takes no lateral set point; the policy never sends one). A command
  older than ``cmd_vel_timeout`` (bebop_autonomy's 0.2 s) is replaced by hover.
- ``takeoff`` (climb from the floor to ``takeoff_height``, ~1 m), ``land`` (descend to the floor,
  motors off), ``reset`` (emergency: motors off, the flight ends).
- the camera (:class:`CameraConfig`): depth frames from the library's depth sensor at ``rate_hz``, a
  resolution, a latency between capture and delivery and a probability of dropping a frame; a
  frame is rendered at its capture time and stamped with it. ``stop_at`` stops the camera.
- odometry (pose and velocity) and the flight's metrics: contact, TD (horizontal path length, counted
  per control tick as the simulator counts it), T (airborne simulated seconds since the drone
  reached its flying height, or since an airborne start) and the net progress along the circuit with
  the bars crossed (:func:`vertinav.eval.protocol.add_circuit_progress` on the flown trajectory).

Time is simulated: :meth:`SimBebop.step` advances one controller period (10 ms with the default
physics), so the sim runs as fast as the machine allows; the ROS node (``ros/vertinav_sitl_node.py``)
paces it against the wall clock and publishes it on ``/clock``.

:func:`fly_sitl_trials` is the headless runner: the node's flight logic
(:class:`~vertinav.deploy.controller.FlightController` with a
:class:`~vertinav.deploy.runner.PolicyRunner` set up with the parameters of ``ros/vertinav_bebop.launch``)
flies N trials from the evaluation protocol's start poses (trial ``i`` from start ``i mod n`` with the
protocol's seeded start noise), its clock the simulated one, and returns ``trials.csv`` rows in the
evaluation's format (:data:`vertinav.eval.seed_table.TRIAL_COLUMNS`).

    python -m vertinav.deploy.sitl --checkpoint checkpoints/d3qn_proposed.pt --map map_a --trials 4 \\
        --cap 120 --out sitl_trials.csv
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import re
import xml.etree.ElementTree as ET
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from vertinav.deploy.envelope import (DEFAULT_MAX_ANGULAR, DEFAULT_MAX_LINEAR, DEFAULT_MAX_VERTICAL, Twist,
                                      Velocity, from_twist)

LAUNCH_FILE = Path(__file__).resolve().parents[2] / "ros" / "vertinav_bebop.launch"
LANDED, TAKING_OFF, FLYING, LANDING, CRASHED, EMERGENCY = (
    "landed", "taking_off", "flying", "landing", "crashed", "emergency")
GROUND_Z = 0.2  # m: a landed drone rests here (the floor contact of a drone standing on it is not simulated)
# The headless runner's inference timeout (s of wall time): a frame's processing takes no simulated time there
# (the camera's latency models the delay), so however long the machine takes, it is never a fault.
PROCESSING_TAKES_NO_SIM_TIME = 1e9
PROTOCOL_START_NOISE = {"xy": 0.3, "z": 0.15, "yaw_deg": 15.0}  # recipes/config/evaluate.yaml's


# the depth noise's random stream beside the camera's drops (both from the trial seed), as the training env's
from vertinav.envs.factory import DEPTH_NOISE_STREAM  # noqa: E402


@dataclass(frozen=True)
class TwistLimits:
    """The driver's limits that scale ``cmd_vel`` fractions (the node's ``~twist/*`` normalisers)."""

    max_linear: float = DEFAULT_MAX_LINEAR  # m/s of steady forward speed at full tilt
    max_angular: float = DEFAULT_MAX_ANGULAR  # rad/s, SpeedSettingsMaxRotationSpeedCurrent
    max_vertical: float = DEFAULT_MAX_VERTICAL  # m/s, SpeedSettingsMaxVerticalSpeedCurrent

    def __post_init__(self):
        for name in ("max_linear", "max_angular", "max_vertical"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"TwistLimits.{name} must be a positive finite number, got {v!r}")


def twist_to_velocity(twist: Twist, limits: TwistLimits = TwistLimits()) -> Velocity:
    """A ``cmd_vel`` as the simulated Bebop flies it: fractions clipped to ``[-1, 1]`` (non-finite: 0), times
    the driver's limits (:func:`~vertinav.deploy.envelope.from_twist`); ``linear.y`` is not flown."""
    def unit(x):
        try:
            x = float(x)
        except (TypeError, ValueError):
            return 0.0
        return min(max(x, -1.0), 1.0) if math.isfinite(x) else 0.0

    clipped = Twist(unit(twist.linear_x), 0.0, unit(twist.linear_z), unit(twist.angular_z))
    return from_twist(clipped, limits.max_linear, limits.max_angular, limits.max_vertical)


@dataclass(frozen=True)
class CameraConfig:
    """The simulated camera: ``rate_hz`` frames a second, ``height`` x ``width`` (None: the policy's camera),
    ``latency`` s from capture to delivery, ``drop`` the probability of losing a frame, ``stop_at`` the
    simulated time at which it stops (None: never), ``rgb`` also render an RGB picture
    (``mujoco.Renderer``, needs OpenGL: ``MUJOCO_GL=egl``) of ``rgb_size`` (height, width).
    ``depth_noise``: :class:`~vertinav.envs.transforms.DepthNoise` arguments (``{}``: its defaults) applied to
    every depth frame at capture, a monocular estimator's depth in place of the exact one; None: exact depth."""

    rate_hz: float = 30.0
    height: int | None = None
    width: int | None = None
    latency: float = 0.0
    drop: float = 0.0
    stop_at: float | None = None
    rgb: bool = False
    rgb_size: tuple[int, int] = (240, 320)
    depth_noise: Mapping | None = None

    def __post_init__(self):
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"CameraConfig.rate_hz must be > 0, got {self.rate_hz!r}")
        if not (math.isfinite(self.latency) and self.latency >= 0):
            raise ValueError(f"CameraConfig.latency must be >= 0 s, got {self.latency!r}")
        if not 0.0 <= self.drop < 1.0:
            raise ValueError(f"CameraConfig.drop must be a probability in [0, 1), got {self.drop!r}")
        if self.depth_noise is not None and not isinstance(self.depth_noise, Mapping):
            raise ValueError(f"CameraConfig.depth_noise must be a mapping of DepthNoise arguments or None, "
                             f"got {self.depth_noise!r}")


@dataclass
class Frame:
    """One delivered camera frame: ``stamp`` its capture time (simulated s), ``depth`` metric z-depth [H, W]."""

    stamp: float
    depth: np.ndarray
    rgb: np.ndarray | None = None


@dataclass
class Odom:
    """``stamp`` (simulated s), position (x, y, z), quaternion (x, y, z, w), world linear velocity, body rates."""

    stamp: float
    position: tuple
    orientation: tuple
    linear: tuple
    angular: tuple


@dataclass
class SimBebop:
    """A simulated Bebop 2 in one vertinav map (see the module docstring).

    ``sim``: the policy's simulator settings (:func:`vertinav.eval.protocol.policy_flight` ``["sim"]``:
    control rate, physics step, dynamics, actions, camera); None keeps the simulator's defaults.
    ``start``: ``"ground"`` (landed at the start pose, waiting for takeoff) or ``"air"`` (hovering at the
    start pose, as the protocol's trials start). ``start_index``: the map's start pose; ``start_noise``
    and ``seed``: its perturbation, drawn as the protocol draws it (``NavSimulator.reset``).
    """

    map_name: str = "map_a"
    start_index: int = 0
    sim: Mapping | None = None
    camera: CameraConfig = field(default_factory=CameraConfig)
    limits: TwistLimits = field(default_factory=TwistLimits)
    takeoff_height: float = 1.0
    start: str = "ground"
    start_noise: Mapping | None = None
    seed: int = 0
    cmd_vel_timeout: float = 0.2
    odom_hz: float = 10.0
    climb_speed: float = 0.5  # m/s during takeoff and landing

    def __post_init__(self):
        from vertinav.envs.simulator import NavSimulator

        if self.start not in ("ground", "air"):
            raise ValueError(f"SimBebop.start must be 'ground' or 'air', got {self.start!r}")
        cfg = {k: copy.deepcopy(v) for k, v in (self.sim or {}).items() if v is not None}
        cam = dict(cfg.get("camera") or {})
        if self.camera.height is not None:
            cam["height"] = int(self.camera.height)
        if self.camera.width is not None:
            cam["width"] = int(self.camera.width)
        if cam:
            cfg["camera"] = cam
        noise = dict(self.start_noise) if self.start_noise is not None else {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}
        cfg.update(map=self.map_name, start_noise=noise, flight_only=True, terminate_on_lidar=False,
                   disturbance=None)
        self.nav = nav = NavSimulator(cfg)
        if not 0 <= self.start_index < len(nav.map.starts):
            raise ValueError(f"start_index {self.start_index} out of range: map {nav.map.name} has "
                             f"{len(nav.map.starts)} starts")
        nav.starts = [nav.map.starts[self.start_index]]
        nav.seed(self.seed)
        nav.reset()  # the protocol's draw of the start pose: index (of one) then the noise
        self.start_pose = tuple(float(v) for v in nav.pose())
        x, y, z, yaw = self.start_pose
        self.model, self.data = nav.model, nav.data
        self.dt = nav.decimation * self.model.opt.timestep  # one controller period
        self.rng = np.random.default_rng(self.seed)
        self.time = 0.0
        self._ticks = 0
        self.contact = False
        self.travel_distance = 0.0
        self.flight_time = 0.0
        self.end = ""
        self.events: list[tuple[float, str]] = []
        self.trajectory: list[tuple[float, float, float]] = []
        self._velocity = Velocity()
        self._cmd_at = -math.inf
        self._pending: deque = deque()  # (deliver_at, Frame)
        self._next_frame = 0  # index of the next capture
        self._next_odom = 0
        self._renderer = None
        self._noise = None
        if self.camera.depth_noise is not None:  # one estimator scale error a flight, as DepthNoise draws per episode
            from vertinav.envs.transforms import DepthNoise

            self._noise = DepthNoise(**dict(self.camera.depth_noise))
            self._noise.set_seed(np.random.SeedSequence([self.seed, DEPTH_NOISE_STREAM]))
            self._noise.max_depth = float(nav.camera.max_range)
            self._noise._new_scale(())
        self._bars = None
        self._progress, self._crossed, self._progress_at = 0.0, 0, 0
        if self.start == "air":
            self.state = FLYING
            self.trajectory.append((x, y, z))
        else:
            nav.set_pose(x, y, GROUND_Z, yaw)
            self.state = LANDED

    # ------------------------------------------------------------------ inputs
    def command(self, twist: Twist):
        """A ``cmd_vel`` (normalised) received now; flown until ``cmd_vel_timeout`` without another."""
        self._velocity = twist_to_velocity(twist, self.limits)
        self._cmd_at = self.time

    def takeoff(self):
        if self.state == LANDED:
            self.state = TAKING_OFF
            self.nav.controller.reset()
            self._event("takeoff")

    def land(self):
        if self.state in (TAKING_OFF, FLYING):
            self.state = LANDING
            self._event("land")

    def emergency(self):
        """``/bebop/reset``: the motors stop; the flight ends here."""
        if self.state in (TAKING_OFF, FLYING, LANDING):
            self._finish(EMERGENCY, "emergency")
        self._event("emergency")

    # ------------------------------------------------------------------ state
    @property
    def airborne(self) -> bool:
        return self.state in (TAKING_OFF, FLYING, LANDING)

    @property
    def ended(self) -> bool:
        """The flight is over: landed after a flight, crashed or stopped by an emergency."""
        return bool(self.end)

    def pose(self) -> np.ndarray:
        """x, y, z, yaw."""
        return self.nav.pose()

    def speed(self) -> float:
        """Horizontal speed (m/s)."""
        return float(math.hypot(self.data.qvel[0], self.data.qvel[1]))

    def setpoint(self) -> Velocity:
        """The velocity the controller flies now (hover when the last ``cmd_vel`` is too old)."""
        if self.state == FLYING:
            return self._velocity if self.time - self._cmd_at <= self.cmd_vel_timeout else Velocity()
        z = float(self.data.qpos[2])
        if self.state == TAKING_OFF:
            return Velocity(0.0, 0.0, min(self.climb_speed, max(0.1, 2.0 * (self.takeoff_height - z))))
        if self.state == LANDING:
            return Velocity(0.0, 0.0, -min(self.climb_speed, max(0.1, 2.0 * (z - GROUND_Z))))
        return Velocity()

    def _event(self, what: str):
        self.events.append((round(self.time, 6), what))

    def _finish(self, state: str, end: str):
        self.state, self.end = state, end
        self._event(end)

    # ------------------------------------------------------------------ time
    def step(self):
        """Advance one controller period: physics, contact, metrics, camera captures."""
        nav, m, d = self.nav, self.model, self.data
        if self.airborne:
            v = self.setpoint()
            last = d.qpos[:2].tolist()
            if nav.cfg["dynamics"] == "quadrotor":
                d.ctrl[:] = nav.controller(d.qpos[:7].tolist(), d.qvel[:6].tolist(), v.vx, v.wz, v.vz, self.dt)
                mujoco.mj_step(m, d, nav.decimation)
            else:
                from vertinav.envs.simulator import Action

                nav._kinematic_tick(Action("cmd", v.vx, v.wz, v.vz), self.dt)
            z = float(d.qpos[2])
            if self.state in (FLYING, LANDING):
                self.travel_distance += math.dist(d.qpos[:2].tolist(), last)
                self.flight_time += self.dt
                self.trajectory.append(tuple(d.qpos[:3].tolist()))
            if d.ncon:
                self.contact = True
                self._finish(CRASHED, "collision")
            elif self.state == TAKING_OFF and z >= self.takeoff_height - 0.03:
                self.state = FLYING
                self.trajectory.append(tuple(d.qpos[:3].tolist()))
                self._event("airborne")
            elif self.state == LANDING and z <= GROUND_Z + 0.02:
                x, y, _, yaw = nav.pose()
                nav.set_pose(x, y, GROUND_Z, yaw)
                self._finish(LANDED, "landed")
        self._ticks += 1
        self.time = self._ticks * self.dt
        self._capture()

    def run(self, seconds: float):
        """Step for ``seconds`` of simulated time (frames queue up; :meth:`pop_frames` takes them)."""
        for _ in range(int(round(seconds / self.dt))):
            self.step()

    # ------------------------------------------------------------------ sensors
    def _capture(self):
        cam = self.camera
        while self._next_frame / cam.rate_hz <= self.time + 1e-9:
            t = self._next_frame / cam.rate_hz
            self._next_frame += 1
            if cam.stop_at is not None and t >= cam.stop_at:
                continue
            if cam.drop > 0 and self.rng.random() < cam.drop:
                continue
            self._pending.append((t + cam.latency, Frame(t, self.depth(), self.render_rgb() if cam.rgb else None)))

    def depth(self) -> np.ndarray:
        """The depth sensor's frame now (``NavSimulator``'s camera, from the camera's place on the body)."""
        nav = self.nav
        x, y, z, yaw = nav.pose().tolist()
        origin = self.data.qpos[:3] + nav.camera_offset * np.array([math.cos(yaw), math.sin(yaw), 0.0])
        depth = nav.camera.render(self.model, self.data, origin, yaw, nav.drone_body)
        if self._noise is not None:
            depth = self._noise._corrupt(depth, float(self._noise.scale[0]))
        return depth

    def render_rgb(self) -> np.ndarray:
        h, w = self.camera.rgb_size
        return self.nav.render_rgb(h, w)

    def pop_frames(self) -> list[Frame]:
        """The frames whose delivery time has come, oldest first."""
        out = []
        while self._pending and self._pending[0][0] <= self.time + 1e-9:
            out.append(self._pending.popleft()[1])
        return out

    def pop_odom(self) -> Odom | None:
        """An odometry message when one is due (``odom_hz``), else None."""
        if self._next_odom / self.odom_hz > self.time + 1e-9:
            return None
        while self._next_odom / self.odom_hz <= self.time + 1e-9:
            self._next_odom += 1
        q = self.data.qpos[3:7].tolist()  # w, x, y, z
        return Odom(self.time, tuple(self.data.qpos[:3].tolist()), (q[1], q[2], q[3], q[0]),
                    tuple(self.data.qvel[:3].tolist()), tuple(self.data.qvel[3:6].tolist()))

    # ------------------------------------------------------------------ metrics
    def metrics(self) -> dict:
        """Contact, TD, T, net progress and bars crossed of the flight so far, the state and the end.

        Net progress and bar crossings are :func:`vertinav.eval.progress.circuit_progress` over the flown
        trajectory (what :func:`vertinav.eval.protocol.add_circuit_progress` computes), summed over the
        parts flown since the last call, so asking often costs no more than asking once.
        """
        from vertinav.eval.progress import circuit_progress

        if self._bars is None:
            self._bars = [self.nav.map.corridor.project(o.xy)[0] for o in self.nav.map.obstacles if o.kind == "bar"]
        new = self.trajectory[max(0, self._progress_at - 1):]
        if len(new) > 1:
            progress, crossed = circuit_progress(self.nav.map.corridor, np.array(new)[:, :2], self._bars)
            self._progress += progress
            self._crossed += crossed
            self._progress_at = len(self.trajectory)
        return {"travel_distance": self.travel_distance, "flight_time": self.flight_time,
                "net_progress": float(self._progress), "bars_crossed": int(self._crossed), "contact": self.contact,
                "state": self.state, "end": self.end, "time": self.time, "speed": self.speed(),
                "pose": [float(v) for v in self.pose()]}


# ---------------------------------------------------------------------- the launch file's node parameters
def launch_parameters(path: str | Path = LAUNCH_FILE, **args) -> dict:
    """The parameters ``ros/vertinav_bebop.launch`` gives the node, ``$(arg ...)`` resolved with the launch's
    defaults (or ``args``): ``{"envelope": {...}, "twist/max_linear": ..., "frame_timeout": ..., ...}``."""
    import yaml

    root = ET.parse(path).getroot()
    values = {a.get("name"): a.get("default") for a in root.iter("arg")}
    values.update({k: str(v) for k, v in args.items()})

    def sub(text):
        return re.sub(r"\$\(arg ([A-Za-z0-9_]+)\)", lambda m: str(values[m.group(1)]), text)

    node = next(n for n in root.iter("node") if n.get("name") == "vertinav_bebop")
    out: dict = {}
    for el in node:
        if el.tag == "param":
            out[el.get("name")] = yaml.safe_load(sub(el.get("value")))
        elif el.tag == "rosparam" and el.text:
            data = yaml.safe_load(sub(el.text))
            key = el.get("ns") or el.get("param")
            out[key] = data
    return out


# ---------------------------------------------------------------------- the headless runner
def _protocol_noise() -> dict:
    try:
        import yaml

        cfg = yaml.safe_load((Path(__file__).resolve().parents[2] / "recipes" / "config" / "evaluate.yaml").read_text())
        return dict(cfg["start_noise"])
    except (OSError, KeyError, TypeError, ValueError):
        return dict(PROTOCOL_START_NOISE)


def fly_sitl(bebop: SimBebop, checkpoint, cap_s: float, envelope: Mapping | None = None,
             launch: Mapping | None = None, watchdog_hz: float | None = None,
             on_step: Callable[[SimBebop], None] | None = None) -> dict:
    """Fly one SITL flight with the node's logic: engage at t = 0, then until the flight ends or ``cap_s``
    simulated seconds of flight time. ``launch``: the node's parameters (:func:`launch_parameters`), but for the
    inference timeout: processing takes no simulated time here (the camera's ``latency`` models the delay);
    ``envelope`` replaces the launch's envelope (e.g. the training speeds). Returns :meth:`SimBebop.metrics`
    with the controller's counters."""
    from vertinav.deploy.controller import FlightController
    from vertinav.deploy.runner import PolicyRunner

    p = dict(launch if launch is not None else launch_parameters())
    twist_scale = {k: float(p[f"twist/{k}"]) for k in ("max_linear", "max_angular", "max_vertical")}
    runner = PolicyRunner(checkpoint, envelope=dict(envelope if envelope is not None else p["envelope"]),
                          frame_timeout=float(p["frame_timeout"]), max_faults=int(p["max_faults"]),
                          twist_scale=twist_scale, inference_timeout=PROCESSING_TAKES_NO_SIM_TIME)
    ctl = FlightController(runner, bebop.command, bebop.takeoff, bebop.land,
                           takeoff_settle=float(p["takeoff_settle"]), log=lambda s: None,
                           monotonic=lambda: bebop.time)
    every = max(1, int(round(1.0 / float(watchdog_hz or p["watchdog_hz"]) / bebop.dt)))
    ctl.engage(bebop.time)
    k = 0
    while not bebop.ended and bebop.flight_time < cap_s - 1e-9:
        bebop.step()
        for f in bebop.pop_frames():
            ctl.on_frame(f.depth, f.stamp)
        k += 1
        if k % every == 0:
            ctl.on_timer(bebop.time)
        if on_step is not None:
            on_step(bebop)
        if ctl.state == "landed" and not bebop.airborne:
            break
    out = bebop.metrics()
    out.update(faults=runner.faults, dropped_frames=runner.dropped_frames, controller_state=ctl.state)
    return out


def fly_sitl_trials(checkpoint, map_name: str = "map_a", trials: int = 4, cap_s: float = 1000.0, seed: int = 1234,
                    start_noise: Mapping | None = None, camera: CameraConfig = CameraConfig(),
                    envelope: Mapping | None = None, limits: TwistLimits | None = None, method: str = "sitl",
                    start: str = "air", takeoff_settle: float | None = None, progress: bool = False) -> list[dict]:
    """N SITL trials of one agent on one map: trial ``i`` from the protocol's start pose ``i mod n`` with its
    start noise (``seed + i``, as ``DroneNavEnv`` seeds drone ``i``), the node's launch parameters, the
    policy's own simulator settings. Returns rows with :data:`~vertinav.eval.seed_table.TRIAL_COLUMNS` (and
    ``bars_crossed``, ``policy_sha256``); ``end`` is ``collision``, ``time cap``, ``landed`` or ``emergency``."""
    from vertinav.eval.protocol import policy_flight
    from vertinav.envs.maps import load_map
    from vertinav.policy import file_sha256, load_q_network

    sha = file_sha256(checkpoint)
    flight = policy_flight(load_q_network(checkpoint)[1])
    launch = launch_parameters(**({} if takeoff_settle is None else {"takeoff_settle": takeoff_settle}))
    if limits is None:
        limits = TwistLimits(*(float(launch[f"twist/{k}"]) for k in ("max_linear", "max_angular", "max_vertical")))
    n_starts = len(load_map(map_name).starts)
    noise = start_noise if start_noise is not None else _protocol_noise()
    rows = []
    for i in range(trials):
        bebop = SimBebop(map_name, i % n_starts, sim=flight["sim"], camera=camera, limits=limits, start=start,
                         start_noise=noise, seed=seed + i)
        m = fly_sitl(bebop, checkpoint, cap_s, envelope=envelope, launch=launch)
        rows.append({"map": map_name, "method": method, "trial": i, "travel_distance": m["travel_distance"],
                     "flight_time": m["flight_time"], "end": m["end"] or "time cap",
                     "net_progress": m["net_progress"], "bars_crossed": m["bars_crossed"], "policy_sha256": sha})
        if progress:
            print(f"{map_name} {method} trial {i}: TD {m['travel_distance']:.1f} m, T {m['flight_time']:.1f} s, "
                  f"{rows[-1]['end']}, net progress {m['net_progress']:.1f} m, bars {m['bars_crossed']}", flush=True)
    return rows


def load_envelope(path) -> dict:
    """An envelope YAML (a mapping of :class:`~vertinav.deploy.envelope.SafetyEnvelope` fields)."""
    import yaml

    data = yaml.safe_load(Path(path).read_text())
    if not isinstance(data, Mapping):
        raise ValueError(f"{path}: an envelope file holds a mapping of SafetyEnvelope fields")
    return dict(data)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m vertinav.deploy.sitl", description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--map", default="map_a")
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--cap", type=float, default=1000.0, help="s of simulated flight per trial (the protocol's cap)")
    ap.add_argument("--seed", type=int, default=1234)
    ap.add_argument("--method", default="sitl", help="the trials.csv method column")
    ap.add_argument("--envelope", default=None, help="envelope YAML replacing the launch file's "
                                                      "(e.g. ros/sitl_training_envelope.yaml)")
    ap.add_argument("--start", choices=("air", "ground"), default="air")
    ap.add_argument("--camera-rate", type=float, default=30.0)
    ap.add_argument("--latency", type=float, default=0.0)
    ap.add_argument("--drop", type=float, default=0.0)
    ap.add_argument("--depth-noise", type=json.loads, default=None, metavar="JSON",
                    help="DepthNoise arguments as a JSON mapping ('{}': its defaults) applied to every frame")
    ap.add_argument("--takeoff-settle", type=float, default=None)
    ap.add_argument("--out", required=True, help="trials.csv to write")
    ap.add_argument("--append", action="store_true")
    a = ap.parse_args(argv)
    import torch

    from vertinav.eval.seed_table import write_trials

    torch.set_num_threads(1)  # one small network a frame: more threads only contend

    rows = fly_sitl_trials(a.checkpoint, a.map, a.trials, a.cap, a.seed,
                           camera=CameraConfig(a.camera_rate, latency=a.latency, drop=a.drop,
                                               depth_noise=a.depth_noise),
                           envelope=load_envelope(a.envelope) if a.envelope else None, method=a.method,
                           start=a.start, takeoff_settle=a.takeoff_settle, progress=True)
    write_trials(a.out, rows, append=a.append)
    print(json.dumps({"trials": len(rows), "out": str(a.out)}))


if __name__ == "__main__":
    main()
