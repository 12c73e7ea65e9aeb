"""The flight controller against misbehaving ROS clocks: its safety timing is the monotonic clock's.

Each flight is simulated event by event on a monotonic timeline (a camera, the 20 Hz watchdog, the
engage command). Every call gives the controller the ROS time of that moment, read from a clock
schedule that steps, jitters, runs fast, slow, paused or backwards, or returns garbage. Whatever the
ROS clock does, while frames flow the drone flies exactly as it does with a perfect clock; when they
stop it hovers within ``frame_timeout`` and lands within ``max_faults * frame_timeout`` (docs/deploy.md
§3), and no command is sent longer than ``frame_timeout`` after the frame it was decided on.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from vertinav.deploy import PolicyRunner, Twist
from vertinav.deploy.controller import FLYING, LANDED, FlightController
from vertinav.envs import DEFAULT_ACTIONS

H, W, T = 36, 48, 6
TICK = 0.05  # the node's watchdog: 20 Hz
EPS = 1e-9
SCHEDULES = 240
KINDS = ("step", "jitter", "fast", "slow", "paused", "backwards", "garbage")


class PooledQ(torch.nn.Module):
    """A cheap stand-in Q network (thousands of inferences here): the greedy action depends on the frames."""

    def __init__(self):
        super().__init__()
        torch.manual_seed(1)
        self.fc = torch.nn.Linear(T * 4 * 4, len(DEFAULT_ACTIONS))

    def forward(self, x):
        pooled = x.float().reshape(-1, T, 4, H // 4, 4, W // 4).mean((3, 5)) / 255.0
        return self.fc(pooled.flatten(1)) * 30.0


@pytest.fixture(scope="module")
def network():
    net = PooledQ()
    info = {"config": {}, "frames": T, "height": H, "width": W, "actions": DEFAULT_ACTIONS,
            "image": {"min_depth": 0.1, "max_depth": 6.0, "mode": "scale", "size": None}}
    return net, info


def _frame(k):
    """Depth frames that differ enough for the greedy action to change: a wall at a random depth and side."""
    rng = np.random.default_rng(k)
    depth = rng.uniform(0.2, 6.0, (H, W)).astype(np.float32)
    side = slice(0, W // 2) if k % 2 else slice(W // 2, W)
    depth[:, side] = rng.uniform(0.3, 2.0) + rng.uniform(0.0, 0.1, (H, W // 2))
    return depth


FRAMES = [_frame(k) for k in range(16)]


def _runner(network):
    # inference_timeout is real time, not under test here: a loaded machine must not change the decisions
    return PolicyRunner.from_network(*network, inference_timeout=60.0)


class RosClock:
    """ROS time as a function of monotonic time: ``base + rate * t + steps + per-read jitter`` (or garbage)."""

    def __init__(self, rng=None, t0=0.0, t1=1.0, kinds=None):
        self.base, self.rate, self.steps, self.jitter, self.garbage = 0.0, 1.0, [], None, 0.0
        self.kinds = set()
        self._reads = 0
        if rng is None:
            return  # a perfect clock: ROS time is monotonic time
        self.rng = rng
        self.base = float(rng.uniform(0.0, 1e6))
        kinds = kinds if kinds is not None else {k for k in KINDS if rng.random() < 0.35}
        if not kinds:
            kinds = {KINDS[int(rng.integers(len(KINDS)))]}
        self.kinds = set(kinds)
        rates = [r for k, r in (("fast", rng.uniform(1.2, 20.0)), ("slow", rng.uniform(0.05, 0.8)),
                                ("paused", 0.0), ("backwards", -rng.uniform(0.2, 3.0))) if k in kinds]
        if rates:
            self.rate = float(rates[int(rng.integers(len(rates)))])
        if "step" in kinds or ("backwards" in kinds and self.rate > 0):
            n = int(rng.integers(1, 4))
            sizes = rng.uniform(0.3, 100.0, n) * rng.choice([-1.0, 1.0], n)
            if "backwards" in kinds:
                sizes = -np.abs(sizes)
            self.steps = sorted(zip(rng.uniform(t0, t1, n).tolist(), sizes.tolist()))
        if "jitter" in kinds:
            self.jitter = ("issue" if rng.random() < 0.3 else float(rng.uniform(0.3, 3.0)))
        if "garbage" in kinds:
            self.garbage = float(rng.uniform(0.02, 0.3))

    def __call__(self, t: float) -> float:
        self._reads += 1
        if self.garbage and self.rng.random() < self.garbage:
            return [math.nan, math.inf, -5.0, 1e300][int(self.rng.integers(4))]
        ros = self.base + self.rate * t + sum(size for at, size in self.steps if t >= at)
        if self.jitter == "issue":  # +1 s / +2 s, read after read
            ros += 1.0 + self._reads % 2
        elif self.jitter is not None:
            ros += float(self.rng.uniform(-self.jitter, self.jitter))
        return ros


class Flight:
    """One simulated flight: what the controller published, and when (monotonic time)."""

    def __init__(self, runner, clock, settle, **kwargs):
        self.mono = 0.0
        self.twists, self.events, self.commands, self.logs = [], [], [], []
        self.flying_at = None  # when the controller began to fly the policy
        self.clock = clock
        self.ctl = FlightController(runner, lambda tw: self.twists.append((self.mono, tw)),
                                    lambda: self.events.append((self.mono, "takeoff")),
                                    lambda: self.events.append((self.mono, "land")), takeoff_settle=settle,
                                    log=self.logs.append, monotonic=lambda: self.mono, **kwargs)

    def at(self, t, what, *args):
        self.mono = t
        ros = self.clock(t)
        if what == "engage":
            cmd = self.ctl.engage(ros)
        elif what == "timer":
            cmd = self.ctl.on_timer(ros)
        else:
            cmd = self.ctl.on_frame(args[0], ros)
        if cmd is not None:
            self.commands.append((t, what, cmd.status, cmd.reason, cmd.twist))
        if self.flying_at is None and self.ctl.state == FLYING:
            self.flying_at = t
        return cmd

    def land_times(self):
        return [t for t, e in self.events if e == "land"]


def _fly(network, clock, schedule):
    """Runs one schedule: ``engage``, ``settle``, frame times, watchdog phase, end. Returns the Flight."""
    f = Flight(_runner(network), clock, schedule["settle"])
    events = [(t, 0, "frame", k) for k, t in enumerate(schedule["frames"])]
    t = schedule["phase"]
    while t < schedule["end"]:
        events.append((t, 1, "timer", None))
        t += TICK
    events.append((schedule["engage"], -1, "engage", None))
    for t, _, what, k in sorted(events):
        if what == "frame":
            f.at(t, "frame", FRAMES[k % len(FRAMES)])
        else:
            f.at(t, what)
    return f


def _schedule(rng):
    """A monotonic timeline: a camera (with a pause, sometimes), engage, a settle, the camera stopping."""
    engage = 1.0 + float(rng.uniform(0.0, 0.5))
    settle = float(rng.choice([0.0, 0.3, 1.0, 2.0]))
    fps = float(rng.choice([15.0, 30.0, 60.0]))
    stop = engage + float(rng.uniform(0.0, settle + 4.0))
    times = np.arange(0.0, stop, 1.0 / fps)
    if rng.random() < 0.3:  # the camera pauses for less than the landing time, then resumes
        gap_at = float(rng.uniform(engage, stop + 1.0))
        gap = float(rng.uniform(0.2, 1.5))
        times = np.concatenate([times[times < gap_at], times[times >= gap_at] + gap])
    times = times + rng.uniform(0.0, 0.2 / fps, len(times))  # arrival jitter
    flying = engage + settle
    end = max(float(times[-1]) if len(times) else 0.0, flying) + 2.5 + 1.0
    return {"engage": engage, "settle": settle, "frames": times.tolist(), "phase": float(rng.uniform(0, TICK)),
            "end": end, "flying": flying}


def _check_safety(f: Flight, schedule, frame_timeout, max_faults):
    """The rules of docs/deploy.md §3 on one flight, in monotonic time."""
    ok = [(t, tw) for t, what, status, _, tw in f.commands if what == "frame" and status == "ok"]
    # no command is sent longer than frame_timeout after the frame it was decided on
    for t, tw in f.twists:
        if tw == Twist():
            continue
        last = [c for c in f.commands if c[0] <= t]
        assert last and last[-1][2] == "ok" and last[-1][4] == tw, (t, tw, last[-3:])
        assert t - last[-1][0] <= frame_timeout + EPS, (t, last[-1])
    lands = f.land_times()
    assert len(lands) == 1, f.events
    land = lands[0]
    assert not [t for t, _ in f.twists if t > land], "a command after land"
    # no frame flown for frame_timeout (the camera stopped or paused): hover by the next watchdog call
    assert f.flying_at is not None and f.flying_at <= schedule["flying"] + TICK + EPS
    flown = [t for t, _ in ok if t >= f.flying_at]
    for t_ok, t_next in zip(flown, flown[1:] + [math.inf]):
        if t_next - t_ok > frame_timeout + TICK:
            zero = [t for t, tw in f.twists if t > t_ok and tw == Twist()]
            assert zero and zero[0] <= t_ok + frame_timeout + TICK + EPS, (t_ok, zero[:1])
    frames = schedule["frames"]
    # land within max_faults * frame_timeout of the last frame (or of the watchdog's start after takeoff)
    last_frame = frames[-1] if frames else 0.0
    start = max(last_frame, schedule["flying"] + TICK)
    assert land <= start + max_faults * frame_timeout + TICK + EPS, (land, start)
    assert land >= min(last_frame, schedule["flying"] + max_faults * frame_timeout) - EPS, (land, last_frame)


def _schedules():
    rng = np.random.default_rng(20240553)
    out = []
    for i in range(SCHEDULES):
        sched = _schedule(rng)
        kinds = [KINDS[i % len(KINDS)]] if i < 2 * len(KINDS) else None  # every kind alone, twice, first
        clock = RosClock(np.random.default_rng([20240553, i]), 0.0, sched["end"], kinds=kinds)
        out.append((sched, clock))
    return out


def test_the_clock_schedules_cover_every_kind():
    scheds = _schedules()
    assert len(scheds) >= 200
    for kind in KINDS:
        assert sum(kind in c.kinds for _, c in scheds) >= 20, kind
    assert sum(c.jitter == "issue" for _, c in scheds) >= 10
    assert sum(not any(t > s["flying"] for t in s["frames"]) for s, _ in scheds) >= 5  # never a frame in flight
    # the same schedules every time
    again = _schedules()
    assert [(s["frames"], c.steps, c.rate, c.jitter) for s, c in scheds] == \
           [(s["frames"], c.steps, c.rate, c.jitter) for s, c in again]


def test_the_ros_clock_never_changes_a_decision_and_frames_stopping_hover_then_land(network):
    """>= 200 seeded clock schedules: the same flight as with a perfect clock; hover and land in time."""
    failures, flown = [], set()
    for i, (sched, clock) in enumerate(_schedules()):
        ref = _fly(network, RosClock(), sched)
        got = _fly(network, clock, sched)
        runner = got.ctl.runner
        flown.update(c[4] for c in ref.commands if c[2] == "ok")
        try:
            _check_safety(ref, sched, runner.frame_timeout, runner.max_faults)
            _check_safety(got, sched, runner.frame_timeout, runner.max_faults)
            assert got.twists == ref.twists and got.events == ref.events
            assert [c[:4] for c in got.commands] == [c[:4] for c in ref.commands]
        except AssertionError as err:
            failures.append(f"schedule {i} {sorted(clock.kinds)} rate {clock.rate:.2f} steps "
                            f"{[(round(a, 2), round(s, 1)) for a, s in clock.steps]} jitter {clock.jitter}: {err}")
    assert not failures, f"{len(failures)} of {SCHEDULES} schedules failed; first: " + "\n".join(failures[:3])
    assert len(flown) >= 3  # the policy's commands change with the frames: the comparison means something


def test_a_ros_clock_that_steps_then_jitters_neither_freezes_nor_blinds_the_controller(network):
    """The ROS clock steps +5 s at 3 s, then reads +1 s / +2 s off by turns; the camera stops at 10 s."""
    runner = _runner(network)
    reads = [0]

    def ros(t):
        reads[0] += 1
        return 1000.0 + t + (5.0 + 1.0 + reads[0] % 2 if t >= 3.0 else 0.0)

    sched = {"engage": 0.0, "settle": 0.0, "frames": np.arange(0.0, 10.0, 1 / 30).tolist(), "phase": 0.0,
             "end": 60.0, "flying": 0.0}
    f = Flight(runner, ros, 0.0)
    events = sorted([(t, 0, "frame", k) for k, t in enumerate(sched["frames"])]
                    + [(k * TICK, 1, "timer", None) for k in range(int(60.0 / TICK))] + [(0.0, -1, "engage", None)])
    for t, _, what, k in events:
        f.at(t, what, *([FRAMES[k % len(FRAMES)]] if what == "frame" else []))
    flown = [t for t, what, status, _, _ in f.commands if what == "frame" and status == "ok"]
    assert sum(3.0 <= t < 10.0 for t in flown) >= 0.9 * 7.0 * 5  # the policy flies on at 5 Hz
    stale = [(t, tw) for t, tw in f.twists if t > 10.0 + runner.frame_timeout and tw != Twist()]
    assert stale == []  # nothing is repeated past frame_timeout
    assert f.ctl.state == LANDED and len(f.land_times()) == 1
    assert f.land_times()[0] <= 10.0 + runner.max_faults * runner.frame_timeout + TICK
    _check_safety(f, sched, runner.frame_timeout, runner.max_faults)


def test_a_slow_depth_estimate_is_not_a_clock_step(network):
    """Estimation takes 0.15 s while the watchdog ticks on: the frame flies; nothing counts as a clock step."""
    runner = _runner(network)
    ticks = []

    def slow_estimate(rgb):  # the watchdog thread runs while the estimator works
        for _ in range(3):
            f.mono = round(f.mono + TICK, 6)
            ticks.append(f.ctl.on_timer(f.clock(f.mono)))
        return FRAMES[int(rgb[0, 0, 0]) % len(FRAMES)]

    f = Flight(runner, RosClock(), 0.0, estimator=slow_estimate)
    f.at(0.0, "engage")
    f.at(0.0, "timer")
    statuses = []
    for k in range(10):
        t = round(f.mono + 0.05, 6)  # frames every 0.2 s: 0.05 s wait + 0.15 s of estimation
        cmd = f.at(t, "frame", np.full((4, 4, 3), k, np.uint8))
        statuses.append(None if cmd is None else (cmd.status, cmd.reason))
    assert statuses == [("ok", "")] * 10 and runner.stats.clock_steps == 0 and runner.faults == 0
    # before the first frame is flown the watchdog hovers (no_frame); after it, every frame is fresh
    assert [(c.status, c.reason) for c in ticks[:3]] == [("hover", "no_frame")] * 3 and ticks[3:] == [None] * 27
    sent = [tw for _, tw in f.twists]  # hover at the start and while frame 0 is estimated, then 10 + 27 commands
    assert f.ctl.state == FLYING and sent[:4] == [Twist()] * 4 and len(sent) == 4 + 37 and Twist() not in sent[4:]
