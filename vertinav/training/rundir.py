"""A run's folder: which start it accepts, what it remembers, and logs kept in step with the checkpoint.

``runs/<name>/`` holds ``checkpoint.pt`` (the training state), ``snapshots/``, ``logs/``, the buffer
dump of ``checkpoint.save_buffer`` and ``hydra/config.yaml`` + ``hydra/overrides.yaml`` (the config of
the last accepted start). :meth:`RunDir.open` decides, before anything is built or written:

* a checkpoint and ``checkpoint.resume=true``: resume, but only when the training config is the
  checkpoint's (every key outside :data:`vertinav.training.config.RESUMABLE_KEYS`); otherwise a
  :class:`ConfigError` naming the keys that differ and the two ways out;
* a checkpoint and ``checkpoint.resume=false``: refused unless ``checkpoint.overwrite=true``, which
  deletes the checkpoint, snapshots, logs and buffer dumps first;
* then temp files of a killed write and buffer dumps no checkpoint names are removed, and CSV log
  rows past the checkpoint's frame count are cut, so a resumed run's logs continue without repeats.

Before any of that the folder is locked (``train.lock``, :class:`vertinav.training.lock.FolderLock`)
until :meth:`RunDir.close`: a second run on the same ``run_dir`` is refused with the pid of the one
that trains there. A resume also refuses a training map whose content changed since the checkpoint
was written: the checkpoint stores a hash of each map of ``env.sim.map`` (``maps``,
:func:`map_hashes`); a checkpoint without one has nothing to compare. The checkpoint's config is
compared under today's keys (:func:`~vertinav.training.config.training_differences` reads it through
:func:`vertinav.policy.migrate_config`: a run saved with ``env.env`` resumes as ``env.sim``).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import yaml
from omegaconf import DictConfig, OmegaConf

from vertinav.policy import CheckpointError, load_checkpoint
from vertinav.training.config import ConfigError, training_differences
from vertinav.training.lock import FolderLock
from vertinav.training.replay import prune_dumps
from vertinav.training.resume_checks import _error, _kind

TRAINING_KEYS = ("loss", "optimizer", "exploration", "counters", "rng")


# ---------------------------------------------------------------------------------------- maps
def map_hashes(env_cfg) -> dict[str, str]:
    """``{map as the config names it: SHA-256 of its content}`` for every training map of ``env.sim.map``.

    The content is the map's YAML data (a file's, by name or path) or the generated map of
    ``procedural:<seed>``, hashed as canonical JSON: an edit of the world changes it, a comment does not.
    """
    import hashlib
    import json

    from vertinav.envs.maps import MAPS_DIR, NAME_RE, parse_seed, read_map_file

    value = env_cfg.get("map", "train") if hasattr(env_cfg, "get") else env_cfg
    names = [value] if isinstance(value, str) else list(value or [])
    out = {}
    for name in map(str, names):
        if name.startswith("procedural:"):
            from vertinav.envs.procedural import generate_map

            data = generate_map(parse_seed(name))
        elif name.lower().endswith((".yaml", ".yml")):
            data = read_map_file(name)
        elif NAME_RE.fullmatch(name) and (MAPS_DIR / f"{name}.yaml").is_file():
            data = read_map_file(MAPS_DIR / f"{name}.yaml")
        else:
            continue  # an unknown map: building the env names it
        text = json.dumps(data, sort_keys=True, default=str, separators=(",", ":"))
        out[name] = hashlib.sha256(text.encode()).hexdigest()
    return out


def map_file(name: str) -> str:
    """Where a map of ``env.sim.map`` is read from (its name for ``procedural:<seed>``)."""
    from vertinav.envs.maps import MAPS_DIR

    if name.startswith("procedural:") or name.lower().endswith((".yaml", ".yml")):
        return name
    return str(MAPS_DIR / f"{name}.yaml")


def changed_maps(saved, now: dict[str, str], path) -> list[str]:
    """The maps of ``now`` whose content differs from the hashes ``saved`` in the checkpoint (none saved: none)."""
    if saved is None:
        return []  # a checkpoint from before maps were hashed: nothing to compare
    if not isinstance(saved, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in saved.items()):
        raise _error(path, "maps", f"{_kind(saved)} where this run needs {{map: sha256}}")
    return [name for name, digest in now.items() if name in saved and saved[name] != digest]


def _write_atomic(path: Path, text: str):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class RunDir:
    def __init__(self, path):
        self.path = Path(path)
        self.checkpoint = self.path / "checkpoint.pt"
        self.snapshots = self.path / "snapshots"
        self.logs = self.path / "logs"
        self.notes: list[str] = []  # one-line remarks for the user (e.g. an ignored legacy buffer)
        self.lock = FolderLock(self.path, "train", "run_dir")
        self.maps: dict[str, str] = {}  # the training maps' content hashes, stored in every checkpoint

    def __enter__(self) -> "RunDir":
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        """Release the folder's lock (the process's end releases it too, however it ends)."""
        self.lock.release()

    # --------------------------------------------------------------------------------- the start
    def open(self, cfg: DictConfig) -> dict | None:
        """Lock the folder, then accept or refuse this start; returns the checkpoint to resume from
        (``None``: a fresh start)."""
        self.lock.acquire()
        self.maps = map_hashes(cfg.env.sim)
        ckpt = None
        if self.checkpoint.exists():
            if not cfg.checkpoint.resume:
                if not cfg.checkpoint.overwrite:
                    raise ConfigError(
                        f"{self.path} already holds a run (checkpoint.pt) and checkpoint.resume=false would start "
                        "it over: add checkpoint.overwrite=true to delete its checkpoint, snapshots and logs first, "
                        "or give the new run its own folder with name=NEW_NAME")
                self.clear()
            else:
                ckpt = self._resumable(cfg)
        self.path.mkdir(parents=True, exist_ok=True)
        self._remove_temp_files()
        prune_dumps(self.path, keep=(ckpt.get("buffer") or {}).get("dir") if ckpt else None)
        if (self.path / "buffer").is_dir():
            self.notes.append(f"{self.path / 'buffer'}: a replay buffer this checkpoint does not name; "
                              "not loaded (resume never unpickles): the buffer refills")
        self.truncate_logs(ckpt["counters"]["frames"] if ckpt else 0)
        self.remember(cfg)
        return ckpt

    def _resumable(self, cfg) -> dict:
        ckpt = load_checkpoint(self.checkpoint)
        missing = [k for k in (*TRAINING_KEYS, "config") if k not in ckpt]
        if missing:
            raise CheckpointError(f"checkpoint {self.checkpoint} is not a training checkpoint (no {', '.join(missing)}; "
                                  "a slim policy file?): start over with checkpoint.resume=false checkpoint.overwrite=true, "
                                  "or fine-tune from it with checkpoint.init_from=FILE name=NEW_NAME")
        try:
            saved = yaml.safe_load(ckpt["config"])
        except yaml.YAMLError as err:
            raise CheckpointError(f"checkpoint {self.checkpoint}: its config is not YAML ({err})") from None
        now = OmegaConf.to_container(cfg, resolve=True)
        diffs = training_differences(saved if isinstance(saved, dict) else {}, now)
        if diffs:
            shown = "; ".join(diffs[:8]) + (f"; and {len(diffs) - 8} more" if len(diffs) > 8 else "")
            raise ConfigError(
                f"{self.path} was trained with another config ({shown}): resuming would mix two runs. "
                "Start a new run with name=NEW_NAME, or start this one over with checkpoint.resume=false "
                "checkpoint.overwrite=true")
        changed = changed_maps(ckpt.get("maps"), self.maps, self.checkpoint)
        if changed:
            raise ConfigError(
                f"{self.path} was trained on {', '.join(map_file(m) for m in changed)}, whose content has changed "
                "since its checkpoint was written: resuming would put the saved drones into another world. Restore "
                "the map file, start a new run with name=NEW_NAME, or start this one over with "
                "checkpoint.resume=false checkpoint.overwrite=true")
        return ckpt

    def clear(self):
        """Delete what a run wrote: checkpoint, snapshots, logs, buffer dumps and the remembered config."""
        self.checkpoint.unlink(missing_ok=True)
        for folder in (self.snapshots, self.logs, self.path / "hydra", self.path / "buffer"):
            shutil.rmtree(folder, ignore_errors=True)
        prune_dumps(self.path, keep=None)

    def _remove_temp_files(self):
        for pattern in ("*.tmp", "snapshots/*.tmp", "hydra/*.tmp"):
            for p in self.path.glob(pattern):
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)

    # ------------------------------------------------------------------------------- remembering
    def remember(self, cfg: DictConfig):
        """``hydra/config.yaml`` and ``hydra/overrides.yaml`` of this (accepted) start."""
        from hydra.core.hydra_config import HydraConfig

        _write_atomic(self.path / "hydra" / "config.yaml", OmegaConf.to_yaml(cfg))
        if HydraConfig.initialized():
            overrides = list(HydraConfig.get().overrides.task)
            _write_atomic(self.path / "hydra" / "overrides.yaml", yaml.safe_dump(overrides, default_flow_style=False))

    # ----------------------------------------------------------------------------------------- logs
    def truncate_logs(self, frames: int):
        """Cut CSV rows logged after ``frames`` (and a torn last line), so a resumed run does not repeat them."""
        for path in sorted((self.logs / "scalars").glob("*.csv")) if (self.logs / "scalars").is_dir() else []:
            kept, changed = [], False
            for line in path.read_text(errors="replace").splitlines():
                step, _, value = line.partition(",")
                try:
                    ok = float(step) <= frames
                    float(value)  # a torn last line has no value
                except ValueError:
                    ok = False
                if ok:
                    kept.append(line)
                else:
                    changed = True
            if changed:
                _write_atomic(path, "".join(f"{ln}\n" for ln in kept))
