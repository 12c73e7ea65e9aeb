"""Stopping and resuming a training run: kill -9 and Ctrl-C resume exactly, a changed config is refused,
an overwrite must be asked for, logs never repeat rows, a replay buffer is never unpickled, NaN stops."""

from __future__ import annotations

import csv
import os
import pickle
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from vertinav.policy import CheckpointError, load_checkpoint
from vertinav.training import checkpoint
from vertinav.training.checkpoint import TrainingError
from vertinav.training.config import ConfigError
from vertinav.training.replay import BufferDumpError
from script_loader import load_script

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "recipes" / "d3qn.py"
# a shortened smoke run: 64 random frames, then 8 batches of learning; a checkpoint every 2 batches
EXACT = ["collector.total_frames=192", "checkpoint.interval=32", "checkpoint.save_buffer=true",
         "checkpoint.snapshots=false", "logger.eval_interval=0", "logger.log_interval=32"]
DETERMINISTIC_LOGS = ("loss", "episode_return", "episode_travel_distance", "eps", "episodes", "updates",
                      "term_collision")


def _recipe():
    return load_script("recipes/d3qn.py")


RECIPE = _recipe()


def train(run_dir, *overrides):
    with initialize_config_dir(str(ROOT / "recipes" / "config"), version_base="1.3"):
        cfg = compose("smoke", overrides=[f"run_dir={run_dir}", *overrides])
    return RECIPE.main(cfg)


def weights(run_dir):
    return load_checkpoint(Path(run_dir) / "checkpoint.pt")["loss"]


def assert_same_weights(a, b):
    wa, wb = weights(a), weights(b)
    assert wa.keys() == wb.keys()
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k


def rows(run_dir, name):
    with (Path(run_dir) / "logs" / "scalars" / f"{name}.csv").open() as f:
        return [tuple(r) for r in csv.reader(f)]


def assert_same_logs(a, b):
    for name in DETERMINISTIC_LOGS:
        assert rows(a, name) == rows(b, name), name
    steps = [int(r[0]) for r in rows(b, "updates_per_s")]  # a wall-clock rate: only its steps are comparable
    assert steps == sorted(set(steps)) == [int(r[0]) for r in rows(a, "updates_per_s")]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run every resumed one must match."""
    run_dir = tmp_path_factory.mktemp("reference")
    assert train(run_dir, *EXACT)["frames"] == 192
    return run_dir


def test_resuming_in_the_same_process_is_exact(reference, tmp_path):
    assert train(tmp_path, *EXACT[1:], "collector.total_frames=96")["frames"] == 96
    assert train(tmp_path, *EXACT)["frames"] == 192
    assert_same_weights(reference, tmp_path)
    assert_same_logs(reference, tmp_path)


def _start(run_dir, **kw):
    return subprocess.Popen([sys.executable, str(SCRIPT), "--config-name", "smoke", f"run_dir={run_dir}", *EXACT],
                            cwd=ROOT, **kw)


def _wait_for_checkpoint(run_dir, proc, at_least: int = 1, timeout=240):
    """Until the run's checkpoint holds ``at_least`` frames."""
    path = Path(run_dir) / "checkpoint.pt"
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists():
            try:
                if load_checkpoint(path)["counters"]["frames"] >= at_least:
                    return
            except CheckpointError:
                pass  # replaced while read
        if proc.poll() is not None:
            pytest.fail(f"the run ended (status {proc.returncode}) before its checkpoint held {at_least} frames")
        time.sleep(0.02)
    pytest.fail("no checkpoint in time")


def test_resuming_the_in_process_collector_is_exact(tmp_path):
    """learner=conv24 (collector.prefetch=false): the checkpoint holds the drones itself."""
    ref, run = tmp_path / "reference", tmp_path / "resumed"
    assert train(ref, *EXACT, "learner=conv24")["frames"] == 192
    assert load_checkpoint(ref / "checkpoint.pt")["env"] is not None
    assert train(run, *EXACT[1:], "collector.total_frames=96", "learner=conv24")["frames"] == 96
    assert train(run, *EXACT, "learner=conv24")["frames"] == 192
    assert_same_weights(ref, run)
    assert_same_logs(ref, run)


def test_resuming_with_pushes_every_second_batch_is_exact(tmp_path):
    """collector.weight_update_interval=2: the push schedule and the weights the collector process acts with
    (not the learner's then) are in the checkpoint too."""
    every2 = "collector.weight_update_interval=2"
    ref, run = tmp_path / "reference", tmp_path / "resumed"
    assert train(ref, *EXACT, every2)["frames"] == 192
    assert train(run, *EXACT[1:], "collector.total_frames=96", every2)["frames"] == 96
    assert load_checkpoint(run / "checkpoint.pt")["prefetch"]["calls"] == 3  # batches 64, 80, 96: mid-schedule
    assert train(run, *EXACT, every2)["frames"] == 192
    assert_same_weights(ref, run)
    assert_same_logs(ref, run)


def test_kill_9_at_random_points_then_resume_is_bit_for_bit(reference, tmp_path):
    rng = random.Random(20240611)
    seen = []
    for choice in (rng.choice([32, 64]), rng.choice([96, 128])):  # two kills, each at a random moment
        proc = _start(tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # past the first kill's checkpoint: on a fast machine the first run may have written 128 frames by then
        _wait_for_checkpoint(tmp_path, proc, max(choice, seen[-1] + 1) if seen else choice)
        time.sleep(rng.uniform(0.0, 0.1))  # mid-batch, mid-update or mid-write of the next checkpoint
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        seen.append(load_checkpoint(tmp_path / "checkpoint.pt")["counters"]["frames"])
    assert all(f < 192 for f in seen) and seen[0] < seen[1], seen  # each kill came before the end
    assert train(tmp_path, *EXACT)["frames"] == 192
    assert_same_weights(reference, tmp_path)
    assert_same_logs(reference, tmp_path)
    assert not list(tmp_path.glob("*.tmp")) and [p.name for p in tmp_path.glob("buffer-*")] == ["buffer-000000192"]


def test_ctrl_c_checkpoints_exits_0_and_resumes_exactly(reference, tmp_path):
    """A terminal's Ctrl-C: SIGINT to the whole process group, the collector process too (it ignores it; the
    learner checkpoints, with the collector's part, and stops it)."""
    proc = _start(tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    _wait_for_checkpoint(tmp_path, proc, 32)
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    stopped = [ln for ln in out.splitlines() if "stopped at" in ln]
    assert len(stopped) == 1 and "resume with: python recipes/d3qn.py --config-name smoke" in stopped[0], out
    assert f"run_dir={tmp_path}" in stopped[0] and "checkpoint.save_buffer=true" in stopped[0]
    frames = load_checkpoint(tmp_path / "checkpoint.pt")["counters"]["frames"]
    assert 32 <= frames < 192
    # what the command wrote: its overrides and config, no empty d3qn.log, no empty logs/texts, logs/videos
    assert f"- run_dir={tmp_path}" in (tmp_path / "hydra" / "overrides.yaml").read_text()
    assert (tmp_path / "hydra" / "config.yaml").exists() and not (tmp_path / "d3qn.log").exists()
    assert sorted(p.name for p in (tmp_path / "logs").iterdir()) == ["scalars"]
    assert train(tmp_path, *EXACT)["frames"] == 192
    assert_same_weights(reference, tmp_path)
    assert_same_logs(reference, tmp_path)


def test_a_second_ctrl_c_quits_at_once_without_a_traceback():
    code = ("import os, signal, time\n"
            "from vertinav.training.interrupt import StopRequest\n"
            "with StopRequest() as stop:\n"
            "    stop.armed = True\n"
            "    os.kill(os.getpid(), signal.SIGINT)\n"
            "    time.sleep(0.2)\n"
            "    assert stop.requested == 'SIGINT'\n"
            "    print('first: asked to stop', flush=True)\n"
            "    os.kill(os.getpid(), signal.SIGINT)\n"
            "    time.sleep(5)\n"
            "    print('not reached')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 130
    assert "first: asked to stop" in out.stdout and "not reached" not in out.stdout
    assert "SIGINT again: exiting now" in out.stderr and "Traceback" not in out.stderr


# ------------------------------------------------------------------------------------ run folders
TINY = ["collector.total_frames=32", "logger.eval_interval=0", "logger.log_interval=16", "checkpoint.interval=16"]


def test_a_changed_training_config_is_refused_and_leaves_the_run_alone(tmp_path):
    train(tmp_path, *TINY)
    config = (tmp_path / "hydra" / "config.yaml").read_text()
    (tmp_path / "hydra" / "overrides.yaml").write_text("- the original start\n")
    before = (tmp_path / "checkpoint.pt").read_bytes()
    with pytest.raises(ConfigError) as err:
        train(tmp_path, *TINY, "optim.lr=1e-4", "env.num_envs=4", "collector.frames_per_batch=32")
    text = str(err.value)
    assert "optim.lr: 0.00025 -> 0.0001" in text and "env.num_envs: 2 -> 4" in text
    assert "name=NEW_NAME" in text and "checkpoint.resume=false" in text
    assert (tmp_path / "checkpoint.pt").read_bytes() == before
    assert (tmp_path / "hydra" / "config.yaml").read_text() == config
    # from the command line: neither a refused resume nor a bad value rewrites the saved overrides
    procs = [subprocess.Popen([sys.executable, str(SCRIPT), "--config-name", "smoke", f"run_dir={tmp_path}", *TINY, bad],
                              cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for bad in ("optim.lr=1e-4", "optim.lr=abc")]
    for proc in procs:
        _, err = proc.communicate(timeout=240)
        assert proc.returncode == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert (tmp_path / "hydra" / "overrides.yaml").read_text() == "- the original start\n"
    assert (tmp_path / "checkpoint.pt").read_bytes() == before
    # what a resume may change: the run's length, logging, checkpointing, threads
    assert train(tmp_path, *TINY, "collector.total_frames=48", "logger.log_interval=8", "threads=1")["frames"] == 48


def test_starting_over_needs_overwrite_and_then_clears_the_run(tmp_path):
    train(tmp_path, *TINY, "checkpoint.save_buffer=true")
    assert (tmp_path / "snapshots").is_dir() and list(tmp_path.glob("buffer-*"))
    with pytest.raises(ConfigError, match="checkpoint.overwrite=true"):
        train(tmp_path, *TINY, "checkpoint.resume=false")
    assert load_checkpoint(tmp_path / "checkpoint.pt")["counters"]["frames"] == 32
    (tmp_path / "notes.txt").write_text("mine")
    counters = train(tmp_path, *TINY, "collector.total_frames=16", "checkpoint.resume=false",
                     "checkpoint.overwrite=true")
    assert counters["frames"] == 16
    assert sorted(p.name for p in (tmp_path / "snapshots").iterdir()) == ["frames_0000016.pt"]
    assert [int(r[0]) for r in rows(tmp_path, "eps")] == [16]  # no row of the old run
    assert not list(tmp_path.glob("buffer-*")) and (tmp_path / "notes.txt").read_text() == "mine"


def test_temp_files_of_a_killed_write_are_removed_at_start(tmp_path):
    train(tmp_path, *TINY)
    (tmp_path / "checkpoint.pt.abcd1234.tmp").write_bytes(b"half")
    (tmp_path / "buffer-000000016.tmp").mkdir()
    (tmp_path / "logs" / "scalars" / "eps.csv").write_text("16,1.0\n32,0.9\n48,0.8\n64,0")  # rows past the checkpoint
    train(tmp_path, *TINY)  # already complete: nothing trained, the folder tidied
    assert not list(tmp_path.glob("*.tmp"))
    assert rows(tmp_path, "eps") == [("16", "1.0"), ("32", "0.9")]


# ------------------------------------------------------------------------------- never unpickle
class _Payload:
    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):  # unpickling this touches the marker file: code from the file would run
        return (Path.touch, (Path(self.marker),))


def _payload(marker) -> bytes:
    data = pickle.dumps(_Payload(marker))
    pickle.loads(data)  # the payload is live: unpickled, it runs
    assert Path(marker).exists()
    Path(marker).unlink()
    return data


def test_a_planted_legacy_buffer_is_never_unpickled(tmp_path, capsys):
    train(tmp_path, *TINY)  # save_buffer=false: the checkpoint names no buffer
    marker = tmp_path / "pwned"
    (tmp_path / "buffer").mkdir()
    for name in ("prefetch.pkl", "sampler_metadata.pkl", "writer_metadata.pkl"):
        (tmp_path / "buffer" / name).write_bytes(_payload(marker))
    assert train(tmp_path, *TINY, "collector.total_frames=48")["frames"] == 48
    assert not marker.exists()
    assert "a replay buffer this checkpoint does not name; not loaded" in capsys.readouterr().out


@pytest.fixture(scope="module")
def with_buffer(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("with_buffer")
    train(run_dir, *TINY, "checkpoint.save_buffer=true")
    return run_dir


@pytest.mark.parametrize("tamper", ["plant_pickle", "tear_a_tensor", "edit_the_manifest", "remove_the_dump"])
def test_a_tampered_buffer_dump_is_refused_and_runs_nothing(with_buffer, tmp_path, tamper):
    import shutil

    tmp_path = tmp_path / "run"
    shutil.copytree(with_buffer, tmp_path)
    dump = tmp_path / "buffer-000000032"
    marker = tmp_path / "pwned"
    if tamper == "plant_pickle":
        (dump / "storage" / "prefetch.pkl").write_bytes(_payload(marker))
        match = "does not match its manifest"
    elif tamper == "tear_a_tensor":
        pixels = dump / "storage" / "pixels.memmap"
        pixels.write_bytes(pixels.read_bytes()[: pixels.stat().st_size // 2])
        match = "pixels.memmap changed since it was written"
    elif tamper == "edit_the_manifest":
        (dump / "buffer.json").write_text((dump / "buffer.json").read_text() + " ")  # still JSON, not the same
        match = "not the one this checkpoint wrote"
    else:
        shutil.rmtree(dump)
        match = "names a buffer dump that is not there"
    with pytest.raises(BufferDumpError, match=match):
        train(tmp_path, *TINY, "checkpoint.save_buffer=true", "collector.total_frames=48")
    assert isinstance(BufferDumpError("x"), CheckpointError)  # one line from the command line, as checkpoints
    assert not marker.exists()


def test_a_non_finite_loss_stops_before_anything_is_written(tmp_path):
    with pytest.raises(TrainingError, match=r"non-finite loss .* lower optim.lr"):
        train(tmp_path, "collector.total_frames=320", "logger.eval_interval=0", "optim.lr=1e30")
    assert not (tmp_path / "checkpoint.pt").exists() and not (tmp_path / "snapshots").exists()


def test_fine_tuning_from_a_slim_policy_file(tmp_path):
    """checkpoint.init_from=checkpoints/d3qn_proposed.pt: the online network and the target start as its weights."""
    policy_file = ROOT / "checkpoints" / "d3qn_proposed.pt"
    with initialize_config_dir(str(ROOT / "recipes" / "config"), version_base="1.3"):
        cfg = compose("d3qn", overrides=[f"run_dir={tmp_path}", f"checkpoint.init_from={policy_file}",
                                         "learner=conv24",  # the committed agent's network
                                         "env.image.size=null",  # the committed agent sees the camera's 36 x 48
                                         "collector.total_frames=16", "collector.init_random_frames=32",
                                         "buffer.size=100", "logger.eval_interval=0", "checkpoint.snapshots=false"])
    RECIPE.main(cfg)  # 16 random frames: no gradient step, the weights stay the file's
    want = load_checkpoint(policy_file)["model"]
    ckpt = load_checkpoint(tmp_path / "checkpoint.pt")
    for k, v in want.items():
        assert torch.equal(ckpt["model"][k], v), k
    online = {k: v for k, v in ckpt["loss"].items() if k.startswith("value_network_params.")}
    target = {k.replace("target_", "", 1): v for k, v in ckpt["loss"].items() if k.startswith("target_value_network_params.")}
    assert online and online.keys() == target.keys()
    assert all(torch.equal(online[k], target[k]) for k in online)


def test_checkpoints_come_by_wall_time_as_well_as_by_frames(tmp_path, monkeypatch):
    saved = []
    real = checkpoint.save_atomic  # TrainState.save writes through it

    def counting(obj, path):
        saved.append(obj["counters"]["frames"])
        return real(obj, path)

    monkeypatch.setattr(checkpoint, "save_atomic", counting)
    few = [*TINY, "collector.total_frames=64", "checkpoint.interval=1000", "checkpoint.snapshots=false"]
    train(tmp_path / "by_time", *few, "checkpoint.interval_minutes=1e-9")  # due after every batch
    assert saved == [16, 32, 48, 64]
    saved.clear()
    train(tmp_path / "at_end", *few, "checkpoint.interval_minutes=inf")
    assert saved == [64]


# the keys of a training checkpoint of format vertinav-d3qn-1: a key dropped or renamed is a new format (bump
# vertinav.policy.FORMAT and keep reading this one); a key added is read with .get, absent from older files
# (`prefetch`: a checkpoint without it resumes with new episodes)
CHECKPOINT_KEYS = {"format", "config", "model", "loss", "exploration", "optimizer", "target_updater", "counters", "rng",
                   "env", "collector", "prefetch", "n_step", "window", "buffer", "maps"}


def test_a_training_checkpoint_keeps_the_keys_of_its_format(reference):
    ckpt = load_checkpoint(reference / "checkpoint.pt")
    assert ckpt["format"] == "vertinav-d3qn-1" and set(ckpt) == CHECKPOINT_KEYS
    assert set(ckpt["counters"]) == set(checkpoint.COUNTERS) and ckpt["buffer"]["dir"]
    assert set(ckpt["window"]) >= {"return", "td", "loss"}
    # the default learner's drones step in the collector process: their state is its part, with the batch in flight
    assert ckpt["env"] is None and ckpt["collector"] is None and set(ckpt["prefetch"]) == {"held", "calls", "process"}
    assert set(ckpt["prefetch"]["process"]) == {"env", "collector", "rng", "policy"}
    assert ckpt["prefetch"]["held"] is not None
