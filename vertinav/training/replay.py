"""The replay buffer on disk, without pickle: memory-mapped tensors and a JSON manifest.

``checkpoint.save_buffer=true`` dumps the buffer with every checkpoint into
``run_dir/buffer-<frames>/``: the stored transitions as a ``TensorDict.memmap`` folder
(``storage/``: one raw ``.memmap`` file per tensor and tensordict's JSON metadata) and
``buffer.json`` with the writer's cursor and the SHA-256 of every file. The checkpoint records the
folder's name and the manifest's hash. A resume loads a buffer only when its checkpoint names
one, only after every file matches the manifest (no file missing, none added, none changed), and
reads it with ``allow_pickle=False``: a folder that is torn, tampered with or written by anything
else is refused with a :class:`BufferDumpError`, never read as zeros and never unpickled.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import torch
from tensordict import TensorDict

from vertinav.policy import CheckpointError

FORMAT = "vertinav-buffer-1"
MANIFEST = "buffer.json"
PREFIX = "buffer-"


class BufferDumpError(CheckpointError):
    """A replay buffer dump is missing, torn, tampered with or not one this library wrote."""


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()


def _files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if not p.is_dir())


def dump_buffer(buffer, run_dir: Path, frames: int) -> dict:
    """Write ``run_dir/buffer-<frames>/`` (through a temp folder and a rename); returns what the checkpoint records."""
    run_dir = Path(run_dir)
    final = run_dir / f"{PREFIX}{frames:09d}"
    tmp = run_dir / f"{final.name}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    n = len(buffer)
    if n:
        buffer.storage[:n].memmap(tmp / "storage")  # one .memmap per tensor + JSON metadata
    files = {name: _sha256(tmp / name) for name in _files(tmp)}
    manifest = {"format": FORMAT, "length": n, "max_size": int(buffer.storage.max_size),
                "writer": {k: int(v) for k, v in buffer.writer.state_dict().items() if k in ("_cursor", "_write_count")},
                "files": files}
    text = json.dumps(manifest, indent=1, sort_keys=True)
    (tmp / MANIFEST).write_text(text)
    for name in [*files, MANIFEST]:
        with (tmp / name).open("rb") as f:
            os.fsync(f.fileno())
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    return {"dir": final.name, "sha256": hashlib.sha256(text.encode()).hexdigest(), "length": n}


def load_buffer(buffer, run_dir: Path, info: dict) -> None:
    """Fill an empty ``buffer`` from the dump a checkpoint names (``info``: what :func:`dump_buffer` returned)."""
    name = str(info.get("dir", ""))
    folder = Path(run_dir) / name
    where = f"replay buffer {folder}"
    if not name.startswith(PREFIX) or "/" in name or not folder.is_dir():
        raise BufferDumpError(f"{where}: the checkpoint names a buffer dump that is not there "
                          "(resume with checkpoint.save_buffer=false to refill the buffer instead)")
    manifest_path = folder / MANIFEST
    try:
        text = manifest_path.read_text()
        manifest = json.loads(text)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise BufferDumpError(f"{where}: {MANIFEST} is missing or not JSON ({err})") from None
    if hashlib.sha256(text.encode()).hexdigest() != info.get("sha256"):
        raise BufferDumpError(f"{where}: {MANIFEST} is not the one this checkpoint wrote (its hash differs)")
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise BufferDumpError(f"{where}: not a {FORMAT} dump")
    expected = dict(manifest["files"])
    present = [f for f in _files(folder) if f != MANIFEST]
    extra, missing = sorted(set(present) - set(expected)), sorted(set(expected) - set(present))
    if extra or missing:
        raise BufferDumpError(f"{where}: does not match its manifest (unexpected: {extra[:3]}, missing: {missing[:3]})")
    for rel, digest in expected.items():
        if _sha256(folder / rel) != digest:
            raise BufferDumpError(f"{where}: {rel} changed since it was written (SHA-256 differs): torn or tampered")
    if int(manifest["max_size"]) != int(buffer.storage.max_size):
        raise BufferDumpError(f"{where}: holds a buffer of {manifest['max_size']} transitions, "
                          f"this config {buffer.storage.max_size} (buffer.size)")
    n = int(manifest["length"])
    if n:
        try:
            data = TensorDict.load_memmap(folder / "storage", allow_pickle=False)
        except Exception as err:  # noqa: BLE001 - any failure to read is a refused dump
            raise BufferDumpError(f"{where}: cannot be read without pickle ({err})") from None
        if data.batch_size != torch.Size([n]):
            raise BufferDumpError(f"{where}: holds {tuple(data.batch_size)} transitions, the manifest says {n}")
        buffer.storage.set(torch.arange(n), data.clone())
    buffer.writer.load_state_dict(dict(manifest["writer"]))


def prune_dumps(run_dir: Path, keep: str | None):
    """Delete the buffer dumps (and torn ``.tmp`` ones) in ``run_dir`` but ``keep``, the one the checkpoint names."""
    for p in Path(run_dir).glob(f"{PREFIX}*"):
        if p.is_dir() and p.name != keep:
            shutil.rmtree(p, ignore_errors=True)
