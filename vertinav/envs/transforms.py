"""Observation transforms: depth -> normalised image, a monocular-depth noise model.

Frame stacking is TorchRL's ``CatFrames`` (6 frames, §IV-A); see ``make_env``.
"""

from __future__ import annotations

import cv2
import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite
from torchrl.envs import Transform

from vertinav.checks import number_rule
from vertinav.envs.config import MAX_CAMERA_SIDE, ConfigError, check_choice, check_number, is_list, short

#: ``DepthToImage`` modes: ``scale`` (near dark) or ``invert`` (near bright, disparity-like)
DEPTH_MODES = ("scale", "invert")
#: the depth range (m) mapped to 0..255 unless a config says otherwise: the recipe's, the camera's 6 m range
MIN_DEPTH, MAX_DEPTH = 0.1, 6.0
MAX_DEPTH_LIMIT = 1000.0  # m, the largest depth either end of the range may be


def depth_range_rules(min_open: bool = False) -> dict[str, str]:
    """The words of :func:`check_depth_range`'s rule, key by key, as ``--help`` prints them."""
    return {"min_depth": f"{number_rule(0.0, MAX_DEPTH_LIMIT, low_open=min_open)} m",
            "max_depth": f"> min_depth, {number_rule(0.0, MAX_DEPTH_LIMIT, low_open=True)} m"}


def check_depth_range(where: str, min_depth, max_depth, min_open: bool = False) -> tuple[float, float]:
    """``(min_depth, max_depth)`` as floats, or ``ConfigError``: finite, ``0 <= min_depth < max_depth <= 1000`` m.

    The one check of the depth range: :class:`DepthToImage` applies it, and the configs that build
    one (``make_env``'s ``image``, the training recipe's ``env.image``), the depth estimator
    (``vertinav.deploy.depth_estimation``) and a recording's metadata call it with their key names.
    ``min_open``: ``min_depth`` must be > 0 (a depth estimator's range), not only >= 0.
    """
    lo = check_number(f"{where}.min_depth", min_depth, low=0.0, high=MAX_DEPTH_LIMIT, low_open=min_open, unit="m")
    hi = check_number(f"{where}.max_depth", max_depth, low=0.0, high=MAX_DEPTH_LIMIT, low_open=True, unit="m")
    if not lo < hi:
        raise ConfigError(f"{where}.max_depth={short(hi)}: must be > {where}.min_depth ({short(lo)}): the depth range "
                          "needs min_depth < max_depth")
    return lo, hi


def check_image_size(where: str, size, null: str = "null") -> tuple[int, int] | None:
    """``None`` or ``(height, width)`` in pixels, each in ``[1, MAX_CAMERA_SIDE]``, or ``ConfigError``.

    ``null``: how the message names no size (``null`` in a config, ``None`` in Python)."""
    if size is None:
        return None
    if not is_list(size) or len(size) != 2:
        pair = "[height, width]" if null == "null" else "(height, width)"
        raise ConfigError(f"{where} must be {null} or {pair}, got {size!r:.60}")
    return tuple(check_number(f"{where}[{i}]", v, low=1, high=MAX_CAMERA_SIDE, integer=True, unit="pixels")
                 for i, v in enumerate(size))


class DepthToImage(Transform):
    """Metric depth [*, H, W] -> normalised uint8 image [*, 1, h, w].

    ``mode="scale"``: 0 at ``min_depth``, 255 at ``max_depth``; ``mode="invert"``:
    255 near, 0 far (disparity-like, as monocular estimators such as MiDaS output).
    Depth is clipped to [min_depth, max_depth] first, and resized with OpenCV
    (``INTER_AREA``) when ``size`` differs from the camera's. uint8 keeps the
    replay buffer small (see docs/training.md).
    """

    def __init__(self, in_key="depth", out_key="pixels", min_depth: float = MIN_DEPTH, max_depth: float = MAX_DEPTH,
                 mode: str = "scale", size: tuple[int, int] | None = None, where: str | None = None):
        super().__init__(in_keys=[in_key], out_keys=[out_key])
        # where: the config section errors name (make_env passes ``make_env.image``); None: the arguments
        null = "None" if where is None else "null"
        where = "DepthToImage" if where is None else where
        check_choice(f"{where}.mode", mode, DEPTH_MODES)
        min_depth, max_depth = check_depth_range(where, min_depth, max_depth)
        size = check_image_size(f"{where}.size", size, null=null)
        self.min_depth, self.max_depth, self.mode = float(min_depth), float(max_depth), mode
        self.size = size

    def _apply_transform(self, depth: torch.Tensor) -> torch.Tensor:
        x = (depth.clamp(self.min_depth, self.max_depth) - self.min_depth) / (self.max_depth - self.min_depth)
        if self.mode == "invert":
            x = 1.0 - x
        if self.size is not None and tuple(x.shape[-2:]) != self.size:
            flat = x.reshape(-1, *x.shape[-2:]).cpu().numpy()
            h, w = self.size
            out = np.stack([cv2.resize(f, (w, h), interpolation=cv2.INTER_AREA) for f in flat])
            x = torch.from_numpy(out).reshape(*x.shape[:-2], h, w)
        return (x * 255.0 + 0.5).to(torch.uint8).unsqueeze(-3)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        src = observation_spec[self.in_keys[0]]
        h, w = self.size if self.size is not None else src.shape[-2:]
        observation_spec[self.out_keys[0]] = Bounded(0, 255, (*src.shape[:-2], 1, h, w), dtype=torch.uint8,
                                                     device=src.device)
        return observation_spec


class DepthNoise(Transform):
    """Corrupts metric depth the way a monocular depth estimator does (sim-to-real).

    Per episode: a global scale error ``s ~ U(1 - scale_error, 1 + scale_error)``
    (monocular depth is only known up to scale). Per frame: blur across depth
    edges (estimators smear object boundaries), multiplicative Gaussian noise that
    grows with depth, and holes (pixels dropped to ``hole_value``).
    """

    def __init__(self, in_key="depth", scale_error: float = 0.15, edge_blur: int = 5, edge_threshold: float = 0.5,
                 noise_std: float = 0.03, hole_prob: float = 0.01, hole_value: float = 0.0, seed: int | None = None,
                 where: str | None = None):
        super().__init__(in_keys=[in_key], out_keys=[in_key])
        # the one check of these arguments; where: the config section errors name (make_env passes
        # ``make_env.depth_noise``); None: the arguments, as ``DepthNoise <name>``
        def name(key: str) -> str:
            return f"DepthNoise {key}" if where is None else f"{where}.{key}"

        scale_error = check_number(name("scale_error"), scale_error, low=0.0, high=0.99)
        edge_blur = check_number(name("edge_blur"), edge_blur, low=0, high=101, integer=True)
        if edge_blur and edge_blur % 2 == 0:
            raise ConfigError(f"{name('edge_blur')} must be 0 (off) or odd (an OpenCV kernel size), got {edge_blur}")
        edge_threshold = check_number(name("edge_threshold"), edge_threshold, low=0.0, high=1000.0)
        noise_std = check_number(name("noise_std"), noise_std, low=0.0, high=10.0)
        hole_prob = check_number(name("hole_prob"), hole_prob, low=0.0, high=1.0)
        hole_value = check_number(name("hole_value"), hole_value, low=0.0, high=1000.0, unit="m")
        if seed is not None:
            seed = check_number(name("seed"), seed, low=0, high=2**63 - 1, integer=True)
        self.scale_error, self.edge_blur, self.edge_threshold = scale_error, edge_blur, edge_threshold
        self.noise_std, self.hole_prob, self.hole_value = noise_std, hole_prob, hole_value
        self.rng = np.random.default_rng(seed)
        self.fixed_seed = seed is not None  # a seed of its own: the env's seed leaves it (see NavEnv.set_seed)
        self.scale = None
        self.max_depth = None  # the depth spec's upper bound, read in transform_observation_spec

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        # the corrupted depth stays inside the camera's range (estimators saturate too)
        self.max_depth = float(observation_spec[self.in_keys[0]].space.high.max())
        return observation_spec

    def set_seed(self, seed: int | np.random.SeedSequence | None):
        self.rng = np.random.default_rng(seed)
        self.scale = None  # the next reset draws each drone's scale error from the new generator

    def _new_scale(self, batch_shape):
        self.scale = self.rng.uniform(1 - self.scale_error, 1 + self.scale_error, size=batch_shape or (1,))

    def _corrupt(self, frame: np.ndarray, scale: float) -> np.ndarray:
        out = frame * scale
        if self.edge_blur:
            blurred = cv2.GaussianBlur(out, (self.edge_blur, self.edge_blur), 0)
            gx, gy = cv2.Sobel(out, cv2.CV_32F, 1, 0), cv2.Sobel(out, cv2.CV_32F, 0, 1)
            edges = np.hypot(gx, gy) > self.edge_threshold
            out = np.where(edges, blurred, out)
        if self.noise_std:
            out = out * (1.0 + self.noise_std * self.rng.standard_normal(out.shape).astype(np.float32))
        if self.hole_prob:
            out[self.rng.random(out.shape) < self.hole_prob] = self.hole_value
        return np.clip(out, 0.0, self.max_depth if self.max_depth is not None else np.inf).astype(np.float32)

    def _apply_transform(self, depth: torch.Tensor) -> torch.Tensor:
        batch = tuple(depth.shape[:-2])
        if self.scale is None or self.scale.shape != (batch or (1,)):
            self._new_scale(batch)
        flat = depth.reshape(-1, *depth.shape[-2:]).cpu().numpy()
        scales = self.scale.reshape(-1)
        out = np.stack([self._corrupt(f, float(s)) for f, s in zip(flat, scales)])
        return torch.from_numpy(out).reshape(depth.shape)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        batch = tuple(tensordict_reset.batch_size)
        if self.scale is None or self.scale.shape != (batch or (1,)):
            self._new_scale(batch)
        else:  # new scale only for the envs that reset
            fresh = self.rng.uniform(1 - self.scale_error, 1 + self.scale_error, size=self.scale.shape)
            mask = tensordict.get("_reset", None) if tensordict is not None else None
            mask = np.ones(self.scale.shape, bool) if mask is None else mask.reshape(self.scale.shape).cpu().numpy()
            self.scale = np.where(mask, fresh, self.scale)
        return self._call(tensordict_reset)
