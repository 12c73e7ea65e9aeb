"""In-flight air disturbance: a seeded random force on the drone's centre of mass.

A real quadrotor never flies the same flight twice: drafts, its own downwash off
walls and floor, and unmodelled rotor aerodynamics push it around, and its
velocity controller has to reject the push. Without such a term the simulator
is deterministic, and a greedy policy that enters a loop (yawing left-right in
front of a pillar, ``recipes/diagnose.py``) stays in it forever; AirSim's
asynchronous physics in the paper is not deterministic
(docs/interpretations.md, "in-flight disturbance").

The force is an Ornstein-Uhlenbeck process per world axis (x, y, z): stationary
standard deviation ``force_std`` newtons, correlation time ``time_constant``
seconds, stepped exactly at the controller rate,

    f <- f exp(-dt / tau) + force_std sqrt(1 - exp(-2 dt / tau)) xi,   xi ~ N(0, 1),

and applied through MuJoCo's ``xfrc_applied`` (a Cartesian force at the body's
centre of mass). Each episode starts from the stationary distribution.
"""

from __future__ import annotations

import math

import numpy as np


class AirDisturbance:
    """Ornstein-Uhlenbeck force (N) on one body, drawn from its own generator."""

    KEYS = ("force_std", "time_constant")
    BLOCK = 64  # ticks per unrolled block

    def __init__(self, force_std: float, time_constant: float):
        for name, value in (("force_std", force_std), ("time_constant", time_constant)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"env.disturbance.{name} must be a finite number, got {value!r}")
        if force_std < 0:
            raise ValueError(f"env.disturbance.force_std must be >= 0 N, got {force_std}")
        if time_constant <= 0:
            raise ValueError(f"env.disturbance.time_constant must be > 0 s, got {time_constant}")
        self.force_std, self.time_constant = float(force_std), float(time_constant)
        self.rng = np.random.default_rng()
        self.force = np.zeros(3)
        self._unroll: dict = {}  # (ticks, dt) -> the unrolled recursion's two matrices

    @classmethod
    def from_config(cls, cfg) -> AirDisturbance | None:
        """``None`` (off) or a mapping with exactly ``force_std`` and ``time_constant``."""
        if cfg is None:
            return None
        if not hasattr(cfg, "keys"):
            raise ValueError(f"env.disturbance: expected null or {{force_std: N, time_constant: s}}, got {cfg!r}")
        unknown, missing = set(cfg) - set(cls.KEYS), set(cls.KEYS) - set(cfg)
        if unknown or missing:
            raise ValueError(f"env.disturbance: unknown key(s) {sorted(unknown)}, missing {sorted(missing)}; "
                             f"expected exactly {list(cls.KEYS)}")
        return cls(cfg["force_std"], cfg["time_constant"])

    def seed(self, seed: int | None):
        # a stream apart from the start-pose generator: turning the disturbance on
        # leaves every trial's start pose as it was
        self.rng = np.random.default_rng(None if seed is None else [int(seed), 0xD157])

    def reset(self):
        self.force = self.force_std * self.rng.standard_normal(3)

    def forces(self, ticks: int, dt: float) -> np.ndarray:
        """The force (N, world frame) for each of the next ``ticks`` controller periods of ``dt`` s.

        The recursion unrolled: ``f_k = decay^k f_0 + kick sum_{j<=k} decay^(k-j) xi_j``, one
        small matrix product per block of at most ``BLOCK`` ticks (an env step is 20) instead
        of a Python loop over the ticks.
        """
        out = np.empty((ticks, 3))
        for lo in range(0, ticks, self.BLOCK):
            n = min(self.BLOCK, ticks - lo)
            carry, mix = self._unrolled(n, dt)
            out[lo:lo + n] = carry * self.force + mix @ self.rng.standard_normal((n, 3))
            self.force = out[lo + n - 1].copy()
        return out

    def _unrolled(self, n: int, dt: float):
        key = (n, dt)
        if key not in self._unroll:
            decay = math.exp(-dt / self.time_constant)
            k = np.arange(n)
            lag = k[:, None] - k[None, :]
            kick = self.force_std * math.sqrt(1.0 - decay * decay)
            self._unroll[key] = ((decay ** (k + 1.0))[:, None],
                                 np.where(lag >= 0, kick * decay ** np.maximum(lag, 0), 0.0))
        return self._unroll[key]
