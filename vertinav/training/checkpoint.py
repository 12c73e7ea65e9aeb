"""Atomic checkpoints: written to a temp file then renamed; loaded with ``weights_only=True``."""

from __future__ import annotations

import os
import random
import tempfile
from pathlib import Path

import numpy as np
import torch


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
    if not isinstance(ckpt, dict) or "model" not in ckpt or ckpt.get("format") != "vertinav-d3qn-1":
        raise CheckpointError(f"checkpoint {path} is not a vertinav D3QN checkpoint (missing 'format'/'model')")
    return ckpt


def rng_state() -> dict:
    np_state = np.random.get_state()
    return {"torch": torch.get_rng_state(), "python": list(random.getstate()[1]), "python_pos": random.getstate()[2],
            "numpy_keys": torch.from_numpy(np_state[1].astype(np.int64)), "numpy_pos": int(np_state[2])}


def set_rng_state(state: dict):
    torch.set_rng_state(state["torch"])
    random.setstate((3, tuple(state["python"]), state["python_pos"]))
    np.random.set_state(("MT19937", state["numpy_keys"].numpy().astype(np.uint32), state["numpy_pos"], 0, 0.0))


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
