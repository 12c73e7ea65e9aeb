"""Monocular depth for deployment: RGB camera frames -> metric depth (paper §VI).

The policy is trained on metric depth (``DepthToImage`` in ``scale`` mode, 0.1..6 m).
On the real drone the Bebop's RGB stream goes through a monocular depth network
first. :class:`RGBToDepth` is a TorchRL transform around any estimator (a callable
``rgb [H, W, 3] uint8 -> depth [h, w] float32 metres``); :class:`OnnxDepthEstimator`
runs an ONNX export of MiDaS small or Depth-Anything small on the CPU with
onnxruntime.

MiDaS and Depth-Anything output **relative inverse depth** (disparity up to an
unknown scale and shift). It is turned into metres with

    depth = 1 / (scale * out + shift),   clipped to [min_depth, max_depth]

where ``scale`` and ``shift`` are fitted once for the camera and the model
(:func:`fit_inverse_depth`, docs/deploy.md "Calibrating the depth model"). For a
model that outputs metric depth, ``output="metric"`` uses
``depth = scale * out + shift``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from vertinav.envs.transforms import MAX_DEPTH, MIN_DEPTH, check_depth_range

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
OUTPUT_MODES = ("relative_inverse", "metric")


def inverse_to_metric(out: np.ndarray, scale: float, shift: float, min_depth: float, max_depth: float) -> np.ndarray:
    """``1 / (scale * out + shift)`` clipped to ``[min_depth, max_depth]``; NaN stays NaN.

    Where ``scale * out + shift <= 1 / max_depth`` (far, or a negative disparity) the
    depth is ``max_depth``.
    """
    inv = scale * out.astype(np.float32) + np.float32(shift)
    inv = np.maximum(inv, np.float32(1.0 / max_depth))  # np.maximum keeps NaN
    return np.clip(1.0 / inv, min_depth, max_depth).astype(np.float32)


def fit_inverse_depth(out_values, depths) -> tuple[float, float]:
    """Least-squares ``scale, shift`` so that ``1 / depth ~ scale * out + shift``.

    ``out_values``: the model's raw output at a few pixels (e.g. a wall patch seen
    from several measured distances); ``depths``: the tape-measured distances (m).
    """
    x = np.asarray(out_values, dtype=np.float64).reshape(-1)
    d = np.asarray(depths, dtype=np.float64).reshape(-1)
    if x.shape != d.shape or x.size < 2:
        raise ValueError(f"need as many (>= 2) model outputs as depths, got {x.size} and {d.size}")
    if (d <= 0).any():
        raise ValueError("depths must be > 0 m")
    a = np.stack([x, np.ones_like(x)], axis=1)
    (scale, shift), *_ = np.linalg.lstsq(a, 1.0 / d, rcond=None)
    return float(scale), float(shift)


class OnnxDepthEstimator:
    """An ONNX monocular depth model on CPU: ``rgb [H, W, 3] uint8 -> depth [H, W] float32`` metres.

    The model takes one float32 input ``[1, 3, h, w]`` (RGB, normalised with ``mean``
    and ``std`` after scaling to [0, 1]) and returns ``[1, h, w]`` or ``[1, 1, h, w]``;
    that is the layout of the usual MiDaS small (256 x 256) and Depth-Anything small
    (518 x 518) exports (docs/deploy.md says how to export one). The output is converted
    to metres (``output="relative_inverse"``: ``1 / (scale * out + shift)``; ``"metric"``:
    ``scale * out + shift``), clipped to ``[min_depth, max_depth]``, then resized to the
    input image's size (or to ``output_size``).

    Raises ``FileNotFoundError`` when ``model_path`` is missing, ``ValueError`` when
    the file is not a loadable ONNX model or its input does not have the expected
    ``[1, 3, h, w]`` shape (``input_size`` must match static spatial dimensions).
    """

    def __init__(self, model_path, input_size: tuple[int, int] = (256, 256), output: str = "relative_inverse",
                 scale: float = 1.0, shift: float = 0.0, min_depth: float = MIN_DEPTH,
                 max_depth: float = MAX_DEPTH,
                 mean: Sequence[float] = IMAGENET_MEAN, std: Sequence[float] = IMAGENET_STD,
                 output_size: tuple[int, int] | None = None, threads: int | None = None):
        try:
            import onnxruntime as ort
        except ImportError as err:  # pragma: no cover - depends on the install
            raise ImportError("OnnxDepthEstimator needs onnxruntime: pip install onnxruntime") from err
        self.model_path = Path(model_path)
        self.input_size = (int(input_size[0]), int(input_size[1]))
        expected = f"float32 [1, 3, {self.input_size[0]}, {self.input_size[1]}] (N, RGB, H, W)"
        self.expected_input = expected
        if not self.model_path.is_file():
            raise FileNotFoundError(f"depth model {self.model_path} does not exist; expected an ONNX export "
                                    f"of MiDaS small / Depth-Anything small taking {expected} (docs/deploy.md)")
        if output not in OUTPUT_MODES:
            raise ValueError(f"output must be one of {OUTPUT_MODES}, got {output!r}")
        # the depth range's one rule (a ConfigError, a ValueError), with min_depth > 0 for an estimator
        min_depth, max_depth = check_depth_range("OnnxDepthEstimator", min_depth, max_depth, min_open=True)
        if not (np.isfinite(scale) and np.isfinite(shift)) or scale == 0:
            raise ValueError(f"scale must be finite and non-zero and shift finite, got {scale}, {shift}")
        self.output, self.scale, self.shift = output, float(scale), float(shift)
        self.min_depth, self.max_depth = float(min_depth), float(max_depth)
        self.mean = np.asarray(mean, np.float32).reshape(3, 1, 1)
        self.std = np.asarray(std, np.float32).reshape(3, 1, 1)
        self.output_size = tuple(output_size) if output_size is not None else None
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = int(threads)
            opts.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(str(self.model_path), sess_options=opts,
                                                providers=["CPUExecutionProvider"])
        except Exception as err:  # noqa: BLE001 -- onnxruntime raises its own exception types
            raise ValueError(f"depth model {self.model_path} is not a loadable ONNX model: {err}") from err
        inputs = self.session.get_inputs()
        if len(inputs) != 1:
            raise ValueError(f"depth model {self.model_path} has {len(inputs)} inputs "
                             f"{[i.name for i in inputs]}; expected one input {expected}")
        inp = inputs[0]
        shape = list(inp.shape)
        static = [d if isinstance(d, int) else None for d in shape]
        problems = []
        if len(shape) != 4:
            problems.append(f"rank {len(shape)}, not 4")
        else:
            if static[1] is not None and static[1] != 3:
                problems.append(f"{static[1]} channel(s), not 3 (RGB)")
            if static[0] not in (None, 1):
                problems.append(f"batch {static[0]}, not 1")
            for k, name in ((2, "height"), (3, "width")):
                if static[k] is not None and static[k] != self.input_size[k - 2]:
                    problems.append(f"{name} {static[k]} but input_size gives {self.input_size[k - 2]}")
        if inp.type not in ("tensor(float)",):
            problems.append(f"element type {inp.type}, not tensor(float)")
        if problems:
            raise ValueError(f"depth model {self.model_path}: input '{inp.name}' has shape {shape} "
                             f"({'; '.join(problems)}); expected {expected}")
        self.input_name = inp.name
        self.output_name = self.session.get_outputs()[0].name

    def preprocess(self, rgb: np.ndarray) -> np.ndarray:
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[-1] != 3:
            raise ValueError(f"expected an RGB image [H, W, 3], got shape {rgb.shape}")
        h, w = self.input_size
        img = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA if rgb.shape[0] > h else cv2.INTER_LINEAR)
        x = img.astype(np.float32).transpose(2, 0, 1) / 255.0
        x = (x - self.mean) / self.std
        return np.ascontiguousarray(x[None], dtype=np.float32)

    def raw(self, rgb: np.ndarray) -> np.ndarray:
        """The model's output ``[h, w]`` at its own resolution (for calibration)."""
        out = self.session.run([self.output_name], {self.input_name: self.preprocess(rgb)})[0]
        out = np.asarray(out, dtype=np.float32)
        if out.ndim == 4 and out.shape[:2] == (1, 1):
            out = out[0, 0]
        elif out.ndim == 3 and out.shape[0] == 1:
            out = out[0]
        elif out.ndim != 2:
            raise ValueError(f"depth model {self.model_path} returned shape {out.shape}; expected [1, h, w] "
                             f"or [1, 1, h, w]")
        return out

    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        rgb = np.asarray(rgb)
        out = self.raw(rgb)
        if self.output == "relative_inverse":
            depth = inverse_to_metric(out, self.scale, self.shift, self.min_depth, self.max_depth)
        else:
            depth = np.clip(self.scale * out + self.shift, self.min_depth, self.max_depth).astype(np.float32)
        # resized in metres (as training's DepthToImage resizes depth): INTER_AREA when shrinking
        h, w = self.output_size if self.output_size is not None else rgb.shape[:2]
        if depth.shape != (h, w):
            shrink = h < depth.shape[0] and w < depth.shape[1]
            depth = cv2.resize(depth, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
        return depth


class RGBToDepth(Transform):
    """TorchRL transform: ``rgb`` ``[*, H, W, 3]`` uint8 -> ``depth`` ``[*, h, w]`` float32 metres.

    ``estimator``: any callable ``np.ndarray [H, W, 3] uint8 -> np.ndarray [h, w]``
    (metres), e.g. an :class:`OnnxDepthEstimator`; it is applied image by image.
    ``out_size``: (h, w) to resize the estimate to (``cv2.INTER_AREA``), e.g. the
    policy's 36 x 48; default the estimator's output size. The spec's output shape is
    ``out_size``, else the estimator's ``output_size`` attribute, else the input's H, W.
    """

    def __init__(self, estimator: Callable[[np.ndarray], np.ndarray], in_key="rgb", out_key="depth",
                 out_size: tuple[int, int] | None = None):
        if not callable(estimator):
            raise TypeError(f"estimator must be callable (rgb -> depth), got {estimator!r}")
        super().__init__(in_keys=[in_key], out_keys=[out_key])
        self.estimator = estimator
        self.out_size = tuple(out_size) if out_size is not None else None

    def estimate(self, rgb: np.ndarray) -> np.ndarray:
        """One image ``[H, W, 3]`` -> depth ``[h, w]`` float32."""
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[-1] != 3:
            raise ValueError(f"RGBToDepth expects rgb [H, W, 3], got shape {rgb.shape}")
        depth = np.asarray(self.estimator(rgb), dtype=np.float32)
        if depth.ndim != 2:
            raise ValueError(f"the depth estimator returned shape {depth.shape}; expected [h, w]")
        if self.out_size is not None and depth.shape != self.out_size:
            h, w = self.out_size
            depth = cv2.resize(depth, (w, h), interpolation=cv2.INTER_AREA)
        return depth

    def _apply_transform(self, rgb: torch.Tensor) -> torch.Tensor:
        if rgb.shape[-1] != 3:
            raise ValueError(f"RGBToDepth expects '{self.in_keys[0]}' of shape [*, H, W, 3], got {tuple(rgb.shape)}")
        batch = rgb.shape[:-3]
        flat = rgb.reshape(-1, *rgb.shape[-3:]).detach().cpu().numpy()
        out = np.stack([self.estimate(img) for img in flat])
        return torch.from_numpy(out).reshape(*batch, *out.shape[-2:]).to(rgb.device)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        src = observation_spec[self.in_keys[0]]
        size = self.out_size or getattr(self.estimator, "output_size", None) or tuple(src.shape[-3:-1])
        observation_spec[self.out_keys[0]] = Unbounded((*src.shape[:-3], *size), dtype=torch.float32,
                                                       device=src.device)
        return observation_spec
