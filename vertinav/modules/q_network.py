"""Dueling Q networks over a window of depth frames (§IV-A, Fig. 1, Eq. 4).

Two architectures share the same dueling head (Eq. 4)::

    Q(s, a) = V(s) + A(s, a) - mean_a' A(s, a')

* :class:`TSMQNetwork` -- the paper's network (§IV-A, Fig. 1): each of the
  ``T`` frames goes through the same 2-D CNN, with a parameter-free
  :class:`~vertinav.modules.temporal_shift.TemporalShift` after the first and
  the second convolution so that features mix across time; the features of
  all frames are then concatenated and fed to the dueling head.
* :class:`StackedFramesQNetwork` -- the ablation in the style of Xie et al.
  2017 / Kim et al. 2022: the ``T`` frames are the input channels of a
  single CNN of the same layer sizes.

Both take a ``pixels`` tensor of shape ``[*batch, T, H, W]`` (``uint8`` in
``0..255`` or float on the same scale) and return action values of shape
``[*batch, num_actions]``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import torch
from torch import nn
from torch.nn import functional as F

from vertinav.modules.temporal_shift import TemporalShift

__all__ = [
    "DuelingHead",
    "TSMQNetwork",
    "StackedFramesQNetwork",
    "make_q_network",
    "make_qvalue_actor",
    "make_egreedy",
    "ARCHS",
    "SHIFTS",
    "NORMS",
    "GEOMETRIES",
]

ARCHS = ("tsm", "stacked")
SHIFTS = ("forward", "bidirectional", "none")
NORMS = ("none", "layer")

#: (kernel, stride, padding) of conv1..conv3, by name. The paper fixes only the layer sequence
#: (conv, shift, conv, shift, conv, MLP), not these sizes (docs/interpretations.md, "network.geometry").
#: ``stride2``: 5x5 then two 3x3 convolutions, each of stride 2 (24 x 32 -> 12 x 16 -> 6 x 8 -> 3 x 4).
#: ``patch4``: a 4x4 stride-4 patch convolution, a 3x3 of stride 1, a 3x3 of stride 2
#: (24 x 32 -> 6 x 8 -> 6 x 8 -> 3 x 4): the same output grid from fewer, cheaper convolution calls.
GEOMETRIES = {
    "stride2": ((5, 2, 2), (3, 2, 1), (3, 2, 1)),
    "patch4": ((4, 4, 0), (3, 1, 1), (3, 2, 1)),
}


def _geometry(name: str) -> tuple:
    if name not in GEOMETRIES:
        raise ValueError(f"geometry must be one of {tuple(GEOMETRIES)}, got {name!r}")
    return GEOMETRIES[name]


def _conv_out(size: int, geometry: tuple) -> int:
    for k, s, p in geometry:
        size = (size + 2 * p - k) // s + 1
    return size


class ChannelLayerNorm(nn.Module):
    """LayerNorm over the channels of each pixel of a ``[N, C, H, W]`` map (PQN's conv LayerNorm).

    Normalises every pixel's ``C`` features to zero mean and unit variance, then applies a
    learned per-channel gain and bias; the layout (channels-last or not) is kept.
    """

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(int(channels))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.norm(x.permute(0, 2, 3, 1)).permute(0, 3, 1, 2)


def _conv_norms(module: nn.Module, norm: str, channels: Sequence[int]) -> None:
    if norm not in NORMS:
        raise ValueError(f"norm must be one of {NORMS}, got {norm!r}")
    # without norms (None) the module tree, and so a checkpoint's keys, is the paper network's
    norms = [ChannelLayerNorm(c) if norm == "layer" else None for c in channels]
    module.norm1, module.norm2, module.norm3 = norms


def _conv_block(module: nn.Module, i: int, y: torch.Tensor) -> torch.Tensor:
    """``relu(norm_i(conv_i(y)))``; ``norm_i`` only where the network has norms."""
    y = getattr(module, f"conv{i}")(y)
    norm = getattr(module, f"norm{i}")
    return F.relu(y if norm is None else norm(y))


def _check_channels(channels: Sequence[int]) -> tuple[int, int, int]:
    channels = tuple(int(c) for c in channels)
    if len(channels) != 3 or any(c <= 0 for c in channels):
        raise ValueError(
            f"channels must be three positive ints (conv1, conv2, conv3), got {channels}"
        )
    return channels


class DuelingHead(nn.Module):
    """Shared hidden layer, then value and advantage streams (Eq. 4).

    ``Q = V + A - A.mean(-1, keepdim=True)``.  The sub-modules ``value`` and
    ``advantage`` are plain :class:`~torch.nn.Linear` layers, so hooks can
    read ``V`` and ``A`` directly.
    """

    def __init__(self, in_features: int, hidden: int, num_actions: int, norm: str = "none") -> None:
        super().__init__()
        self.num_actions = int(num_actions)
        self.fc = nn.Linear(in_features, hidden)
        # PQN (Gallici et al. 2024): LayerNorm before the non-linearity; None keeps the paper's module tree
        self.fc_norm = nn.LayerNorm(hidden) if norm == "layer" else None
        self.value = nn.Linear(hidden, 1)
        self.advantage = nn.Linear(hidden, self.num_actions)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        h = self.fc(features)
        if self.fc_norm is not None:
            h = self.fc_norm(h)
        h = F.relu(h)
        v = self.value(h)
        a = self.advantage(h)
        return v + a - a.mean(-1, keepdim=True)


class _FramesQNetworkBase(nn.Module):
    """Input checks and batch flattening shared by both architectures."""

    num_actions: int
    frames: int
    height: int
    width: int
    input_scale: float

    def _init_common(self, num_actions, frames, height, width, input_scale, geometry="stride2"):
        if int(num_actions) < 1:
            raise ValueError(f"num_actions must be >= 1, got {num_actions}")
        if int(frames) < 1:
            raise ValueError(f"frames must be >= 1, got {frames}")
        self.num_actions = int(num_actions)
        self.frames = int(frames)
        self.height = int(height)
        self.width = int(width)
        self.input_scale = float(input_scale)
        self.geometry = str(geometry)
        self.conv_geometry = _geometry(self.geometry)  # ((kernel, stride, padding) of conv1..conv3)
        self.feat_h = _conv_out(self.height, self.conv_geometry)
        self.feat_w = _conv_out(self.width, self.conv_geometry)
        if self.feat_h < 1 or self.feat_w < 1:
            raise ValueError(f"frame size {height}x{width} is too small for 3 convs")

    def _prepare(self, pixels: torch.Tensor) -> tuple[torch.Tensor, torch.Size]:
        """Check ``[*batch, T, H, W]``; return float ``[B, T, H, W]`` and batch shape."""
        if pixels.dim() < 3:
            raise ValueError(
                f"pixels must have shape [*batch, T, H, W], got {tuple(pixels.shape)}"
            )
        t, h, w = pixels.shape[-3:]
        if t != self.frames:
            raise ValueError(
                f"pixels have {t} frames but the network was built for "
                f"frames={self.frames}"
            )
        if (h, w) != (self.height, self.width):
            raise ValueError(
                f"pixels are {h}x{w} (HxW) but the network was built for "
                f"{self.height}x{self.width}"
            )
        batch_shape = pixels.shape[:-3]
        b = math.prod(batch_shape)
        dtype = self.head.fc.weight.dtype
        x = pixels.to(dtype=dtype) * self.input_scale
        return x.reshape(b, t, h, w), batch_shape


class TSMQNetwork(_FramesQNetworkBase):
    """Per-frame CNN with temporal shift and a dueling head (§IV-A, Fig. 1, Eq. 4).

    Pipeline, for ``pixels`` of shape ``[*batch, T, H, W]``:

    1. float conversion and scaling by ``input_scale`` (``1/255`` maps
       ``uint8`` depth images to ``[0, 1]``);
    2. the ``T`` frames are folded into the batch: ``[B*T, 1, H, W]``;
    3. ``conv1`` (1 -> c1, k5 s2 p2) + ReLU, temporal shift,
       ``conv2`` (c1 -> c2, k3 s2 p1) + ReLU, temporal shift,
       ``conv3`` (c2 -> c3, k3 s2 p1) + ReLU -- the shift reshapes to
       ``[B, T, C, h, w]``, moves channels between frames and reshapes back;
    4. the features of all ``T`` frames are flattened together and fed to the
       :class:`DuelingHead` (``Linear(hidden)`` + ReLU, then
       ``Q = V + A - mean A``, Eq. 4).

    Args:
        num_actions: size of the discrete action set.
        frames: ``T``, the number of stacked frames (paper: 6).
        height, width: frame size (the recipe's 24 x 32: its 36 x 48 camera resized; the paper gives none).
        channels: output channels of conv1..conv3 (the recipe's (8, 16, 16)).
        hidden: width of the shared hidden layer of the head (the recipe's 128).
        shift: ``"forward"`` (paper: previous frame only),
            ``"bidirectional"`` (original TSM) or ``"none"`` (per-frame CNN
            without shift, an ablation).
        fold_div: ``s``, a ``1/s`` fraction of channels is shifted each way;
            ``None``: 5 for ``"forward"``, 8 for ``"bidirectional"``.
        input_scale: factor applied after float conversion.
        norm: ``"none"`` (paper) or ``"layer"`` (LayerNorm before each ReLU, PQN).
        geometry: kernel, stride and padding of the three convolutions, a name of
            :data:`GEOMETRIES` (``"stride2"`` or ``"patch4"``).

    Returns (``forward``): action values of shape ``[*batch, num_actions]``.
    """

    def __init__(
        self,
        num_actions: int,
        frames: int = 6,
        height: int = 24,
        width: int = 32,
        channels: Sequence[int] = (8, 16, 16),
        hidden: int = 128,
        shift: str = "forward",
        fold_div: int | None = None,
        input_scale: float = 1.0 / 255.0,
        norm: str = "none",
        geometry: str = "stride2",
    ) -> None:
        super().__init__()
        self._init_common(num_actions, frames, height, width, input_scale, geometry)
        if shift not in SHIFTS:
            raise ValueError(f"shift must be one of {SHIFTS}, got {shift!r}")
        c1, c2, c3 = _check_channels(channels)
        self.channels = (c1, c2, c3)
        self.shift_mode = shift
        (k1, s1, p1), (k2, s2, p2), (k3, s3, p3) = self.conv_geometry
        self.conv1 = nn.Conv2d(1, c1, k1, stride=s1, padding=p1)
        self.conv2 = nn.Conv2d(c1, c2, k2, stride=s2, padding=p2)
        self.conv3 = nn.Conv2d(c2, c3, k3, stride=s3, padding=p3)
        if shift == "none":
            self.shift1 = nn.Identity()
            self.shift2 = nn.Identity()
        else:
            self.shift1 = TemporalShift(shift, fold_div)
            self.shift2 = TemporalShift(shift, fold_div)
        _conv_norms(self, norm, self.channels)
        self.norm = norm
        in_features = self.frames * c3 * self.feat_h * self.feat_w
        self.head = DuelingHead(in_features, int(hidden), self.num_actions, norm)
        self.to(memory_format=torch.channels_last)  # conv weights in the activations' layout

    def _shift(self, shift: nn.Module, y: torch.Tensor, b: int) -> torch.Tensor:
        bt, c, h, w = y.shape
        y = shift(y.reshape(b, self.frames, c, h, w))
        return y.reshape(bt, c, h, w)

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        x, batch_shape = self._prepare(pixels)
        b = x.shape[0]
        # channels-last activations: oneDNN's fastest layout for these small convolutions on CPU
        # (benchmarks/learner_micro.py); the values are those of the default layout.
        y = x.reshape(b * self.frames, 1, self.height, self.width).contiguous(memory_format=torch.channels_last)
        y = _conv_block(self, 1, y)
        y = self._shift(self.shift1, y, b)
        y = _conv_block(self, 2, y)
        y = self._shift(self.shift2, y, b)
        y = _conv_block(self, 3, y)
        q = self.head(y.reshape(b, -1))
        return q.reshape(*batch_shape, self.num_actions)


class StackedFramesQNetwork(_FramesQNetworkBase):
    """Frames-as-channels CNN with a dueling head (ablation; §IV-A, Eq. 4).

    The stacked-frames baseline of Xie et al. 2017 / Kim et al. 2022: the
    ``T`` frames are the input channels of one CNN (``conv1`` has
    ``in_channels = T``), with the same layer sizes as :class:`TSMQNetwork`
    and the same :class:`DuelingHead`.  Same arguments (minus the shift
    ones) and same call signature: ``[*batch, T, H, W] -> [*batch, num_actions]``.
    """

    def __init__(
        self,
        num_actions: int,
        frames: int = 6,
        height: int = 24,
        width: int = 32,
        channels: Sequence[int] = (8, 16, 16),
        hidden: int = 128,
        input_scale: float = 1.0 / 255.0,
        norm: str = "none",
        geometry: str = "stride2",
    ) -> None:
        super().__init__()
        self._init_common(num_actions, frames, height, width, input_scale, geometry)
        c1, c2, c3 = _check_channels(channels)
        self.channels = (c1, c2, c3)
        (k1, s1, p1), (k2, s2, p2), (k3, s3, p3) = self.conv_geometry
        self.conv1 = nn.Conv2d(self.frames, c1, k1, stride=s1, padding=p1)
        self.conv2 = nn.Conv2d(c1, c2, k2, stride=s2, padding=p2)
        self.conv3 = nn.Conv2d(c2, c3, k3, stride=s3, padding=p3)
        _conv_norms(self, norm, self.channels)
        self.norm = norm
        in_features = c3 * self.feat_h * self.feat_w
        self.head = DuelingHead(in_features, int(hidden), self.num_actions, norm)
        self.to(memory_format=torch.channels_last)

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        x, batch_shape = self._prepare(pixels)
        y = _conv_block(self, 1, x.contiguous(memory_format=torch.channels_last))
        y = _conv_block(self, 2, y)
        y = _conv_block(self, 3, y)
        q = self.head(y.reshape(x.shape[0], -1))
        return q.reshape(*batch_shape, self.num_actions)


_CFG_KEYS = ("arch", "shift", "channels", "hidden", "fold_div", "input_scale", "norm", "geometry")


def make_q_network(
    cfg: Mapping | None = None,
    num_actions: int = 10,
    frames: int = 6,
    height: int = 24,
    width: int = 32,
) -> nn.Module:
    """Build the Q network of §IV-A (Fig. 1, Eq. 4) or its ablation from a config.

    ``cfg`` keys (all optional; any mapping, e.g. an OmegaConf ``DictConfig``):

    * ``arch``: ``"tsm"`` (default, :class:`TSMQNetwork`) or ``"stacked"``
      (:class:`StackedFramesQNetwork`);
    * ``shift``: ``"forward"`` (default) | ``"bidirectional"`` | ``"none"``;
      only for ``arch="tsm"`` (``"stacked"`` accepts only ``None``/``"none"``);
    * ``channels``: three conv widths, default ``(8, 16, 16)`` (the recipe's, recipes/config/d3qn.yaml);
    * ``hidden``: head hidden width, default 128 (the recipe's);
    * ``fold_div``: the shift divisor ``s`` (``arch="tsm"`` only);
    * ``input_scale``: default ``1/255``;
    * ``norm``: ``"none"`` (default, the paper's network) or ``"layer"``: LayerNorm before every
      ReLU, over the channels of each pixel after a convolution and over the head's hidden layer
      (PQN, Gallici et al. 2024);
    * ``geometry``: ``"stride2"`` (default) or ``"patch4"``: the convolutions' kernels and
      strides (:data:`GEOMETRIES`).

    Unknown keys raise :class:`ValueError` naming the key.
    """
    cfg = dict(cfg) if cfg is not None else {}
    for key in cfg:
        if key not in _CFG_KEYS:
            raise ValueError(
                f"unknown Q-network config key {key!r}; allowed keys: {_CFG_KEYS}"
            )
    arch = cfg.get("arch", "tsm")
    if arch not in ARCHS:
        raise ValueError(f"arch must be one of {ARCHS}, got {arch!r}")
    kwargs = dict(num_actions=num_actions, frames=frames, height=height, width=width)
    if cfg.get("channels") is not None:
        kwargs["channels"] = tuple(int(c) for c in cfg["channels"])
    if cfg.get("hidden") is not None:
        kwargs["hidden"] = int(cfg["hidden"])
    if cfg.get("input_scale") is not None:
        kwargs["input_scale"] = float(cfg["input_scale"])
    if cfg.get("norm") is not None:
        kwargs["norm"] = str(cfg["norm"])
    if cfg.get("geometry") is not None:
        kwargs["geometry"] = str(cfg["geometry"])
    if arch == "tsm":
        if cfg.get("shift") is not None:
            kwargs["shift"] = cfg["shift"]
        if cfg.get("fold_div") is not None:
            kwargs["fold_div"] = int(cfg["fold_div"])
        return TSMQNetwork(**kwargs)
    if cfg.get("shift") not in (None, "none"):
        raise ValueError(
            f"arch='stacked' has no temporal shift; got shift={cfg['shift']!r} "
            "(use shift='none' or leave it out)"
        )
    if cfg.get("fold_div") is not None:
        raise ValueError("arch='stacked' has no temporal shift; fold_div must be unset")
    return StackedFramesQNetwork(**kwargs)


def make_qvalue_actor(net: nn.Module, action_spec, in_key="pixels"):
    """Wrap a Q network into a :class:`torchrl.modules.QValueActor` (§IV-A).

    The network is wrapped in a ``TensorDictModule`` reading ``in_key`` and
    writing ``"action_value"``; the actor then writes the greedy one-hot
    ``"action"``, ``"action_value"`` and ``"chosen_action_value"``.

    Args:
        net: a network with a ``num_actions`` attribute
            (:class:`TSMQNetwork` / :class:`StackedFramesQNetwork`).
        action_spec: a torchrl ``OneHot`` spec with ``n == net.num_actions``.
        in_key: the observation key, default ``"pixels"``.
    """
    from tensordict.nn import TensorDictModule
    from torchrl.modules import QValueActor

    n_spec = getattr(getattr(action_spec, "space", None), "n", None)
    n_net = getattr(net, "num_actions", None)
    if n_spec is None:
        raise ValueError(f"action_spec has no discrete space.n: {action_spec}")
    if n_net is None or int(n_net) != int(n_spec):
        raise ValueError(
            f"net.num_actions={n_net} does not match action_spec.space.n={n_spec}"
        )
    from torchrl.modules.tensordict_module.actors import QValueModule

    module = TensorDictModule(net, in_keys=[in_key], out_keys=["action_value"])
    actor = QValueActor(module, spec=action_spec, in_keys=[in_key])
    # TorchRL's one-hot QValueModule marks *every* maximal entry: exactly tied Q-values give a
    # multi-hot "action" (seen in training: [0, 0, 1, 1, 0, ...]), which the env rejects and which
    # DQNLoss's double-DQN target would sum over. Break ties towards the lowest index. (Swapping the
    # function keeps the module tree, so checkpoints keep their keys.)
    for m in actor.modules():
        if isinstance(m, QValueModule):
            m.action_func_mapping["one_hot"] = _first_argmax_one_hot
    return actor


def _first_argmax_one_hot(action_value: torch.Tensor) -> torch.Tensor:
    index = action_value.argmax(-1)
    return torch.nn.functional.one_hot(index, action_value.shape[-1]).to(torch.long)


def make_egreedy(actor, action_spec, eps_init, eps_end, annealing_num_steps):
    """Actor followed by an annealed epsilon-greedy module (exploration policy).

    Returns ``TensorDictSequential(actor, EGreedyModule(...))``; call
    ``policy[-1].step(frames)`` to anneal epsilon from ``eps_init`` to
    ``eps_end`` over ``annealing_num_steps``.
    """
    from tensordict.nn import TensorDictSequential
    from torchrl.modules import EGreedyModule

    return TensorDictSequential(
        actor,
        EGreedyModule(
            spec=action_spec,
            eps_init=eps_init,
            eps_end=eps_end,
            annealing_num_steps=annealing_num_steps,
        ),
    )
