"""The policy file (vertinav.policy): content hash, damage, non-finite weights, stale temp files, no code runs."""

from __future__ import annotations

import os
import random
import time
import zipfile
from pathlib import Path

import pytest
import torch
import yaml

from vertinav.modules import make_q_network
from vertinav.policy import (
    FORMAT,
    HASH_KEY,
    RENAMED_KEYS,
    CheckpointError,
    content_hash,
    describe_policy,
    export_policy,
    load_checkpoint,
    load_q_network,
    migrate_config,
    rehash_policy,
    remove_stale_tmp,
    save_atomic,
)

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]
NET_CFG = {"arch": "tsm", "shift": "forward", "channels": [4, 4, 4], "hidden": 8}
CFG = {"env": {"frames": 6, "image": {"mode": "scale", "min_depth": 0.1, "max_depth": 6.0, "size": [12, 16]},
               "sim": {}}, "network": NET_CFG}


def _policy(seed=0) -> dict:
    torch.manual_seed(seed)
    net = make_q_network(NET_CFG, num_actions=10, frames=6, height=12, width=16)
    return {"format": FORMAT, "config": yaml.safe_dump(CFG), "model": net.state_dict(),
            "counters": {"frames": 10, "updates": 2}, "note": "test"}


def _equal(a, b) -> bool:
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    if isinstance(a, dict):
        return isinstance(b, dict) and set(a) == set(b) and all(_equal(a[k], b[k]) for k in a)
    return a == b


@pytest.fixture()
def policy_file(tmp_path):
    path = tmp_path / "policy.pt"
    save_atomic(_policy(), path)
    return path


def test_error_type():
    assert issubclass(CheckpointError, ValueError) and issubclass(CheckpointError, RuntimeError)


def test_round_trip_carries_and_checks_the_hash(policy_file):
    raw = torch.load(policy_file, weights_only=True)
    assert isinstance(raw[HASH_KEY], str) and len(raw[HASH_KEY]) == 64
    loaded = load_checkpoint(policy_file)
    assert HASH_KEY not in loaded
    assert _equal(loaded, _policy())
    net, info = load_q_network(policy_file)
    assert info["height"] == 12 and info["width"] == 16 and info["counters"] == {"frames": 10, "updates": 2}


def test_content_hash_is_of_the_content():
    a, b = _policy(0), _policy(0)
    assert content_hash(a) == content_hash(dict(reversed(list(b.items()))))  # key order does not matter
    b["model"] = {k: v.clone() for k, v in b["model"].items()}  # nor storage
    assert content_hash(a) == content_hash(b)
    for change in (lambda d: d["model"].__setitem__(next(iter(d["model"])), next(iter(d["model"].values())) + 1e-7),
                   lambda d: d["counters"].__setitem__("frames", 11), lambda d: d.__setitem__("note", "test "),
                   lambda d: d.__setitem__("config", d["config"].replace("0.1", "0.2")),
                   lambda d: d["model"].__setitem__("extra", torch.zeros(1))):
        c = _policy(0)
        change(c)
        assert content_hash(c) != content_hash(a)
    # the same values as another dtype or shape are other content
    assert content_hash({"x": torch.zeros(4)}) != content_hash({"x": torch.zeros(4, dtype=torch.float64)})
    assert content_hash({"x": torch.zeros(4)}) != content_hash({"x": torch.zeros(2, 2)})
    assert content_hash({"x": 1}) != content_hash({"x": 1.0}) != content_hash({"x": True})


def _tensor_data_span(path) -> tuple[int, int]:
    """Byte range of the largest tensor's data inside the torch.save zip."""
    with zipfile.ZipFile(path) as z:
        info = max((i for i in z.infolist() if "/data/" in i.filename), key=lambda i: i.file_size)
        with open(path, "rb") as f:
            f.seek(info.header_offset + 26)
            name_len, extra_len = int.from_bytes(f.read(2), "little"), int.from_bytes(f.read(2), "little")
        start = info.header_offset + 30 + name_len + extra_len
        return start, start + info.file_size


def test_a_bit_flip_in_the_weights_is_refused(policy_file, tmp_path):
    data = bytearray(policy_file.read_bytes())
    start, end = _tensor_data_span(policy_file)
    rng = random.Random(0)
    for k in range(20):
        flipped = bytearray(data)
        pos = rng.randrange(start, end)
        flipped[pos] ^= 1 << rng.randrange(8)
        path = tmp_path / f"flip{k}.pt"
        path.write_bytes(bytes(flipped))
        assert torch.load(path, weights_only=True)  # torch itself reads it, with a changed weight
        with pytest.raises(CheckpointError, match="does not match the hash stored in it"):
            load_checkpoint(path)


def test_a_bit_flip_anywhere_never_reads_changed_values(policy_file, tmp_path):
    """Over 300 random single-bit flips across the whole file, each is refused or reads the original content."""
    data = policy_file.read_bytes()
    original = load_checkpoint(policy_file)
    rng = random.Random(1)
    refused = 0
    for k in range(300):
        flipped = bytearray(data)
        flipped[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        path = tmp_path / "flip.pt"
        path.write_bytes(bytes(flipped))
        try:
            got = load_checkpoint(path)
        except CheckpointError:
            refused += 1
            continue
        assert _equal(got, original), k  # a flip in zip padding or an unread record: the content is intact
    assert refused > 200


@pytest.mark.parametrize("fraction", [0.0, 0.1, 0.5, 0.9, 0.999])
def test_a_truncated_file_is_refused(policy_file, tmp_path, fraction):
    data = policy_file.read_bytes()
    path = tmp_path / "cut.pt"
    path.write_bytes(data[: int(len(data) * fraction)])
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(path)


def test_a_file_without_a_hash_is_refused_with_the_way_out(tmp_path):
    old = tmp_path / "old.pt"
    torch.save(_policy(), old)  # as files were written before they carried a hash
    with pytest.raises(CheckpointError, match=r"no content hash.*recipes/export_policy.py mode=rehash src=.*old.pt dst=NEW.pt"):
        load_checkpoint(old)
    with pytest.raises(CheckpointError, match="no content hash"):
        load_q_network(old)
    new = rehash_policy(old, tmp_path / "new.pt")
    assert _equal(load_checkpoint(new), _policy())  # every key kept, weights bit for bit


def _export_policy_script(monkeypatch, *argv):
    import runpy
    import sys

    monkeypatch.setattr(sys, "argv", ["export_policy.py", *map(str, argv)])
    runpy.run_path(str(ROOT / "recipes" / "export_policy.py"), run_name="__main__")


def test_rehash_from_the_command_line(tmp_path, monkeypatch, capsys):
    old = tmp_path / "old.pt"
    torch.save(_policy(), old)
    _export_policy_script(monkeypatch, "mode=rehash", f"src={old}", f"dst={tmp_path / 'n.pt'}")
    assert "wrote" in capsys.readouterr().out
    assert _equal(load_checkpoint(tmp_path / "n.pt"), _policy())
    with pytest.raises(SystemExit) as err:  # one message, not a traceback
        _export_policy_script(monkeypatch, "mode=describe", f"src={old}")
    lines = capsys.readouterr().err.splitlines()
    assert err.value.code == 2 and len(lines) == 1 and lines[0].startswith("error: ")
    assert "mode=rehash" in lines[0]


def test_an_edited_hash_is_refused(tmp_path):
    ckpt = _policy()
    ckpt[HASH_KEY] = "0" * 64
    torch.save(ckpt, tmp_path / "x.pt")
    with pytest.raises(CheckpointError, match="does not match"):
        load_checkpoint(tmp_path / "x.pt")
    ckpt[HASH_KEY] = 5
    torch.save(ckpt, tmp_path / "x.pt")
    with pytest.raises(CheckpointError, match="does not match"):
        load_checkpoint(tmp_path / "x.pt")


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_weights_are_never_written_nor_read(tmp_path, bad):
    ckpt = _policy()
    key = next(iter(ckpt["model"]))
    ckpt["model"][key] = ckpt["model"][key].clone()
    ckpt["model"][key].view(-1)[3] = bad
    with pytest.raises(CheckpointError, match=f"refusing to write.*model.{key} holds NaN or infinite"):
        save_atomic(ckpt, tmp_path / "nan.pt")
    assert not (tmp_path / "nan.pt").exists() and not list(tmp_path.glob("*.tmp"))
    ckpt[HASH_KEY] = content_hash(ckpt)  # a well-formed file with NaN weights (as a diverged run would write)
    torch.save(ckpt, tmp_path / "nan.pt")
    with pytest.raises(CheckpointError, match="non-finite weights is refused"):
        load_checkpoint(tmp_path / "nan.pt")
    with pytest.raises(CheckpointError, match="non-finite"):
        load_q_network(tmp_path / "nan.pt")


def test_non_weight_values_may_be_infinite(tmp_path):
    """A training checkpoint keeps env state such as Lidar readings, which are inf when nothing is hit."""
    ckpt = _policy()
    ckpt["collector"] = {"lidar": torch.tensor([1.0, float("inf")])}
    save_atomic(ckpt, tmp_path / "c.pt")
    assert torch.isinf(load_checkpoint(tmp_path / "c.pt")["collector"]["lidar"][1])


@pytest.mark.parametrize("edit, match", [
    (lambda c: c.pop("config"), "no 'config'"),
    (lambda c: c.__setitem__("config", yaml.safe_dump({"network": NET_CFG})), "no 'env' section"),
    (lambda c: c.__setitem__("config", yaml.safe_dump({"env": CFG["env"]})), "no 'network' section"),
    (lambda c: c.__setitem__("config", "env: [unclosed"), "not valid YAML"),
    (lambda c: c.__setitem__("config", "env: &e {}\nnetwork: *e\n"), "not allowed"),
    (lambda c: c.__setitem__("config", "- a list"), "not a mapping"),
    (lambda c: c.__setitem__("config", 5), "YAML text"),
    (lambda c: c.__setitem__("config", yaml.safe_dump({**CFG, "env": {**CFG["env"], "frames": 0}})), "env.frames"),
    (lambda c: c.__setitem__("config", yaml.safe_dump({**CFG, "env": {**CFG["env"],
                                                                      "sim": {"camera": {"height": 0}}}})),
     r"its config: env\.camera\.height"),
    (lambda c: c.__setitem__("config", yaml.safe_dump({**CFG, "network": {**NET_CFG, "bogus": 1}})),
     "does not build a network"),
    (lambda c: c.__setitem__("config", yaml.safe_dump({**CFG, "network": {**NET_CFG, "hidden": 16}})), "do not fit"),
    (lambda c: c.pop("model"), "missing 'model'"),
    (lambda c: c.__setitem__("format", "other-1"), "not a vertinav D3QN checkpoint"),
])
def test_malformed_policy_contents(tmp_path, edit, match):
    ckpt = _policy()
    edit(ckpt)
    save_atomic(ckpt, tmp_path / "p.pt")  # well-formed files (hash and all) with bad contents
    with pytest.raises(CheckpointError, match=match):
        load_q_network(tmp_path / "p.pt")


def test_other_files_are_refused(tmp_path):
    (tmp_path / "d.pt").mkdir()
    with pytest.raises(CheckpointError, match="not a file"):
        load_checkpoint(tmp_path / "d.pt")
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "none.pt")
    torch.save([1, 2, 3], tmp_path / "list.pt")
    with pytest.raises(CheckpointError, match="not a vertinav D3QN checkpoint"):
        load_checkpoint(tmp_path / "list.pt")
    (tmp_path / "text.pt").write_text("hello")
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(tmp_path / "text.pt")


class _Payload:
    def __reduce__(self):
        return (os.system, (f"touch {_Payload.marker}",))


def test_a_pickle_payload_never_runs(tmp_path):
    _Payload.marker = tmp_path / "ran"
    ckpt = _policy()
    ckpt["note"] = _Payload()
    torch.save(ckpt, tmp_path / "evil.pt")
    with pytest.raises(CheckpointError, match="corrupt or not a vertinav checkpoint"):
        load_checkpoint(tmp_path / "evil.pt")
    assert not _Payload.marker.exists()
    with pytest.raises(CheckpointError, match="cannot be stored in a policy file"):
        save_atomic(ckpt, tmp_path / "evil2.pt")  # nothing weights_only loading would refuse is written


def test_stale_temp_files_are_removed_when_saving(tmp_path):
    stale = [tmp_path / "checkpoint.pt.k3j9a_x1.tmp", tmp_path / "frames_0000100.pt.abcdefgh.tmp"]
    keep = [tmp_path / "notes.tmp", tmp_path / "checkpoint.pt.short.tmp", tmp_path / "other.txt"]
    for p in stale + keep:
        p.write_bytes(b"half a checkpoint")
        os.utime(p, (time.time() - 60, time.time() - 60))
    fresh = tmp_path / "policy.pt.zzzzzzzz.tmp"  # a write that started after this one: left alone
    fresh.write_bytes(b"in progress")
    os.utime(fresh, (time.time() + 60, time.time() + 60))
    save_atomic(_policy(), tmp_path / "policy.pt")
    assert not any(p.exists() for p in stale)
    assert all(p.exists() for p in keep) and fresh.exists()
    assert remove_stale_tmp(tmp_path / "absent") == []


def test_export_and_describe(policy_file, tmp_path):
    dst = export_policy(policy_file, tmp_path / "slim.pt", note="n")
    assert _equal(load_checkpoint(dst)["model"], _policy()["model"])
    text = describe_policy(dst)
    assert "content hash: sha256" in text and "(checked)" in text


@pytest.mark.parametrize("name", ["d3qn_proposed", "d3qn_baseline"])
def test_committed_checkpoints_carry_a_hash(name):
    path = ROOT / "checkpoints" / f"{name}.pt"
    assert isinstance(torch.load(path, weights_only=True)[HASH_KEY], str)
    net, info = load_q_network(path)
    assert info["frames"] == 6 and (info["height"], info["width"]) == (36, 48)
    assert all(torch.isfinite(p).all() for p in net.parameters())


# ------------------------------------------------------------------ stored configs under today's keys
OLD_KEY_FILES = [ROOT / "checkpoints" / "table1_tuned" / "proposed_s0.pt",
                 ROOT / "checkpoints" / "tuning" / "baseline_default_s0.pt"]


def test_migrate_config_renames_env_env_to_env_sim_in_a_copy():
    old = {"name": "x", "env": {"frames": 6, "env": {"map": "train", "camera": {"height": 12}}}, "network": {}}
    new = migrate_config(old)
    assert new == {"name": "x", "env": {"frames": 6, "sim": {"map": "train", "camera": {"height": 12}}},
                   "network": {}}
    assert "env" in old["env"] and "sim" not in old["env"]  # the stored config itself is not changed
    new["env"]["sim"]["camera"]["height"] = 1
    assert old["env"]["env"]["camera"]["height"] == 12
    assert migrate_config(new) == new  # today's keys pass as they are
    assert migrate_config("text") == "text" and migrate_config({"env": None}) == {"env": None}
    assert RENAMED_KEYS == {"env.env": "env.sim"}
    with pytest.raises(CheckpointError, match=r"policy\.pt: holds both env\.env and env\.sim"):
        migrate_config({"env": {"env": {}, "sim": {}}}, "policy.pt")


def test_a_policy_file_saved_with_env_env_loads_exports_and_describes(tmp_path):
    path = tmp_path / "old.pt"
    old = {**CFG, "env": {**{k: v for k, v in CFG["env"].items() if k != "sim"},
                          "env": {"camera": {"height": 24, "width": 32}, "reward": "baseline"}}}
    save_atomic({**_policy(), "config": yaml.safe_dump(old)}, path)
    _, info = load_q_network(path)
    assert info["config"]["env"]["sim"] == old["env"]["env"] and "env" not in info["config"]["env"]
    assert info["camera"]["height"] == 24 and info["camera"]["width"] == 32
    assert "reward: baseline" in describe_policy(path)
    dst = export_policy(path, tmp_path / "slim.pt")
    assert load_checkpoint(dst)["config"] == yaml.safe_dump(old)  # copied as stored, read as today's
    assert load_q_network(dst)[1]["config"]["env"]["sim"] == old["env"]["env"]


@pytest.mark.parametrize("path", OLD_KEY_FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_a_committed_checkpoint_saved_with_env_env_loads_with_env_sim(path):
    from vertinav.eval.protocol import policy_flight
    from vertinav.policy import file_sha256

    sha = file_sha256(path)
    stored = yaml.safe_load(load_checkpoint(path)["config"])
    assert "env" in stored["env"] and "sim" not in stored["env"]  # written under the old key
    _, info = load_q_network(path)
    env = info["config"]["env"]
    assert "sim" in env and "env" not in env and env["sim"] == stored["env"]["env"]
    assert policy_flight(info)["sim"]["actions"] == info["actions"]
    assert f"reward: {stored['env']['env'].get('reward', 'proposed')}" in describe_policy(path)
    assert file_sha256(path) == sha  # read, not rewritten
