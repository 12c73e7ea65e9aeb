"""The policy file: what a trained agent is on disk, and how evaluation and deployment read it.

A recipe checkpoint (``runs/<name>/checkpoint.pt``) and its slim export (``checkpoints/*.pt``)
share one format, ``vertinav-d3qn-1``: a ``torch.save`` dict of plain tensors and strings
(``format``, ``config`` -- the resolved recipe config as YAML --, ``model``, ``counters``;
the full checkpoint adds target network, optimizer and RNG states) and ``content_sha256``.

- **Atomic**: :func:`save_atomic` writes a temp file in the same folder, fsyncs it and renames
  it over the target; a kill leaves the old file or the new one, never half of one. Temp files
  of earlier, killed writes into that folder are removed (:func:`remove_stale_tmp`).
- **Checked**: :func:`save_atomic` stores ``content_sha256``, a SHA-256 over every key and value
  (tensors by dtype, shape and bytes; :func:`content_hash`), and :func:`load_checkpoint`
  recomputes it: a bit-flipped, truncated or edited file is refused with :class:`CheckpointError`,
  never read with changed values. Network weights (``model``, ``loss``) must be finite, when
  written and when read.
- **Safe**: files are read with ``weights_only=True``: loading never runs code from the file.
- **Read under today's keys**: every reader of a stored recipe config (a policy file's or
  checkpoint's ``config``, a run's ``hydra/config.yaml``) takes it through :func:`migrate_config`,
  which moves the keys of :data:`RENAMED_KEYS` (``env.env`` -> ``env.sim``) to their present names
  in memory; the file is not changed (its content hash stays).

A file without ``content_sha256`` (written before files carried one) is refused with the
command that rewrites it: ``python recipes/export_policy.py mode=rehash src=OLD.pt dst=NEW.pt``.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import struct
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path

import torch

from vertinav.checks import check_number, short

FORMAT = "vertinav-d3qn-1"
HASH_KEY = "content_sha256"
WEIGHT_KEYS = ("model", "loss")  # network weights: finite or refused
MAX_CONFIG_CHARS = 1 << 20  # the YAML config string inside a policy file
_TMP_RE = re.compile(r".+\.[a-z0-9_]{8}\.tmp")  # tempfile.mkstemp(prefix=NAME + ".", suffix=".tmp")
#: keys of the recipe config that were renamed, old dotted key -> present one. Stored configs are read with them
#: renamed (:func:`migrate_config`); the recipe refuses the old ones (``vertinav.training.config``).
RENAMED_KEYS = {"env.env": "env.sim"}  # the simulator's settings, under the observation pipeline's ``env``


class CheckpointError(ValueError, RuntimeError):
    """A checkpoint is missing, corrupt, changed since it was written, or does not fit the model.

    A ``ValueError`` (bad input) and, as before, a ``RuntimeError``.
    """


# ------------------------------------------------------------------ content hash


def _feed(h, obj, where: str):
    if isinstance(obj, torch.Tensor):
        t = obj.detach().cpu()
        if t.layout != torch.strided:
            raise CheckpointError(f"{where}: a {t.layout} tensor cannot be hashed; store dense tensors")
        h.update(b"T" + str(t.dtype).encode() + repr(tuple(t.shape)).encode())
        h.update(t.contiguous().reshape(-1).view(torch.uint8).numpy().tobytes())
    elif isinstance(obj, Mapping):
        h.update(b"D%d:" % len(obj))
        for key in sorted(obj, key=lambda k: (type(k).__name__, repr(k))):
            _feed(h, key, where)
            _feed(h, obj[key], f"{where}.{key}")
    elif isinstance(obj, (list, tuple)):  # torch.Size is a tuple
        h.update(b"L%d:" % len(obj))
        for i, item in enumerate(obj):
            _feed(h, item, f"{where}[{i}]")
    elif isinstance(obj, str):
        data = obj.encode("utf-8", "surrogatepass")
        h.update(b"S%d:" % len(data) + data)
    elif isinstance(obj, bytes):
        h.update(b"B%d:" % len(obj) + obj)
    elif isinstance(obj, bool):
        h.update(b"b1" if obj else b"b0")
    elif isinstance(obj, int):
        h.update(b"I" + format(obj, "x").encode() + b";")
    elif isinstance(obj, float):
        h.update(b"F" + struct.pack("<d", obj))
    elif isinstance(obj, complex):
        h.update(b"C" + struct.pack("<dd", obj.real, obj.imag))
    elif obj is None:
        h.update(b"N")
    elif isinstance(obj, (torch.dtype, torch.device, torch.layout, torch.memory_format)):
        h.update(b"P" + str(obj).encode() + b";")
    else:
        raise CheckpointError(f"{where}: a {type(obj).__name__} cannot be stored in a policy file "
                              "(tensors, numbers, strings, lists and dicts only: what weights_only loading reads)")


def content_hash(obj: Mapping) -> str:
    """SHA-256 (hex) over every key and value of a checkpoint dict except ``content_sha256`` itself.

    Independent of key order and of how tensors share storage: two dicts with equal keys,
    equal tensors (dtype, shape, bytes) and equal plain values hash alike.
    """
    h = hashlib.sha256(FORMAT.encode())
    _feed(h, {k: v for k, v in obj.items() if k != HASH_KEY}, "checkpoint")
    return h.hexdigest()


def _non_finite(obj, where: str) -> str | None:
    """The first floating-point tensor holding a NaN or an infinity, by its key path."""
    if isinstance(obj, torch.Tensor):
        if (obj.is_floating_point() or obj.is_complex()) and not bool(torch.isfinite(obj).all()):
            return where
    elif isinstance(obj, Mapping):
        for key, value in obj.items():
            bad = _non_finite(value, f"{where}.{key}")
            if bad:
                return bad
    elif isinstance(obj, (list, tuple)):
        for i, value in enumerate(obj):
            bad = _non_finite(value, f"{where}[{i}]")
            if bad:
                return bad
    elif isinstance(obj, float) and not math.isfinite(obj):
        return where
    return None


def check_finite_weights(ckpt: Mapping, what: str):
    """``CheckpointError`` naming the first non-finite tensor of the network weights (``model``, ``loss``)."""
    for key in WEIGHT_KEYS:
        if key in ckpt:
            bad = _non_finite(ckpt[key], key)
            if bad:
                raise CheckpointError(f"{what}: {bad} holds NaN or infinite values; a policy with non-finite "
                                      "weights is refused")


# ------------------------------------------------------------------ writing


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes, hex (``sha256sum``'s figure): which policy file flew a trial."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def remove_stale_tmp(folder: str | Path, older_than: float | None = None) -> list[Path]:
    """Remove the temp files ``save_atomic`` leaves when a write is killed (``NAME.XXXXXXXX.tmp``).

    Only files last modified before ``older_than`` (a ``time.time()``; default: now) go, so a
    write in progress elsewhere is left alone. Returns what was removed.
    """
    folder = Path(folder)
    limit = time.time() if older_than is None else older_than
    removed = []
    if not folder.is_dir():
        return removed
    for p in folder.iterdir():
        if not _TMP_RE.fullmatch(p.name):
            continue
        try:
            if p.is_file() and not p.is_symlink() and p.stat().st_mtime < limit:
                p.unlink()
                removed.append(p)
        except OSError:
            pass  # gone meanwhile, or not ours to remove
    return removed


def seal(obj: Mapping) -> dict:
    """A copy of a checkpoint dict with its ``content_sha256``; refuses non-finite network weights."""
    out = {k: v for k, v in obj.items() if k != HASH_KEY}
    check_finite_weights(out, "refusing to write a checkpoint")
    out[HASH_KEY] = content_hash(out)
    return out


def save_atomic(obj: dict, path: str | Path):
    """``torch.save`` to a temp file in the same folder, fsync, then ``os.replace``.

    A kill at any moment leaves either the old or the new checkpoint, never half of one.
    A dict gets its ``content_sha256`` (:func:`seal`: finite network weights only), checked
    by :func:`load_checkpoint`. Temp files of earlier, killed writes into the folder are removed.
    """
    path = Path(path)
    if isinstance(obj, Mapping):
        obj = seal(obj)
    path.parent.mkdir(parents=True, exist_ok=True)
    started = time.time()
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(obj, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    try:  # the rename itself survives a power cut once the folder is synced
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except OSError:
        pass
    remove_stale_tmp(path.parent, older_than=started)


# ------------------------------------------------------------------ reading


def load_checkpoint(path: str | Path, allow_unhashed: bool = False) -> dict:
    """Read a policy file or checkpoint (``weights_only``), verify its content hash and finite weights.

    Returns the dict without ``content_sha256``. ``allow_unhashed`` accepts a file written
    before files carried a hash (for ``recipes/export_policy.py mode=rehash`` only).
    """
    path = Path(path)
    if not path.exists():
        raise CheckpointError(f"checkpoint {path} does not exist")
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} is not a file")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # truncated zip, foreign file, pickled code...
        raise CheckpointError(f"checkpoint {path} is corrupt or not a vertinav checkpoint: "
                              f"{short(str(err).splitlines()[0] if str(err) else type(err).__name__)[1:-1]}") \
            from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {path} is not a vertinav D3QN checkpoint (no format {FORMAT!r})")
    stored = ckpt.pop(HASH_KEY, None)
    if stored is None:
        if not allow_unhashed:
            raise CheckpointError(f"checkpoint {path} carries no content hash (it was written before policy files "
                                  f"had one) and cannot be checked for damage; if you trust it, rewrite it with "
                                  f"one: python recipes/export_policy.py mode=rehash src={path} dst=NEW.pt")
    elif not isinstance(stored, str) or content_hash(ckpt) != stored:
        raise CheckpointError(f"checkpoint {path} is corrupt: its content does not match the hash stored in it "
                              "(the file was damaged or changed after it was written)")
    if "model" not in ckpt:
        raise CheckpointError(f"checkpoint {path} is not a vertinav D3QN checkpoint (missing 'model')")
    check_finite_weights(ckpt, f"checkpoint {path}")
    return ckpt


def renamed_key(key: str) -> tuple[str, str] | None:
    """``(old, new)`` when dotted ``key`` is, or lies under, a key of :data:`RENAMED_KEYS`; else ``None``."""
    for old, new in RENAMED_KEYS.items():
        if key == old or key.startswith(old + "."):
            return old, new
    return None


def migrate_config(cfg, where: str = "config"):
    """A stored recipe config (parsed YAML) with every key of :data:`RENAMED_KEYS` under its present name.

    The one place where stored configs meet renamed keys: policy files and checkpoints (:func:`load_q_network`;
    ``vertinav.training.config.training_differences``, the comparison of a resume and of a sweep) and a run's
    ``hydra/config.yaml`` (``vertinav.eval.report.run_info``) are read through it. Returns a copy
    (the input is not changed); anything not a mapping is returned as it is. A config holding a key under
    both its old and its new name is a :class:`CheckpointError` (``where`` names the file).
    """
    import copy

    if not isinstance(cfg, Mapping):
        return cfg
    out = copy.deepcopy(dict(cfg))
    for old, new in RENAMED_KEYS.items():
        *parents, old_leaf = old.split(".")
        *new_parents, new_leaf = new.split(".")
        node = out
        for part in parents:
            node = node.get(part) if isinstance(node, dict) else None
        if not isinstance(node, dict) or old_leaf not in node:
            continue
        if new_parents != parents:  # every rename so far keeps its section; a move would need its own code
            raise NotImplementedError(f"renaming {old} to {new} moves it to another section")
        if new_leaf in node:
            raise CheckpointError(f"{where}: holds both {old} and {new} (the same settings under the old and "
                                  f"the new name); keep {new}")
        node[new_leaf] = node.pop(old_leaf)
    return out


def _checkpoint_config(ckpt: dict, path) -> dict:
    """The recipe config stored in a checkpoint, parsed (no YAML aliases), with its ``env`` and ``network``."""
    from vertinav.envs.maps import MapLoader

    import yaml

    text = ckpt.get("config")
    if text is None:
        raise CheckpointError(f"checkpoint {path} has no 'config' (the recipe config it was trained with); "
                              "export it from its run's checkpoint.pt with recipes/export_policy.py")
    if not isinstance(text, str) or len(text) > MAX_CONFIG_CHARS:
        raise CheckpointError(f"checkpoint {path}: 'config' must be the recipe config as YAML text "
                              f"(at most {MAX_CONFIG_CHARS} characters)")
    try:
        cfg = yaml.load(text, Loader=MapLoader)  # noqa: S506 (a SafeLoader without aliases)
    except (yaml.YAMLError, RecursionError, ValueError) as err:
        msg = str(err) if len(str(err)) <= 200 else str(err)[:200] + "..."
        raise CheckpointError(f"checkpoint {path}: its config is not valid YAML: {msg}") from None
    if not isinstance(cfg, dict):
        raise CheckpointError(f"checkpoint {path}: its config is not a mapping")
    for key in ("env", "network"):
        if not isinstance(cfg.get(key), dict):
            raise CheckpointError(f"checkpoint {path}: its config has no '{key}' section (the recipe's {key} "
                                  "settings are needed to rebuild the policy)")
    return migrate_config(cfg, f"checkpoint {path}: its config")


def load_q_network(path: str | Path):
    """Rebuild the Q network of a recipe checkpoint, without building an env.

    Returns ``(net, info)``; ``info`` holds ``config`` (the resolved recipe config
    as a dict), ``frames``, ``height``, ``width``, ``actions`` (the action list),
    ``image`` (the DepthToImage settings, ``size`` included) and ``camera`` (the
    simulated depth camera it was trained with) -- what an evaluation or a
    deployment needs to turn depth frames into the network's input.
    """
    from vertinav.envs.config import ConfigError, env_config
    from vertinav.envs.factory import DEFAULT_PIPELINE, MAX_FRAMES, check_image
    from vertinav.modules import make_q_network

    ckpt = load_checkpoint(path)
    cfg = _checkpoint_config(ckpt, path)
    try:
        sim = env_config(cfg["env"].get("sim") or {})
        image = check_image("env.image", {**DEFAULT_PIPELINE["image"], **(cfg["env"].get("image") or {})})
        frames = check_number("env.frames", cfg["env"].get("frames", DEFAULT_PIPELINE["frames"]), low=1,
                              high=MAX_FRAMES, integer=True)
    except ConfigError as err:
        raise CheckpointError(f"checkpoint {path}: its config: {err}") from None
    size = image["size"] or (sim["camera"]["height"], sim["camera"]["width"])
    try:
        net = make_q_network(dict(cfg["network"]), num_actions=len(sim["actions"]), frames=frames,
                             height=int(size[0]), width=int(size[1]))
    except (ValueError, TypeError, KeyError) as err:
        raise CheckpointError(f"checkpoint {path}: its network config does not build a network: {err}") from None
    try:
        net.load_state_dict(ckpt["model"])
    except (RuntimeError, TypeError, AttributeError) as err:
        raise CheckpointError(f"checkpoint {path}: weights do not fit the network its config describes: "
                              f"{short(str(err))[1:-1]}") from None
    net.eval()
    counters = ckpt.get("counters", {})
    info = {"config": cfg, "frames": frames, "height": int(size[0]), "width": int(size[1]),
            "actions": sim["actions"], "image": {"min_depth": image["min_depth"], "max_depth": image["max_depth"],
                                                 "mode": image["mode"], "size": image["size"]},
            "camera": dict(sim["camera"]),
            "counters": counters if isinstance(counters, dict) else {}}
    return net, info


def export_policy(src: str | Path, dst: str | Path, note: str = "") -> Path:
    """Write a slim copy of a recipe checkpoint: config, online network, counters.

    What ``recipes/evaluate.py`` and ``vertinav.deploy`` need, without the target
    network, the optimizer and the RNG states -- small enough to commit.
    """
    ckpt = load_checkpoint(src)
    slim = {"format": ckpt["format"], "config": ckpt.get("config"), "model": ckpt["model"],
            "counters": ckpt.get("counters", {}), "note": str(note)}
    if slim["config"] is None:
        raise CheckpointError(f"checkpoint {src} has no 'config'; a policy file needs the recipe config")
    save_atomic(slim, dst)
    return Path(dst)


def rehash_policy(src: str | Path, dst: str | Path) -> Path:
    """Rewrite a file written before policy files carried a content hash, every key kept, with one.

    Only for files you trust: without a stored hash, damage since it was written cannot be told.
    The weights must still be finite and the file must still rebuild its network.
    """
    ckpt = load_checkpoint(src, allow_unhashed=True)
    save_atomic(ckpt, dst)
    load_q_network(dst)  # the rewritten file reads back and builds its network
    return Path(dst)


def describe_policy(path: str | Path) -> str:
    """A few lines on what a policy file holds: reward and readings, camera, frames, network, counters."""
    import yaml

    net, info = load_q_network(path)
    cfg, ckpt = info["config"], load_checkpoint(path)
    sim = cfg["env"].get("sim", {}) or {}
    params = sum(p.numel() for p in net.parameters())
    counters = ", ".join(f"{k} {v}" for k, v in sorted(info["counters"].items(), key=str)) or "none"
    cam = info["camera"]
    lines = [f"{path}: {ckpt['format']}, recipe {cfg.get('name', '?')} (seed {cfg.get('seed', '?')})",
             f"  reward: {sim.get('reward', 'proposed')}, readings: "
             f"{yaml.safe_dump(sim.get('reward_readings'), default_flow_style=True).strip()}, "
             f"params: {sim.get('reward_params') or '{}'}",
             f"  input: {info['frames']} frames of {info['height']} x {info['width']} depth "
             f"(camera {cam['height']} x {cam['width']}, {cam['hfov_deg']:g} x {cam['vfov_deg']:g} deg)",
             f"  network: {cfg['network'].get('arch', 'tsm')}, shift {cfg['network'].get('shift', 'forward')}, "
             f"{params} parameters, {len(info['actions'])} actions",
             f"  counters: {counters}",
             f"  content hash: sha256 {content_hash(ckpt)[:16]}... (checked)"]
    if ckpt.get("note"):
        lines.append(f"  note: {ckpt['note']}")
    return "\n".join(lines)
