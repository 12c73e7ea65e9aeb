"""Training runs an adversarial user cannot mix, corrupt or crash.

- One writer per folder: a second ``recipes/d3qn.py`` on a run_dir, a second sweep on a sweep_dir, is
  refused with the holder's pid; the lock goes with its process, however that ends.
- Sweep points are keyed by their resolved values: ``[1e-4, 0.0001]`` is one value, refused.
- A resealed checkpoint (valid content hash) whose values do not fit this run -- negative or string
  counters, an Adam moment of another shape, an RNG state of another size, a shrunk drone state -- is a
  CheckpointError naming the key, before anything is loaded or run.
- A resume refuses a training map whose content changed; a checkpoint without map hashes resumes.
- A full disk while writing a checkpoint, a read-only or misplaced run_dir, a map path too long:
  one line and a non-zero exit, the previous checkpoint intact. Every recipe ends OSError and Ctrl-C
  in one line.
"""

from __future__ import annotations

import errno
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from vertinav.cli import one_line_errors
from vertinav.policy import CheckpointError, load_checkpoint, save_atomic
from vertinav.training.checkpoint import TrainingError
from vertinav.training.config import ConfigError
from script_loader import load_script

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "recipes" / "d3qn.py"
RECIPE = load_script("recipes/d3qn.py")
# 32 frames of two drones, learning from frame 16 (Adam has state), a checkpoint every 16 frames, 3-step returns;
# the collector in this process, whose drones the checkpoint holds itself (the prefetching collector's: PREFETCH)
TINY = ["collector.total_frames=32", "collector.init_random_frames=16", "logger.eval_interval=0",
        "logger.log_interval=16", "checkpoint.interval=16", "checkpoint.snapshots=false", "learner=conv24"]
PREFETCH = TINY[:-1]  # the default learner: its drones step in a collector process a batch ahead


def train(run_dir, *overrides):
    with initialize_config_dir(str(ROOT / "recipes" / "config"), version_base="1.3"):
        cfg = compose("smoke", overrides=[f"run_dir={run_dir}", *overrides])
    return RECIPE.main(cfg)


def one_line(capsys, fn, *args) -> tuple[int, str]:
    """(exit status, error line) of ``fn(*args)`` under the recipes' one-line wrapper: one ``error:`` line
    (the progress bar aside), no traceback."""
    with pytest.raises(SystemExit) as exit_:
        with one_line_errors("d3qn"):
            fn(*args)
    err = capsys.readouterr().err
    errors = [ln for ln in err.replace("\r", "\n").splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "Traceback" not in err, err
    return exit_.value.code, errors[0] + "\n"


@pytest.fixture(scope="module")
def base_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("base") / "run"
    assert train(run_dir, *TINY)["updates"] > 0
    ckpt = load_checkpoint(run_dir / "checkpoint.pt")
    assert ckpt["optimizer"]["state"] and ckpt["env"] is not None and ckpt["n_step"] is not None
    return run_dir


def copy_run(base, tmp_path) -> Path:
    run = tmp_path / "run"
    shutil.copytree(base, run)
    return run


def reseal(run: Path, edit) -> bytes:
    """Edit the run's checkpoint and write it back with a valid content hash; its bytes."""
    ckpt = load_checkpoint(run / "checkpoint.pt")
    edit(ckpt)
    save_atomic(ckpt, run / "checkpoint.pt")
    return (run / "checkpoint.pt").read_bytes()


# ------------------------------------------------------------------------------ one writer per folder
def _wait(predicate, proc, timeout=300):
    end = time.monotonic() + timeout
    while not predicate():
        if proc.poll() is not None:
            pytest.fail(f"the first run ended (status {proc.returncode}) before it was seen writing")
        if time.monotonic() > end:
            pytest.fail("the first run wrote nothing in time")
        time.sleep(0.05)


def test_a_second_training_run_on_a_run_dir_is_refused_naming_the_first_ones_pid(tmp_path, capsys):
    run = tmp_path / "run"
    long_run = ["collector.total_frames=100000", "logger.eval_interval=0", "checkpoint.interval=16",
                "checkpoint.snapshots=false"]
    first = subprocess.Popen([sys.executable, str(SCRIPT), "--config-name", "smoke", f"run_dir={run}", *long_run],
                             cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait(lambda: (run / "checkpoint.pt").exists(), first)  # it trains: its checkpoint is there
        # the second asks for a run length of its own (a key a resume may change): without the lock it would
        # resume the first one's checkpoint and write into its folder at once
        short = [*long_run[1:], "collector.total_frames=48"]
        with pytest.raises(TrainingError, match=rf"run_dir={run} is in use: pid {first.pid} \(train\)"):
            train(run, *short)
        # from the command line: one line, exit status 2, nothing of the first run touched
        second = subprocess.run([sys.executable, str(SCRIPT), "--config-name", "smoke", f"run_dir={run}", *short],
                                cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert second.returncode == 2, second.stderr[-2000:]
        assert second.stderr.strip().splitlines() == [
            f"error: run_dir={run} is in use: pid {first.pid} (train) holds {run / 'train.lock'}; wait for it to "
            "end, or give this one another folder"]
        assert "resumed" not in second.stdout
        assert first.poll() is None  # the first run trains on
    finally:
        first.send_signal(signal.SIGKILL)  # a crash: the kernel drops its lock
        first.wait()
    frames = load_checkpoint(run / "checkpoint.pt")["counters"]["frames"]
    rows = (run / "logs" / "scalars" / "eps.csv").read_text().splitlines() if (
        run / "logs" / "scalars" / "eps.csv").exists() else []
    assert len(rows) == len(set(rows))  # no row written twice by two runs
    # the lock went with the killed process: the same run resumes
    assert train(run, *long_run[1:], f"collector.total_frames={frames + 16}")["frames"] == frames + 16


def _hold(folder: Path, role: str) -> subprocess.Popen:
    """A process that holds ``folder/<role>.lock`` (flock, its pid and role written in) until killed."""
    code = ("import fcntl, os, sys, time\nos.makedirs(sys.argv[1], exist_ok=True)\n"
            "f = open(os.path.join(sys.argv[1], sys.argv[2] + '.lock'), 'w')\n"
            "fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)\nf.write(f'{os.getpid()} {sys.argv[2]}\\n')\nf.flush()\n"
            "print('held', flush=True)\ntime.sleep(600)\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(folder), role], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_held_lock_refuses_before_anything_is_written_and_goes_with_its_holder(tmp_path):
    run = tmp_path / "run"
    holder = _hold(run, "train")
    try:
        with pytest.raises(TrainingError, match=rf"pid {holder.pid}"):
            train(run, *TINY)
        assert sorted(p.name for p in run.iterdir()) == ["train.lock"]  # no config, log or checkpoint
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert train(run, *TINY)["frames"] == 32
    assert train(run, *TINY)["frames"] == 32  # a finished run releases its lock on return, too


def test_a_second_sweep_on_a_sweep_dir_is_refused_naming_the_first_ones_pid(tmp_path, capsys, monkeypatch):
    import ray

    def no_ray(*a, **k):
        raise AssertionError("a refused sweep must not start Ray")

    monkeypatch.setattr(ray, "init", no_ray)
    holder = _hold(tmp_path, "sweep")
    try:
        with pytest.raises(SystemExit) as exit_:
            load_script("recipes/sweep.py").main(["recipe=smoke", "seeds=[0]", f"sweep_dir={tmp_path}",
                                                  "evaluation.maps=[map_a]"])
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    err = capsys.readouterr().err
    assert exit_.value.code == 2
    assert err.strip().splitlines() == [f"error: sweep_dir={tmp_path} is in use: pid {holder.pid} (sweep) holds "
                                         f"{tmp_path / 'sweep.lock'}; wait for it to end, or give this one another "
                                         "folder"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.lock"]


@pytest.mark.parametrize("grid, message", [
    ("grid={optim.lr: [1e-4, 0.0001]}", r"grid.optim.lr: 0.0001 and 0.0001 are the same value"),
    ("grid={loss.n_steps: [1, 1.0]}", r"grid.loss.n_steps: 1 and 1.0 are the same value"),
    ("grid={recipe: [smoke, smoke]}", r"grid.recipe: 'smoke' and 'smoke' are the same value"),
])
def test_equal_sweep_points_are_refused_before_anything_runs(tmp_path, grid, message):
    with pytest.raises(SystemExit, match=message):
        load_script("recipes/sweep.py").prepare(["recipe=smoke", "seeds=[0,1]", f"sweep_dir={tmp_path}", grid])
    assert not any(tmp_path.iterdir())


def test_two_recipes_that_compose_the_same_config_are_one_point(tmp_path):
    """Points keyed by their resolved config: a recipe that only renames smoke trains smoke again."""
    config = tmp_path / "config"
    config.mkdir()
    (config / "smoke_again.yaml").write_text("defaults:\n  - smoke\n  - _self_\n")
    sweep_dir = tmp_path / "sweep"
    with pytest.raises(SystemExit, match=r"compose the same training config \(smoke_s0 and smoke_again_s0"):
        load_script("recipes/sweep.py").prepare([f"recipe_dir={config}", "recipe=smoke", "seeds=[0]",
                                                 f"sweep_dir={sweep_dir}", "grid={recipe: [smoke, smoke_again]}"])
    assert not sweep_dir.exists()


def test_a_sweep_with_failed_runs_says_which_on_stderr(tmp_path, capsys, monkeypatch):
    import vertinav.distributed.sweep as machinery

    def half_done(runs, settings, write=print):
        (Path(settings.sweep_dir) / "sweep.md").write_text("| table |\n")
        (Path(settings.sweep_dir) / "sweep.json").write_text(json.dumps({"plan": {"failed": [runs[1].name]}}))
        return 1, {"per_run": []}

    monkeypatch.setattr(machinery, "run_sweep", half_done)
    tmp_path.mkdir(exist_ok=True)
    rc = load_script("recipes/sweep.py").main(["recipe=smoke", "seeds=[0,1]", f"sweep_dir={tmp_path}",
                                               "evaluation.maps=[map_a]"])
    out = capsys.readouterr()
    assert rc == 1 and out.out.strip().splitlines()[-1] == "seeds_done=1"
    assert out.err.strip().splitlines() == [
        f"error: 1 of 2 runs did not finish (smoke_s1); their [failed] lines above say why; the table in {tmp_path} "
        "has the others"]


# ------------------------------------------------------------------------ resealed checkpoints
def _set(path: str, value):
    """An edit that sets ``ckpt[a][b]...`` (``a.b.c``; integers index lists and the optimizer's state)."""
    def edit(ckpt):
        keys = [int(k) if k.lstrip("-").isdigit() else k for k in path.split(".")]
        obj = ckpt
        for k in keys[:-1]:
            obj = obj[k]
        obj[keys[-1]] = value(obj[keys[-1]]) if callable(value) else value
    return edit


def _double_a_weight(ckpt):
    key = "value_network_params.module.0.module.conv1.bias"  # a module state's keys hold dots
    ckpt["loss"][key] = ckpt["loss"][key].double()


def _drop_a_drone(ckpt):
    ckpt["env"]["sims"] = ckpt["env"]["sims"][:1]


RESEALED = {
    "negative frames": (_set("counters.frames", -500), r"counters.frames: a int \(-500\) where this run needs an "
                                                       r"integer in \[0, 2\*\*62\]"),
    "string counter": (_set("counters.updates", "2"), r"counters.updates: a str \('2'\)"),
    "float counter": (_set("counters.episodes", 1.5), r"counters.episodes: a float"),
    "unknown counter": (_set("counters.epochs", 3), r"counters: .*'epochs'.* where this run needs the keys"),
    "torch RNG state cut": (_set("rng.torch", lambda t: t[:100]), r"rng.torch: a uint8 tensor of shape \(100,\) "
                                                                  r"where this run needs a uint8 tensor of shape \(5056,\)"),
    "python RNG state cut": (_set("rng.python", lambda v: v[:600]), r"rng.python: not 625 integers"),
    "python RNG state out of range": (_set("rng.python", lambda v: [2 ** 40, *v[1:]]), r"rng.python: not 625"),
    "numpy RNG keys as floats": (_set("rng.numpy_keys", lambda t: t.double()), r"rng.numpy_keys: a float64 tensor"),
    "numpy RNG position": (_set("rng.numpy_pos", 9999), r"rng.numpy_pos: a int \(9999\)"),
    "drone state shrunk": (_set("env.sims.0.mujoco", lambda t: t[:-4]), r"env.sims\[0\].mujoco: a float64 tensor "
                                                                         r"of shape \(56,\) where this run needs a "
                                                                         r"float64 tensor of shape \(60,\)"),
    "a drone dropped": (_drop_a_drone, r"env.sims: 1 entries where this run flies 2"),
    "an observation of another size": (_set("env.last.0.dict.depth.ndarray", lambda t: t[:10]),
                                       r"env.last\[0\].dict.depth.ndarray: a float32 tensor of shape \(10, 48\)"),
    "a method shadowed": (_set("env.sims.0.sim.step", 3), r"env.sims\[0\].sim.step: not an attribute"),
    "a string step count": (_set("env.sims.0.sim.steps", "16"), r"env.sims\[0\].sim.steps: a str \('16'\)"),
    "a controller integral as text": (_set("env.sims.0.controller.int_x", "0.1"), r"controller.int_x: a str"),
    "a foreign generator": (_set("env.sims.0.sim.rng", {"generator": {"bit_generator": "MT19937", "state": {}}}),
                            r"env.sims\[0\].sim.rng: not a PCG64 generator state"),
    "weights in float64": (_double_a_weight, r"loss.value_network_params.module.0.module.conv1.bias: a float64 "
                                             r"tensor of shape \(8,\) where this run needs a float32 tensor"),
    "an exploration epsilon of another shape": (_set("exploration.eps", lambda t: t.reshape(1)),
                                                r"exploration.eps: a float32 tensor of shape \(1,\)"),
    "a target updater rate as text": (_set("target_updater.eps", "0.995"), r"target_updater.eps: a str"),
    "a frame stack of another size": (_set("collector.carrier.data.pixels", lambda t: t[:, :5]),
                                      r"collector.carrier.data.pixels: a uint8 tensor of shape \(2, 5, 24, 32\)"),
    "an n-step window of another length": (_set("n_step.batch_size", [2, 7]), r"n_step.batch_size: \[2, 7\] where "
                                                                             r"this run needs \[2, 1..3\]"),
    "an n-step reward of another shape": (_set("n_step.data.next.reward", lambda t: t[..., :0]),
                                          r"n_step.data.next.reward: a float32 tensor"),
    "a metrics window of text": (_set("window.loss", "0.5"), r"window.loss: not a list of numbers"),
    "Adam's step as an integer": (_set("optimizer.state.0.step", 2), r"optimizer.state.0.step: a int \(2\)"),
    "Adam's second moment negative": (_set("optimizer.state.1.exp_avg_sq", lambda t: -t - 1),
                                      r"optimizer.state.1.exp_avg_sq: holds negative values"),
    "Adam for another parameter": (_set("optimizer.state.99", {}), r"optimizer.state.99: no parameter 99"),
    "a learning rate of text": (_set("optimizer.param_groups.0.lr", "fast"), r"optimizer.param_groups\[0\].lr: a str"),
}


def refused(base, tmp_path, edit, match, overrides):
    """The run ``base`` copied, its checkpoint edited and resealed, resumed with ``overrides``: one
    ``CheckpointError`` line naming the file and ``match``, and nothing trained or written."""
    run = copy_run(base, tmp_path)
    before = reseal(run, edit)
    with pytest.raises(CheckpointError, match=match) as err:
        train(run, *overrides, "collector.total_frames=48")
    assert str(err.value).startswith(f"checkpoint {run / 'checkpoint.pt'}: ") and "\n" not in str(err.value)
    assert (run / "checkpoint.pt").read_bytes() == before  # nothing trained, nothing written


@pytest.mark.parametrize("case", list(RESEALED))
def test_a_resealed_checkpoint_that_does_not_fit_is_refused_naming_the_key(base_run, tmp_path, case):
    refused(base_run, tmp_path, *RESEALED[case], TINY)


@pytest.fixture(scope="module")
def prefetch_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("prefetch") / "run"
    assert train(run_dir, *PREFETCH)["updates"] > 0
    ckpt = load_checkpoint(run_dir / "checkpoint.pt")
    assert ckpt["env"] is None and ckpt["prefetch"]["held"] is not None and ckpt["prefetch"]["process"]["env"]
    return run_dir


def _drop_a_process_drone(ckpt):
    ckpt["prefetch"]["process"]["env"]["sims"] = ckpt["prefetch"]["process"]["env"]["sims"][:1]


PREFETCH_RESEALED = {
    "a batch in flight of text": (_set("prefetch.held", "batch"), r"prefetch.held: a str \('batch'\) where this run "
                                                                  r"needs a tensordict"),
    "a collector process without its RNG": (lambda c: c["prefetch"]["process"].pop("rng"),
                                            r"prefetch.process: not a collector process's drones"),
    "a collector process's weights of another shape": (
        _set("prefetch.process.policy", lambda w: {k: v.reshape(-1) if v.ndim > 1 else v for k, v in w.items()}),
        r"prefetch.process.policy"),
    "a push count of text": (_set("prefetch.calls", "3"), r"prefetch.calls: '3' where this run needs a count"),
    "a collector process's drone dropped": (_drop_a_process_drone, r"env.sims: 1 entries where this run flies 2"),
    "a collector process's drone shrunk": (_set("prefetch.process.env.sims.0.mujoco", lambda t: t[:-4]),
                                           r"env.sims\[0\].mujoco: a float64 tensor of shape \(56,\)"),
    "an n-step window of another length": (_set("n_step.batch_size", [2, 7]), r"n_step.batch_size: \[2, 7\]"),
}


@pytest.mark.parametrize("case", list(PREFETCH_RESEALED))
def test_a_resealed_prefetch_checkpoint_that_does_not_fit_is_refused_naming_the_key(prefetch_run, tmp_path, case):
    """The local prefetching collector's part of a checkpoint (the batch in flight, the process's drones and RNG
    states) is checked as the rest: in this process, or in the collector process before it steps, one line."""
    refused(prefetch_run, tmp_path, *PREFETCH_RESEALED[case], PREFETCH)


def test_a_fitting_prefetch_checkpoint_resumes(prefetch_run, tmp_path):
    run = copy_run(prefetch_run, tmp_path)
    assert train(run, *PREFETCH, "collector.total_frames=48")["frames"] == 48


def test_a_fitting_checkpoint_resumes(base_run, tmp_path):
    run = copy_run(base_run, tmp_path)
    assert train(run, *TINY, "collector.total_frames=48")["frames"] == 48


def _saved_with_env_env(ckpt):
    """The checkpoint's config as a run saved it under the simulator's old key, env.env."""
    import yaml

    cfg = yaml.safe_load(ckpt["config"])
    cfg["env"]["env"] = cfg["env"].pop("sim")
    ckpt["config"] = yaml.safe_dump(cfg)


def test_a_checkpoint_saved_with_env_env_resumes_as_env_sim(base_run, tmp_path):
    import yaml

    run = copy_run(base_run, tmp_path)
    reseal(run, _saved_with_env_env)
    assert "env" in yaml.safe_load(load_checkpoint(run / "checkpoint.pt")["config"])["env"]
    with pytest.raises(ConfigError, match=r"trained with another config \(env\.sim\.max_steps: 500 -> 9\)"):
        train(run, *TINY, "collector.total_frames=48", "env.sim.max_steps=9")  # compared key by key, as env.sim
    assert train(run, *TINY, "collector.total_frames=48")["frames"] == 48  # resumed: 32 frames were in it
    saved = yaml.safe_load(load_checkpoint(run / "checkpoint.pt")["config"])["env"]
    assert "sim" in saved and "env" not in saved  # the resumed run writes today's keys


def test_an_adam_moment_of_another_shape_is_refused_not_a_native_crash(base_run, tmp_path):
    """The fused Adam kernel reads a moment by its parameter's size: one of another shape was a SIGSEGV."""
    run = copy_run(base_run, tmp_path)
    before = reseal(run, _set("optimizer.state.6.exp_avg", lambda t: t[:, :100].contiguous()))
    out = subprocess.run([sys.executable, str(SCRIPT), "--config-name", "smoke", f"run_dir={run}", *TINY,
                          "collector.total_frames=48"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 2, (out.returncode, out.stderr[-2000:])
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    assert "optimizer.state.6.exp_avg: a float32 tensor of shape (64, 100) where this run needs a float32 tensor " \
           "of shape (64, 1152)" in lines[0]
    assert "resumed" not in out.stdout and (run / "checkpoint.pt").read_bytes() == before


# ------------------------------------------------------------------------------------------ maps
@pytest.fixture
def own_map(tmp_path):
    path = tmp_path / "maps" / "my_train.yaml"
    path.parent.mkdir()
    shutil.copy(ROOT / "vertinav" / "maps" / "train.yaml", path)
    return path


def test_a_resume_refuses_a_changed_map_file_naming_it(tmp_path, own_map):
    run = tmp_path / "run"
    train(run, *TINY, f"env.sim.map={own_map}")
    stored = load_checkpoint(run / "checkpoint.pt")["maps"]
    assert list(stored) == [str(own_map)] and len(stored[str(own_map)]) == 64
    own_map.write_text("# a comment changes no world\n" + own_map.read_text())
    assert train(run, *TINY, f"env.sim.map={own_map}", "collector.total_frames=48")["frames"] == 48
    text = own_map.read_text()
    own_map.write_text(text.replace("{type: pillar, s: 62.0, d: 0.0, radius: 0.3}",
                                    "{type: pillar, s: 62.0, d: 0.0, radius: 0.35}"))
    assert own_map.read_text() != text
    before = (run / "checkpoint.pt").read_bytes()
    with pytest.raises(ConfigError, match=rf"was trained on {own_map}, whose content has changed since"):
        train(run, *TINY, f"env.sim.map={own_map}", "collector.total_frames=64")
    assert (run / "checkpoint.pt").read_bytes() == before


def test_a_checkpoint_without_map_hashes_still_resumes(base_run, tmp_path):
    run = copy_run(base_run, tmp_path)
    reseal(run, lambda ckpt: ckpt.pop("maps", None))
    assert train(run, *TINY, "collector.total_frames=48")["frames"] == 48
    assert "train" in load_checkpoint(run / "checkpoint.pt")["maps"]  # the resumed run stores them


def test_a_map_path_longer_than_the_file_system_allows_is_one_line(tmp_path, capsys):
    long_map = f"{tmp_path}/{'m' * 300}.yaml"
    code, err = one_line(capsys, train, tmp_path / "run", *TINY, f"env.sim.map={long_map}")
    assert code == 2 and "too long" in err.lower()
    with pytest.raises(SystemExit) as exit_:
        load_script("recipes/sweep.py").main(["recipe=smoke", "seeds=[0]", f"sweep_dir={tmp_path / 's'}",
                                              f"evaluation.maps=[{long_map}]"])
    err = capsys.readouterr().err
    assert exit_.value not in (0, None) and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "too long" in err.lower()


# ------------------------------------------------------------------------------- the file system
def _failing_torch_save(error, after: int = 1):
    """``torch.save`` that writes ``after`` files, then fails mid-file as a full disk makes torch's writer fail."""
    real = torch.save
    calls = []

    def save(obj, f, *a, **k):
        if isinstance(f, io.BytesIO):  # in memory (pickling a tensor for the collector process): no disk involved
            return real(obj, f, *a, **k)
        calls.append(1)
        if len(calls) <= after:
            return real(obj, f, *a, **k)
        f.write(b"PK\x03\x04 part of a zip")
        raise error
    return save


@pytest.mark.parametrize("error, cause", [
    (RuntimeError("[enforce fail at inline_container.cc:603] . unexpected pos 4416 vs 4310"),
     r"torch's writer failed \(\[enforce fail at inline_container.cc:603\] . unexpected pos 4416 vs 4310\); "
     r"\d+ bytes free on its file system"),
    (OSError(errno.ENOSPC, "No space left on device"), r"no space left on device"),
])
@pytest.mark.parametrize("learner", [TINY, PREFETCH], ids=["conv24", "fast"])
def test_a_full_disk_while_writing_a_checkpoint_keeps_the_previous_one(tmp_path, monkeypatch, capsys, error, cause,
                                                                       learner):
    run = tmp_path / "run"
    monkeypatch.setattr(torch, "save", _failing_torch_save(error))
    with pytest.raises(TrainingError, match=rf"could not write checkpoint {run / 'checkpoint.pt'}: {cause}; the "
                                            r"previous checkpoint is unchanged"):
        train(run, *learner)
    ckpt = load_checkpoint(run / "checkpoint.pt")  # the first one, whole and sealed
    assert ckpt["counters"]["frames"] == 16 and not list(run.glob("*.tmp"))
    monkeypatch.setattr(torch, "save", _failing_torch_save(error, after=0))
    code, err = one_line(capsys, train, run, *learner)
    assert code == 2 and err.startswith(f"error: could not write checkpoint {run / 'checkpoint.pt'}")
    monkeypatch.undo()  # room again: the run resumes from the checkpoint that was kept
    assert train(run, *learner)["frames"] == 32


def test_a_run_dir_that_is_a_file_is_one_line(tmp_path, capsys):
    (tmp_path / "run").write_text("not a folder")
    code, err = one_line(capsys, train, tmp_path / "run", *TINY)
    assert code == 2 and err == f"error: run_dir={tmp_path / 'run'}: not a folder (a file of that name is in the way)\n"
    code, err = one_line(capsys, train, tmp_path / "run" / "inside", *TINY)
    assert code == 2 and err.startswith("error: not a directory: ")
    assert (tmp_path / "run").read_text() == "not a folder"


def test_a_read_only_file_system_is_one_line(tmp_path, capsys, monkeypatch):
    def read_only(self, *a, **k):
        raise OSError(errno.EROFS, "Read-only file system", str(self))

    monkeypatch.setattr(Path, "mkdir", read_only)
    code, err = one_line(capsys, train, tmp_path / "run", *TINY)
    assert code == 2 and err == f"error: read-only file system: {tmp_path / 'run'}\n"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders: chmod does not bind")
def test_a_read_only_run_dir_is_one_line_fresh_and_on_resume(tmp_path, capsys):
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o555)
    try:
        code, err = one_line(capsys, train, parent / "run", *TINY)
        assert code == 2 and err.startswith("error: permission denied: ")
    finally:
        parent.chmod(0o755)
    run = tmp_path / "run"
    train(run, *TINY)
    before = (run / "checkpoint.pt").read_bytes()
    for p in [run, *run.rglob("*")]:
        p.chmod(0o555 if p.is_dir() else 0o444)
    try:
        code, err = one_line(capsys, train, run, *TINY, "collector.total_frames=48")
        assert code == 2 and err.startswith("error: permission denied: ")
    finally:
        for p in [run, *run.rglob("*")]:
            p.chmod(0o755 if p.is_dir() else 0o644)
    assert (run / "checkpoint.pt").read_bytes() == before


# ------------------------------------------------------------------------------- every recipe
RECIPES = ["sweep", "export_policy", "tables", "plots", "make_pictures"]  # @hydra.main: the error comes from the task


@pytest.mark.parametrize("name", RECIPES)
@pytest.mark.parametrize("error, status, line", [
    (OSError(errno.ENOSPC, "No space left on device", "out/table.json"), 2,
     "error: no space left on device: out/table.json"),
    (KeyboardInterrupt(), 130, "{name}: interrupted"),
])
def test_every_recipe_ends_os_errors_and_ctrl_c_in_one_line(name, error, status, line, monkeypatch, capsys):
    def fail(*a, **k):
        raise error

    module = load_script(f"recipes/{name}.py")
    monkeypatch.setattr(module, "plan_sweep" if name == "sweep" else "validate", fail)  # the task, after the config
    with pytest.raises(SystemExit) as exit_:
        module.main([])
    assert exit_.value.code == status
    assert capsys.readouterr().err.splitlines() == [line.format(name=name)]


def test_one_line_errors_imports_the_library_only_for_a_library_error():
    """A refused command (SystemExit), an OSError or a bug's TypeError pass the wrapper without importing
    the library's error types (torch, the simulator); a library error is still one line."""
    code = """
import sys
from vertinav.cli import one_line_errors
for exc, want in ((SystemExit(3), 3), (OSError(28, "No space left on device", "out/x"), 2)):
    try:
        with one_line_errors("x"):
            raise exc
    except SystemExit as stop:
        assert stop.code == want, (exc, stop.code)
try:
    with one_line_errors("x"):
        raise TypeError("a bug")
except TypeError:
    pass
loaded = sorted(m for m in sys.modules if m.split(".")[0] in ("torch", "mujoco") or m.startswith("vertinav.training"))
assert not loaded, loaded
from vertinav.checks import ConfigError
try:
    with one_line_errors("x"):
        raise ConfigError("bad key")
except SystemExit as stop:
    assert stop.code == 2
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stderr.splitlines() == ["error: no space left on device: out/x", "error: bad key"]


def test_a_recipe_writing_under_a_file_is_one_line(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    with pytest.raises(SystemExit) as exit_:
        load_script("recipes/make_pictures.py").main([f"out={tmp_path / 'file' / 'pictures'}"])
    assert exit_.value.code == 2
    assert capsys.readouterr().err == f"error: not a directory: {tmp_path / 'file' / 'pictures'}\n"


def test_a_sweep_refuses_to_resume_a_run_whose_map_file_changed(tmp_path, own_map):
    sweep_dir = tmp_path / "sweep"
    overrides = [*TINY, f"env.sim.map={own_map}"]
    train(sweep_dir / "smoke_s0", *overrides, "seed=0", "name=smoke_s0")  # the run the sweep would resume
    sweep = load_script("recipes/sweep.py")
    argv = ["recipe=smoke", "seeds=[0]", f"sweep_dir={sweep_dir}", "evaluation.maps=[map_a]",
            "train=[" + ",".join(f'"{o}"' for o in overrides) + "]"]
    runs, _ = sweep.prepare(argv)
    assert runs[0].frames == 32  # resumable as it stands
    own_map.write_text(own_map.read_text().replace("radius: 0.3}", "radius: 0.35}"))
    with pytest.raises(SystemExit, match=rf"smoke_s0: .*checkpoint.pt was trained on {own_map}, whose content has "
                                         "changed since"):
        sweep.prepare(argv)
