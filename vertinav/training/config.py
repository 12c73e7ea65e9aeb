"""The training recipe's settings: a typed schema, its range rules, and the keys a resume may change.

``recipes/config/d3qn.yaml`` starts its defaults list with ``optional schema: d3qn``. Importing this
module (``recipes/d3qn.py`` does) registers :class:`TrainConfig` under that name in Hydra's
``ConfigStore``, so every recipe (``d3qn``, ``baseline``, ``smoke``, the ablations and the
``studies/config`` files that extend them) is composed onto the schema: OmegaConf checks the type of
every yaml value and every command-line override, and a key the schema does not have is an error.
:func:`validate` then checks ranges and the rules that tie keys together, before anything is built.

The simulator's own settings (``env.sim``) stay a free-form mapping here: the simulator validates
them (:mod:`vertinav.envs.config`). A renamed key (:data:`vertinav.policy.RENAMED_KEYS`: ``env.env``,
now ``env.sim``) is refused with its new name, on the command line (:func:`check_overrides`), in a
recipe yaml (:func:`check_recipe_keys`) and by :func:`validate`; stored configs are read under the new
names (:func:`vertinav.policy.migrate_config`).
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional, get_args, get_type_hints

from omegaconf import DictConfig, OmegaConf


from vertinav.checks import Check, above, at_least, interval, is_list, one_of, optional, short, type_name
from vertinav.checks import is_mapping_type as _is_mapping
from vertinav.checks import ConfigError as BaseConfigError
from vertinav.envs.factory import MAX_FRAMES
from vertinav.envs.transforms import DEPTH_MODES, check_depth_range, depth_range_rules
from vertinav.modules.q_network import ARCHS, GEOMETRIES, NORMS, SHIFTS
from vertinav.objectives.d3qn import LOSS_FUNCTIONS, TARGET_UPDATES
from vertinav.objectives.direct import LOSS_IMPLS
from vertinav.policy import RENAMED_KEYS, migrate_config, renamed_key
from vertinav.training.collectors import BACKENDS, RAY_DEFAULTS, RAY_RULES, collector_settings
from vertinav.training.errors import ConfigError

__all__ = ["ConfigError", "TrainConfig", "RESUMABLE_KEYS", "RULES", "check_config_name", "check_overrides",
           "compose_recipe", "check_recipe_keys", "schema_defaults", "schema_keys", "training_differences", "validate"]


def _meta(doc: str, check: Check | None, rule: str) -> dict:
    return {"doc": doc, "rule": rule or (check.rule if check is not None else ""), "check": check}


def _key(doc: str, check: Check | None = None, rule: str = "") -> Any:
    """A schema field without a value of its own (the recipe yaml gives it), with its documentation.

    ``check``: the field's own rule (:mod:`vertinav.checks`: ``one_of``, ``at_least``, ...); :func:`validate`
    applies it and ``--help`` prints its words. ``rule``: other words (a rule :func:`validate` checks across
    keys, or one another module owns); given with a ``check``, they replace its words.
    """
    return field(default="???", metadata=_meta(doc, check, rule))


def _opt(default: Any, doc: str, check: Check | None = None, rule: str = "") -> Any:
    """A schema field with a default of its own: a key that configs from before it existed may lack."""
    return field(default=default, metadata=_meta(doc, check, rule))


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _ints_at_least_1(n: int, words: str) -> Check:
    return Check(lambda v: is_list(v) and len(v) == n and all(_is_num(x) and x >= 1 for x in v), words)


def _is_validation_map(name) -> bool:
    from vertinav.eval.splits import check_validation_maps

    try:
        check_validation_maps([str(name)])
    except ValueError:
        return False
    return True


_DEVICE = Check(lambda v: isinstance(v, str) and re.fullmatch(r"cpu|cuda(:[0-9]+)?", v) is not None,
                "'cpu', 'cuda' or 'cuda:N', a device this machine has")


# ----------------------------------------------------------------------------------------- schema
@dataclass
class ImageConfig:
    mode: str = _key("depth -> uint8: 'scale' (near dark) or 'invert' (near bright, disparity-like)",
                     one_of(DEPTH_MODES))
    # the depth range is DepthToImage's: checked by its check_depth_range (validate calls it), in its words
    min_depth: float = _key("depth clipped below this (m)", rule=depth_range_rules()["min_depth"])
    max_depth: float = _key("depth clipped above this (m)", rule=depth_range_rules()["max_depth"])
    size: Optional[List[int]] = _key("[height, width] the depth image is resized to; null: the camera's size",
                                     Check(lambda v: v is None or _ints_at_least_1(2, "")(v),
                                           "null or two integers >= 1"))


@dataclass
class EnvConfig:
    frames: int = _key("depth frames stacked into one observation (paper: 6)", interval(1, MAX_FRAMES))
    image: ImageConfig = field(default_factory=ImageConfig)
    depth_noise: Optional[Dict[str, Any]] = _key(
        "DepthNoise arguments (monocular-estimator-like depth); null: exact depth", rule="null or a mapping")
    num_envs: Optional[int] = _key("drones flown side by side in one env; null: one drone", optional(at_least(1)))
    num_workers: int = _key("> 1: that many env processes, each with num_envs drones", at_least(1))
    parallel: bool = _key("num_workers > 1 in processes (ParallelEnv) or in this one (SerialEnv)")
    sim: Dict[str, Any] = _key("the simulator's settings (vertinav/envs/config.py), checked by the simulator")


@dataclass
class NetworkConfig:
    arch: str = _key("'tsm' (temporal shift, paper Fig. 1) or 'stacked' (frames as channels)", one_of(ARCHS))
    shift: str = _key("temporal shift: 'forward' (paper), 'bidirectional' or 'none'",
                      one_of(SHIFTS, "'none' with arch=stacked"))
    channels: List[int] = _key("widths of the three conv layers", _ints_at_least_1(3, "three integers >= 1"))
    hidden: int = _key("width of the dueling head's hidden layer", at_least(1))
    norm: str = _opt(NORMS[0], "'none' (paper) or 'layer': LayerNorm before every ReLU (PQN, Gallici et al. 2024)",
                     one_of(NORMS))
    geometry: str = _opt(next(iter(GEOMETRIES)), "the convolutions' kernels and strides: 'stride2' (5x5, 3x3, 3x3, "
                         "each stride 2) or 'patch4' (4x4 stride-4 patches, 3x3, 3x3 stride 2)", one_of(GEOMETRIES))


@dataclass
class LossConfig:
    gamma: float = _key("discount factor", interval(0, 1))
    tau: float = _key("soft target update factor (Eq. 6)", interval(0, 1, low_open=True))
    target_update: str = _key("'soft' (Eq. 6, every step) or 'hard' (copy every hard_update_period)",
                              one_of(TARGET_UPDATES))
    hard_update_period: int = _key("gradient steps between hard target copies", at_least(1))
    loss_function: str = _key("TD loss: 'smooth_l1' (Huber), 'l2' or 'l1'", one_of(LOSS_FUNCTIONS))
    n_steps: int = _key("n-step returns (1: the paper's one-step target, Eq. 5)", at_least(1))
    impl: str = _opt(LOSS_IMPLS[0], "what computes the loss: 'torchrl' (TorchRL's DQNLoss) or 'direct' (the same "
                     "loss from the tensors, vertinav.objectives.direct; equal to 1e-6)", one_of(LOSS_IMPLS))


@dataclass
class OptimConfig:
    lr: float = _key("Adam learning rate", above(0, finite=True))
    max_grad_norm: float = _key("gradient norm clip", above(0))
    batch_size: int = _key("transitions per gradient step", at_least(1))
    updates_per_batch: int = _key("gradient steps per collected batch", at_least(1))
    reset_interval: int = _opt(0, "gradient steps between shrink-and-perturb resets of the online network (BBF); "
                                  "0: none", at_least(0))
    reset_shrink: float = _opt(0.5, "the resets' shrink factor a: theta <- a theta + (1 - a) fresh init (0: full reset)",
                               interval(0, 1))


@dataclass
class AugmentConfig:
    random_shift: int = _opt(0, "DrQ random shift of each sampled depth stack, up to this many pixels each way; "
                                "0: none", at_least(0))


@dataclass
class CollectorConfig:
    total_frames: int = _key("frames (drone steps) of the whole run", at_least(1))
    frames_per_batch: int = _key("frames collected between learning phases", at_least(1),
                                 rule=">= 1, a multiple of the drones (env.num_envs x env.num_workers)")
    init_random_frames: int = _key("frames of random actions before the first gradient step", at_least(0))
    eps_init: float = _key("epsilon at the start of the annealing", interval(0, 1))
    eps_end: float = _key("epsilon after annealing_frames", interval(0, 1))
    annealing_frames: int = _key("frames over which epsilon anneals linearly", at_least(1))
    backend: str = _opt(BACKENDS[0], "'local': TorchRL's Collector in this process; 'ray': remote collectors on Ray "
                                     "(docs/scale-out.md)", one_of(BACKENDS))
    # the Ray keys: their defaults and ranges are the collectors' own (training.collectors RAY_DEFAULTS, RAY_RULES)
    num_collectors: int = _opt(RAY_DEFAULTS["num_collectors"], "remote collectors (backend ray)",
                               RAY_RULES["num_collectors"])
    sync: bool = _opt(RAY_DEFAULTS["sync"], "backend ray: every batch holds an equal share of each collector (needed "
                      "by n-step returns)")
    prefetch: bool = _opt(RAY_DEFAULTS["prefetch"], "collect the next batch while the learner learns from this one, "
                          "each batch with the weights of one batch earlier: backend local, in one process of its own; "
                          "backend ray, with sync (docs/training.md)")
    weight_update_interval: int = _opt(RAY_DEFAULTS["weight_update_interval"], "backend ray, or prefetch: batches a collector "
                                       "collects with one set of the learner's weights",
                                       RAY_RULES["weight_update_interval"])
    num_cpus: float = _opt(RAY_DEFAULTS["num_cpus"], "backend ray: CPUs reserved per collector",
                           RAY_RULES["num_cpus"])
    num_gpus: float = _opt(RAY_DEFAULTS["num_gpus"], "backend ray: GPUs reserved per collector",
                           RAY_RULES["num_gpus"])
    memory: Optional[int] = _opt(RAY_DEFAULTS["memory"], "backend ray: bytes reserved per collector; null: no "
                                 "reservation")
    address: Optional[str] = _opt(RAY_DEFAULTS["address"], "backend ray: the Ray cluster the collectors run on; null: "
                                  "the cluster of RAY_ADDRESS, or a Ray of the run's own (docs/scale-out.md)",
                                  RAY_RULES["address"])


@dataclass
class BufferConfig:
    size: int = _key("replay buffer capacity (transitions)", at_least(1), rule=">= optim.batch_size")


@dataclass
class LoggerConfig:
    backend: str = _key("'csv' (run_dir/logs/scalars/*.csv) or 'tensorboard'", one_of(("csv", "tensorboard")))
    log_interval: int = _key("frames between logged scalars", at_least(1))
    eval_interval: int = _key("frames between greedy evaluations; 0: none", at_least(0))
    eval_map: str = _key("map of the greedy evaluation (a validation map: neither the training maze nor a test map)",
                         Check(lambda v: bool(v) and _is_validation_map(v),
                               "a map name or path, not a test, generalisation or training map"))
    eval_episodes: int = _key("greedy trials per evaluation", at_least(1))
    eval_max_steps: int = _key("step cap of an evaluation trial", at_least(1))


@dataclass
class CheckpointConfig:
    interval: int = _key("frames between checkpoints (and snapshots)", at_least(1))
    interval_minutes: float = _key("minutes between checkpoints besides the frame interval; inf: none", above(0))
    snapshots: bool = _key("keep slim weights of every frame interval in run_dir/snapshots")
    save_buffer: bool = _key("also dump the replay buffer with each checkpoint (exact resume; large)")
    resume: bool = _key("continue from run_dir/checkpoint.pt when it exists")
    overwrite: bool = _key("with resume=false: delete the run's checkpoint, snapshots and logs and start over")
    init_from: Optional[str] = _key("start from another checkpoint's weights (fine-tuning); null: none",
                                    rule="null or a checkpoint file")


@dataclass
class TrainConfig:
    name: str = _key("the run's name: run_dir is runs/<name>",
                     Check(lambda v: bool(v) and ".." not in Path(v).parts and not Path(v).is_absolute(),
                           "a non-empty name without '..'"))
    seed: int = _key("seed of weights, exploration, replay sampling and the env",
                     Check(lambda v: _is_num(v) and 0 <= v < 2**31, "in [0, 2^31)"))
    threads: int = _key("torch threads of the learner", at_least(1))
    device: str = _opt("cpu", "where the learner and the policy's inference run; env stepping stays on the CPU "
                       "cores (docs/training.md, 'On a GPU')", _DEVICE)
    env: EnvConfig = field(default_factory=EnvConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    buffer: BufferConfig = field(default_factory=BufferConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    run_dir: str = _key("where the run writes (checkpoint, snapshots, logs, config)",
                        Check(lambda v: bool(v), "a non-empty path"))


SCHEMA_GROUP, SCHEMA_NAME = "schema", "d3qn"


def register() -> None:
    """Store :class:`TrainConfig` in Hydra's ConfigStore as ``schema/d3qn`` (the recipes' first default)."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group=SCHEMA_GROUP, name=SCHEMA_NAME, node=TrainConfig, package="_global_")


# Keys a resumed run may change: they steer logging, the run's length, checkpointing, the CPU
# threads, the Ray cluster the collectors run on (collector.address) and what computes the loss
# (loss.impl: the same loss to float rounding), not what is learned from a given frame. A resume
# that changes any other key is refused.
RESUMABLE_KEYS = ("name", "run_dir", "threads", "device", "logger", "collector.total_frames", "collector.address",
                  "checkpoint", "loss.impl")


# ------------------------------------------------------------------------------------- the schema's keys
def _fields(cls) -> dict:
    hints = get_type_hints(cls)
    return {f.name: (hints[f.name], f) for f in fields(cls)}


def schema_keys(cls=TrainConfig, prefix: str = "") -> dict[str, tuple[Any, dict]]:
    """Every leaf key of the schema, dotted, with its type and metadata (doc, rule)."""
    out = {}
    for name, (tp, f) in _fields(cls).items():
        key = prefix + name
        if is_dataclass(tp):
            out.update(schema_keys(tp, key + "."))
        else:
            out[key] = (tp, dict(f.metadata))
    return out


def _free_prefixes() -> list[str]:
    """Keys whose value is a free-form mapping (``env.sim``, ``env.depth_noise``): any sub-key goes."""
    return [k for k, (tp, _) in schema_keys().items() if _is_mapping(tp)]


def suggest(key: str) -> str:
    """`` (did you mean optim.lr?)`` for a mistyped key, or ``""``."""
    keys = list(schema_keys())
    groups = sorted({k.rsplit(".", 1)[0] for k in keys if "." in k})
    match = difflib.get_close_matches(key, keys + groups, n=1, cutoff=0.6)
    if not match and "." in key:  # the right leaf under a wrong or mistyped section
        leaf = key.rsplit(".", 1)[1]
        match = difflib.get_close_matches(leaf, [k.rsplit(".", 1)[-1] for k in keys], n=1, cutoff=0.75)
        match = [k for k in keys if k.rsplit(".", 1)[-1] == match[0]][:1] if match else []
    return f" (did you mean {match[0]}?)" if match else ""


def renamed_message(key: str, line: str | None = None) -> str:
    """``env.env was renamed env.sim: write env.sim.map=train`` for a renamed ``key`` (``line``: as typed)."""
    old, new = renamed_key(key)
    fix = line.replace(old, new, 1) if line else new + key[len(old):]
    return f"{old} was renamed {new}: write {_clip(fix)}"


def _renamed_in(data, prefix: str = "") -> list[str]:
    """The dotted keys of a nested mapping that :data:`~vertinav.policy.RENAMED_KEYS` renamed (``env.env``)."""
    out = []
    for key, value in data.items() if isinstance(data, dict) else ():
        dotted = f"{prefix}{key}"
        if dotted in RENAMED_KEYS:
            out.append(dotted)
        elif isinstance(value, dict):
            out += _renamed_in(value, dotted + ".")
    return out


def _nested(key: str) -> str:
    """``env.sim`` as yaml: ``env: {sim: ...}``."""
    head, _, rest = key.partition(".")
    return f"{head}: {{{_nested(rest)}}}" if rest else f"{head}: ..."


def check_recipe_keys(name: str | None, config_dirs=()) -> None:
    """A renamed key (``env: {env: ...}``) in the training recipe ``name`` or a yaml its defaults lead through
    is a :class:`ConfigError` naming the file and the new key, before Hydra composes it."""
    import yaml

    recipes = training_recipes(config_dirs)
    todo, seen = [(name or SCHEMA_NAME).removesuffix(".yaml")], set()
    while todo:
        stem = todo.pop()
        if stem in seen or stem not in recipes:
            continue
        seen.add(stem)
        path = recipes[stem]
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except (yaml.YAMLError, OSError, UnicodeDecodeError):
            continue  # Hydra reports a file it cannot read
        for old in _renamed_in({k: v for k, v in data.items() if k != "defaults"} if isinstance(data, dict) else {}):
            new = RENAMED_KEYS[old]
            raise ConfigError(f"{_rel(path)}: {old} was renamed {new}: write `{_nested(new)}` in place of "
                              f"`{_nested(old)}`")
        todo += _defaults_of(path)


def _example_mapping(key: str) -> str:
    """``env: {depth_noise: {KEY: VALUE}}``: how a recipe file sets the dotted mapping ``key``."""
    *heads, leaf = key.split(".")
    text = f"{leaf}: {{KEY: VALUE}}"
    for head in reversed(heads):
        text = f"{head}: {{{text}}}"
    return text


def check_overrides(overrides: list[str]) -> None:
    """Command-line overrides against the schema, before Hydra composes anything.

    A key the recipe does not have is a :class:`ConfigError` with a suggestion (``optim.lrr`` ->
    ``optim.lr``), also with ``+`` (which would only add a key nothing reads); a value of the wrong
    type names the key and the type. Keys under ``env.sim`` and ``hydra.*`` pass through (their owners check
    them); what the override grammar cannot parse is left to Hydra. A mapping key whose default is null
    (``env.depth_noise``) takes only ``null`` here: OmegaConf does not merge a mapping into a null node (``{}``
    would compose to null), so a recipe file sets it.
    A renamed key (``env.env.map=train``, ``+env.env.x=1``, ``~env.env.x``) is refused with its new name.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf.errors import OmegaConfBaseException

    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except Exception:  # noqa: BLE001 - a grammar error: Hydra reports it with its position
        return
    keys, free = schema_keys(), _free_prefixes()
    null_maps = {k for k, (tp, _) in keys.items() if k in free and type(None) in get_args(tp)}
    sections = {k.rsplit(".", 1)[0] for k in keys if "." in k} | {k.split(".")[0] for k in keys}
    for o in parsed:
        key = o.key_or_group
        if renamed_key(key):
            raise ConfigError(f"'{_clip(o.input_line)}': {renamed_message(key, o.input_line)}")
        if key.split(".")[0] == "hydra" or key.split("@")[0] == SCHEMA_GROUP or o.is_delete():
            continue
        if key == LEARNER_GROUP:
            _check_learner(o)
            continue
        nullable = next((p for p in free if (key == p or key.startswith(p + ".")) and p in null_maps), None)
        if nullable and not (key == nullable and not o.is_sweep_override() and o.value() is None):
            raise ConfigError(f"'{_clip(o.input_line)}': {nullable} is a mapping whose default is null, and a mapping "
                              f"given on the command line is not merged into null ({{}} would compose to null); set it "
                              f"in a recipe file whose defaults list the recipe, e.g. {_example_mapping(nullable)}")
        if any(key == p or key.startswith(p + ".") for p in free):
            continue
        if key not in keys and not (key in sections and not o.is_add()):  # 'optim={lr: 1e-3}': checked below
            what = "adds a key nothing reads" if o.is_add() or o.is_force_add() else "is not a setting of this recipe"
            raise ConfigError(f"'{_clip(o.input_line)}': {_clip(key)} {what}{suggest(key)}; "
                              "`python recipes/d3qn.py --help` lists every key")
        if o.is_sweep_override():
            continue
        value = o.value()
        if isinstance(value, str) and "${" in value:
            continue
        probe = OmegaConf.structured(TrainConfig)
        OmegaConf.set_struct(probe, True)
        try:
            OmegaConf.update(probe, key, value, merge=True)
        except OmegaConfBaseException as err:
            if key not in keys:  # a whole section: OmegaConf names the key inside it
                first = str(err).splitlines()[0] if str(err) else type(err).__name__
                raise ConfigError(f"'{_clip(o.input_line)}': {first}") from None
            tp, meta = keys[key]
            rule = f", {meta['rule']}" if meta.get("rule") else ""
            raise ConfigError(f"'{_clip(o.input_line)}': {key} must be {type_name(tp)}{rule}") from None


# ------------------------------------------------------------------------------------ range rules
#: the schema's own rules, by dotted key: the ``check`` of each field that has one
RULES: dict[str, Check] = {key: meta["check"] for key, (_, meta) in schema_keys().items() if meta.get("check")}


def _clip(text: str, n: int = 60) -> str:
    """At most ``n`` characters of what the user typed (a long value is not echoed whole)."""
    return text if len(text) <= n else text[: n - 3] + "..."


def validate(cfg) -> None:
    """Range and cross-key rules of the training recipe; a :class:`ConfigError` lists every broken one.

    Each line names the key, its value and the rule, e.g. ``optim.lr=inf: must be > 0 and finite``.
    """
    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else cfg
    keys = schema_keys()
    old_keys = _renamed_in(plain)
    errors = [renamed_message(old) for old in old_keys]
    renamed_to = {RENAMED_KEYS[old] for old in old_keys}

    def get(key):
        node = plain
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                raise KeyError(key)
            node = node[part]
        return node

    for key in keys:
        try:
            get(key)
        except KeyError:
            if key in renamed_to:  # named above under its old name
                continue
            errors.append(f"{key}: missing (every recipe extends recipes/config/d3qn.yaml, which sets it)")
    if errors:
        raise ConfigError("\n".join(errors))
    for key, ok in RULES.items():
        value = get(key)
        if not ok(value):
            errors.append(f"{key}={short(value)}: must be {keys[key][1]['rule']}")

    def check(good: bool, message: str):
        if not good:
            errors.append(message)

    image, env = plain["env"]["image"], plain["env"]
    try:  # the transform's own rule of the depth range
        check_depth_range("env.image", image["min_depth"], image["max_depth"])
    except BaseConfigError as err:
        errors.append(str(err))
    flight_only = (env.get("sim") or {}).get("flight_only") if isinstance(env.get("sim"), dict) else None
    check(not flight_only, f"env.sim.flight_only={flight_only!r}: evaluation's simulator "
                           "(no Lidar read, every reward 0) cannot train; leave it false")
    net = plain["network"]
    check(not (net["arch"] == "stacked" and net["shift"] != "none"),
          f"network.shift={net['shift']!r}: must be 'none' with network.arch='stacked' (no temporal shift)")
    batch, size = plain["optim"]["batch_size"], plain["buffer"]["size"]
    if _is_num(batch) and _is_num(size) and batch >= 1 and size >= 1:
        check(size >= batch, f"buffer.size={size}: must be >= optim.batch_size ({batch})")
    drones = (env["num_envs"] or 1) * env["num_workers"] if RULES["env.num_workers"](env["num_workers"]) and \
        RULES["env.num_envs"](env["num_envs"]) else None
    fpb = plain["collector"]["frames_per_batch"]
    if drones and RULES["collector.frames_per_batch"](fpb):
        check(fpb % drones == 0, f"collector.frames_per_batch={fpb}: must be a multiple of the drones flown "
                                 f"(env.num_envs x env.num_workers = {drones})")
    errors += _device_errors(plain)
    try:  # the backend's own rules (Ray keys, prefetch), before the envs are built
        collector_settings(plain["collector"])
    except ValueError as err:
        errors.append(str(err))
    if plain["logger"]["backend"] == "tensorboard":
        import importlib.util

        check(importlib.util.find_spec("tensorboard") is not None,
              "logger.backend='tensorboard': needs the tensorboard package (pip install -e '.[tensorboard]')")
    if not errors:
        errors += _memory_errors(plain)
    if errors:
        raise ConfigError("\n".join(errors))


def _device_errors(plain: dict) -> list[str]:
    """A CUDA device this machine lacks, or one the chosen collectors cannot act on, is refused up front."""
    device = plain.get("device", "cpu")
    if not isinstance(device, str) or not device.startswith("cuda") or not RULES["device"](device):
        return []
    import torch

    if not torch.cuda.is_available():
        return [f"device={device!r}: this machine has no CUDA device (torch.cuda.is_available() is False); "
                "use device=cpu"]
    index = int(device.partition(":")[2] or 0)
    if index >= torch.cuda.device_count():
        return [f"device={device!r}: this machine has {torch.cuda.device_count()} CUDA device(s), "
                f"cuda:0 to cuda:{torch.cuda.device_count() - 1}"]
    if plain["collector"].get("backend") == "ray":
        return [f"device={device!r} with collector.backend='ray': the remote collectors act on CPU copies of the "
                "policy, and a CUDA learner's weights are not pushed to them; use collector.backend=local"]
    return []


def _memory_errors(plain: dict) -> list[str]:
    """A replay buffer that cannot fit in this machine's memory is refused before it is allocated."""
    import os

    from vertinav.envs import config as sim_config

    env = plain["env"]
    camera = {**sim_config.DEFAULT_ENV_CONFIG["camera"], **((env.get("sim") or {}).get("camera") or {})}
    h, w = env["image"]["size"] or (camera.get("height"), camera.get("width"))
    side = getattr(sim_config, "MAX_CAMERA_SIDE", math.inf)
    if not (_is_num(h) and _is_num(w)) or max(h, w) > side:
        return []  # the simulator names a bad or oversized camera
    per_transition = 2 * int(env["frames"]) * int(h) * int(w)  # uint8 observation and next observation
    need = per_transition * int(plain["buffer"]["size"])
    try:
        have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return []
    if need > have:
        return [f"buffer.size={plain['buffer']['size']}: {need / 1e9:.1f} GB of {int(env['frames'])} x {h} x {w} "
                f"uint8 frames (observation and next) does not fit in this machine's {have / 1e9:.1f} GB; "
                "lower buffer.size or the image size"]
    return []


# -------------------------------------------------------------------------------- resume: what differs
def flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def schema_defaults(cls=TrainConfig, prefix: str = "") -> dict[str, Any]:
    """The keys whose schema field has a default of its own (``_opt``), dotted, with that default."""
    out = {}
    for name, (tp, f) in _fields(cls).items():
        if is_dataclass(tp):
            out.update(schema_defaults(tp, prefix + name + "."))
        elif f.default is not MISSING and f.default != "???":
            out[prefix + name] = f.default
    return out


def training_differences(saved: dict, now: dict) -> list[str]:
    """``key: old -> new`` for every key outside :data:`RESUMABLE_KEYS` whose value differs.

    A key that a run's saved config lacks but whose schema field has a default of its own (a key
    added after the run started, e.g. ``network.norm``) counts as that default: the run resumes
    unless the new config sets it to something else. ``saved`` is read under today's keys
    (:func:`~vertinav.policy.migrate_config`: a run saved with ``env.env`` compares as ``env.sim``).
    """
    a, b = flatten(migrate_config(saved, "the saved config")), flatten(now)
    for key, default in schema_defaults().items():
        a.setdefault(key, default)
    unset = object()

    def show(value):
        return "<unset>" if value is unset else short(value)

    diffs = []
    for key in sorted(set(a) | set(b)):
        if any(key == p or key.startswith(p + ".") for p in RESUMABLE_KEYS):
            continue
        old, new = a.get(key, unset), b.get(key, unset)
        if old is unset or new is unset or old != new:
            diffs.append(f"{key}: {show(old)} -> {show(new)}")
    return diffs


# ------------------------------------------------------------------------------------ recipes and help
RECIPES_DIR = Path(__file__).resolve().parents[2] / "recipes" / "config"
LEARNER_GROUP = "learner"  # the config group of the learners (recipes/config/learner/): `learner=conv24`


def _defaults_of(path: Path) -> list[str]:
    import yaml

    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (yaml.YAMLError, OSError, UnicodeDecodeError):
        return []
    return [d for d in data.get("defaults", []) if isinstance(d, str) and d != "_self_"] \
        if isinstance(data, dict) else []


def learners() -> list[str]:
    """The options of the ``learner`` config group (``recipes/config/learner/*.yaml``)."""
    return sorted(p.stem for p in (RECIPES_DIR / LEARNER_GROUP).glob("*.yaml"))


def _check_learner(o) -> None:
    """``learner=NAME`` (also a sweep ``learner=fast,conv24``): every NAME one of :func:`learners`."""
    names = learners()
    values = list(o.sweep_iterator()) if o.is_sweep_override() else [o.value()]
    for value in values:
        if value not in names:
            close = difflib.get_close_matches(str(value), names, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            raise ConfigError(f"'{_clip(o.input_line)}': learner must be one of {', '.join(names)}{hint} "
                              "(recipes/config/learner/)")


def training_recipes(config_dirs=()) -> dict[str, Path]:
    """Training recipes by name: ``d3qn`` and every yaml whose defaults lead to it (evaluate.yaml is not one)."""
    files = {}
    for directory in [*map(Path, config_dirs), RECIPES_DIR]:  # --config-dir goes first, as Hydra searches
        for path in sorted(directory.glob("*.yaml")) if directory.is_dir() else []:
            files.setdefault(path.stem, path)

    def trains(name, seen=()):
        if name == SCHEMA_NAME:
            return True
        return name in files and name not in seen and any(trains(d, (*seen, name)) for d in _defaults_of(files[name]))

    return {name: path for name, path in files.items() if trains(name)}


def check_config_name(name: str | None, config_dirs=(), flag: str = "--config-name ") -> None:
    """An unknown ``--config-name`` is a :class:`ConfigError` listing the recipes there are (``flag``: how the
    command line names it, ``recipe=`` for recipes/sweep.py)."""
    if name is None:
        return
    recipes = training_recipes(config_dirs)
    stem = name[:-5] if name.endswith(".yaml") else name
    if stem in recipes:
        return
    listing = ", ".join(f"{n} ({_rel(p.parent)})" for n, p in sorted(recipes.items()))
    close = difflib.get_close_matches(stem, list(recipes), n=1)
    hint = f" (did you mean {close[0]}?)" if close else ""
    raise ConfigError(f"{flag}{_clip(name)}: not a training recipe{hint}; the recipes: {listing}")


def compose_recipe(name: str = "d3qn", overrides=(), config_dir=None, extra_dir=None, resolve: bool = False):
    """The training recipe ``name`` with ``overrides``, composed on the schema as ``recipes/d3qn.py`` would.

    ``config_dir``: the folder of ``name`` (default: recipes/config). ``extra_dir``: as d3qn.py's
    ``--config-dir DIR``: the recipes of DIR and of recipes/config are both found (a recipe of DIR whose
    defaults name recipes/config's, or recipes/config's own). ``resolve``: a plain config, every
    interpolation resolved and no schema. Hydra's errors (an unknown key, a wrong type) are raised as they are.
    Callable inside a running Hydra app (``@hydra.main``): its global state is put back after.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.initialize import get_gh_backup, restore_gh_from_backup

    config_dir = Path(config_dir or RECIPES_DIR).resolve()
    overrides = list(overrides)
    if extra_dir:
        extra = Path(extra_dir).resolve()
        if (extra / f"{name}.yaml").exists():
            config_dir, beside = extra, RECIPES_DIR      # DIR's recipe, whose defaults name recipes/config's
        else:
            beside = extra                               # recipes/config's (d3qn, baseline)
        overrides.append(f"hydra.searchpath=[file://{beside}]")
    backup = get_gh_backup()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(str(config_dir), version_base="1.3"):
            cfg = compose(name, overrides=overrides)
    finally:
        restore_gh_from_backup(backup)
    return OmegaConf.create(OmegaConf.to_container(cfg, resolve=True)) if resolve else cfg


def _rel(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def help_text(config_sources=None) -> str:
    """``--help`` of recipes/d3qn.py: usage, the recipes, every key with its type, rule and meaning.

    Hydra fills in ``$CONFIG`` (the composed config with its values) and ``$FLAGS_HELP``.
    """
    dirs = []
    for src in config_sources or []:  # hydra.runtime.config_sources: --config-dir is the command line's
        if src.get("provider") == "command-line" and src.get("schema") == "file":
            dirs.append(str(src.get("path")))
    recipes = training_recipes(dirs)
    lines = ["Train the D3QN agent: python recipes/d3qn.py [--config-name RECIPE] [--config-dir DIR] [KEY=VALUE ...]",
             "",
             "Recipes (--config-name; --config-dir studies/config adds the studies' recipes):"]
    for name, path in sorted(recipes.items()):
        first = next((ln[1:].strip() for ln in path.read_text().splitlines() if ln.startswith("#")), "")
        lines.append(f"  {name:<16} {first}  [{_rel(path)}]")
    lines += ["", f"Learners ({LEARNER_GROUP}=NAME, any recipe; the network's input and convolutions, the loss, where "
              "the drones step):"]
    for name in learners():
        path = RECIPES_DIR / LEARNER_GROUP / f"{name}.yaml"
        text = [ln[1:].strip() for ln in path.read_text().splitlines() if ln.startswith("#") and "@package" not in ln]
        lines.append(f"  {name:<16} {text[0] if text else ''}  [{_rel(path)}]")
    lines += ["", "Settings (KEY=VALUE; every key below exists in every recipe):"]
    section = None
    for key, (tp, meta) in schema_keys().items():
        top = key.split(".")[0] if "." in key else ""
        if top != section:
            section = top
            lines.append(f"  {top}:" if top else "")
        rule = f", {meta['rule']}" if meta.get("rule") else ""
        lines.append(f"    {key:<30} {meta['doc']} ({type_name(tp)}{rule})")
    lines += ["",
              "Resuming: a run continues from run_dir/checkpoint.pt; it may change only "
              + ", ".join(RESUMABLE_KEYS) + " (docs/training.md).",
              "Errors show one line; HYDRA_FULL_ERROR=1 shows the traceback.",
              "", "Composed config (this recipe with your overrides):", "", "$CONFIG", "Hydra flags:", "$FLAGS_HELP"]
    return "\n".join(ln.replace("$", "$$") if not ln.startswith("$") else ln for ln in lines)


def register_help_resolver() -> None:
    OmegaConf.register_new_resolver("vertinav_train_help", help_text, replace=True)


register()
register_help_resolver()
