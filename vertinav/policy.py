"""The policy file: what a trained agent is on disk, and how evaluation and deployment read it.

A recipe checkpoint (``runs/<name>/checkpoint.pt``) and its slim export (``checkpoints/*.pt``)
share one format, ``vertinav-d3qn-1``: a ``torch.save`` dict of plain tensors and strings
(``format``, ``config`` -- the resolved recipe config as YAML --, ``model``, ``counters``;
the full checkpoint adds target network, optimizer and RNG states). Files are written
atomically and read with ``weights_only=True``: loading never runs code from the file.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import torch

FORMAT = "vertinav-d3qn-1"


class CheckpointError(RuntimeError):
    """A checkpoint is missing, corrupt, or does not fit the model."""


def save_atomic(obj: dict, path: str | Path):
    """``torch.save`` to a temp file in the same folder, fsync, then ``os.replace``.

    A kill at any moment leaves either the old or the new checkpoint, never half of one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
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


def load_checkpoint(path: str | Path) -> dict:
    path = Path(path)
    if not path.exists():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # truncated zip, foreign file, pickled code...
        raise CheckpointError(f"checkpoint {path} is corrupt or not a vertinav checkpoint: {err}") from err
    if not isinstance(ckpt, dict) or "model" not in ckpt or ckpt.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {path} is not a vertinav D3QN checkpoint (missing 'format'/'model')")
    return ckpt


def load_q_network(path: str | Path):
    """Rebuild the Q network of a recipe checkpoint, without building an env.

    Returns ``(net, info)``; ``info`` holds ``config`` (the resolved recipe config
    as a dict), ``frames``, ``height``, ``width``, ``actions`` (the action list),
    ``image`` (the DepthToImage settings, ``size`` included) and ``camera`` (the
    simulated depth camera it was trained with) -- what an evaluation or a
    deployment needs to turn depth frames into the network's input.
    """
    import yaml

    from vertinav.envs.config import env_config
    from vertinav.modules import make_q_network

    ckpt = load_checkpoint(path)
    cfg = yaml.safe_load(ckpt["config"])
    sim = env_config(cfg["env"].get("env", {}))
    image = cfg["env"].get("image", {}) or {}
    size = image.get("size") or (sim["camera"]["height"], sim["camera"]["width"])
    net_cfg = dict(cfg["network"])
    frames = int(cfg["env"].get("frames", 6))
    net = make_q_network(net_cfg, num_actions=len(sim["actions"]), frames=frames, height=int(size[0]),
                         width=int(size[1]))
    try:
        net.load_state_dict(ckpt["model"])
    except RuntimeError as err:
        raise CheckpointError(f"checkpoint {path}: weights do not fit the network its config describes: {err}") from err
    net.eval()
    info = {"config": cfg, "frames": frames, "height": int(size[0]), "width": int(size[1]),
            "actions": sim["actions"], "image": {"min_depth": image.get("min_depth", 0.1),
                                                 "max_depth": image.get("max_depth", 6.0),
                                                 "mode": image.get("mode", "scale"),
                                                 "size": image.get("size")},
            "camera": dict(sim["camera"]),
            "counters": ckpt.get("counters", {})}
    return net, info


def export_policy(src: str | Path, dst: str | Path, note: str = "") -> Path:
    """Write a slim copy of a recipe checkpoint: config, online network, counters.

    What ``recipes/evaluate.py`` and ``vertinav.deploy`` need, without the target
    network, the optimizer and the RNG states -- small enough to commit.
    """
    ckpt = load_checkpoint(src)
    slim = {"format": ckpt["format"], "config": ckpt["config"], "model": ckpt["model"],
            "counters": ckpt.get("counters", {}), "note": note}
    save_atomic(slim, dst)
    return Path(dst)


def describe_policy(path: str | Path) -> str:
    """A few lines on what a policy file holds: reward and readings, camera, frames, network, counters."""
    import yaml

    net, info = load_q_network(path)
    cfg, ckpt = info["config"], load_checkpoint(path)
    sim = cfg["env"].get("env", {}) or {}
    params = sum(p.numel() for p in net.parameters())
    counters = ", ".join(f"{k} {v}" for k, v in sorted(info["counters"].items())) or "none"
    cam = info["camera"]
    lines = [f"{path}: {ckpt['format']}, recipe {cfg.get('name', '?')} (seed {cfg.get('seed', '?')})",
             f"  reward: {sim.get('reward', 'proposed')}, readings: "
             f"{yaml.safe_dump(sim.get('reward_readings'), default_flow_style=True).strip()}, "
             f"params: {sim.get('reward_params') or '{}'}",
             f"  input: {info['frames']} frames of {info['height']} x {info['width']} depth "
             f"(camera {cam['height']} x {cam['width']}, {cam['hfov_deg']:g} x {cam['vfov_deg']:g} deg)",
             f"  network: {cfg['network'].get('arch', 'tsm')}, shift {cfg['network'].get('shift', 'forward')}, "
             f"{params} parameters, {len(info['actions'])} actions",
             f"  counters: {counters}"]
    if ckpt.get("note"):
        lines.append(f"  note: {ckpt['note']}")
    return "\n".join(lines)
