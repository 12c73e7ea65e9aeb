"""recipes/sweep.py: seeds x grid as Ray tasks, killed and resumed, each run evaluated, one table."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from script_loader import load_script
from vertinav.distributed.sweep import (Run, SweepError, bootstrap_ratio_ci, checkpoint_frames, override_value,
                                     plan_runs, render_table, sweep_table)

ROOT = Path(__file__).resolve().parents[1]
SMOKE_FRAMES = 320
KILLED_FRAMES = 1600  # the killed sweep's runs
# two seeds of the smoke recipe on a 2-CPU local Ray; a checkpoint every 64 frames leaves time to kill mid-run;
# 2 short trials on one map
SWEEP = [sys.executable, str(ROOT / "recipes" / "sweep.py"), "recipe=smoke", "seeds=[0,1]", "ray.num_cpus=2",
         "evaluation.trials=2", "evaluation.maps=[map_a]", "evaluation.flight_time_cap=3.0"]


def train(*overrides: str) -> str:
    """The sweep's ``train`` override: the smoke runs' checkpoint every 64 frames, and ``overrides``."""
    return "train=[" + ",".join(f'"{o}"' for o in ("checkpoint.interval=64", *overrides)) + "]"


def _sweep_module():
    return load_script("recipes/sweep.py")


# ------------------------------------------------------------------------ the plan and the table (no Ray)
def test_a_grid_gives_one_group_per_point_and_one_run_per_seed(tmp_path):
    runs, settings = _sweep_module().prepare(["recipe=smoke", "seeds=[0,3]", f"sweep_dir={tmp_path}",
                                              "grid={optim.lr: [1e-4, 2.5e-4]}", 'train=["loss.n_steps=1"]',
                                              "resources.threads=2"])
    assert [r.name for r in runs] == ["lr-0.0001_s0", "lr-0.0001_s3", "lr-0.00025_s0", "lr-0.00025_s3"]
    assert runs[2].overrides == ["optim.lr=0.00025", "seed=0", "name=lr-0.00025_s0",
                                 f"run_dir={tmp_path / 'lr-0.00025_s0'}", "threads=2"]
    assert all(r.recipe == "smoke" and r.total_frames == SMOKE_FRAMES and r.frames is None for r in runs)
    assert settings.train_overrides == ["loss.n_steps=1"] and settings.pair == ["lr-0.0001", "lr-0.00025"]
    assert settings.recipe_cmd[-1].endswith("d3qn.py")
    assert settings.eval_maps == [("map_a", 12), ("map_b", 12), ("map_c", 12)]  # evaluate.yaml's maps, sweep's trials
    assert settings.eval_cfg["record"]["trials"] == 0


def test_a_grid_of_recipes_trains_each_config(tmp_path):
    runs, settings = _sweep_module().prepare(["recipe=smoke", "seeds=[0]", f"sweep_dir={tmp_path}",
                                              "grid={recipe: [smoke, no_shift]}"])
    assert [(r.name, r.recipe, r.total_frames) for r in runs] == [("smoke_s0", "smoke", SMOKE_FRAMES),
                                                                  ("no_shift_s0", "no_shift", 150000)]
    assert not any(o.startswith("recipe=") for r in runs for o in r.overrides)
    assert settings.pair == ["smoke", "no_shift"]


def test_a_config_dir_grid_mixes_its_recipes_with_those_of_recipes_config(tmp_path):
    """studies/table1_v1/protocol.md's final sweep: recipe_dir=studies/config, and a grid of d3qn and baseline
    (recipes/config) with literal (studies/config), each composed as recipes/d3qn.py --config-dir would compose it."""
    from vertinav.training.config import compose_recipe

    runs, settings = _sweep_module().prepare([f"recipe_dir={ROOT / 'studies' / 'config'}", "seeds=[0]",
                                              f"sweep_dir={tmp_path}", "grid={recipe: [d3qn, baseline, literal]}"])
    assert [(r.name, r.recipe) for r in runs] == [("d3qn_s0", "d3qn"), ("baseline_s0", "baseline"),
                                                  ("literal_s0", "literal")]
    assert settings.recipe_cmd[-2:] == ["--config-dir", str(ROOT / "studies" / "config")]
    literal = compose_recipe("literal", extra_dir=ROOT / "studies" / "config")
    assert list(literal.env.sim.reward_readings) == [] and literal.env.sim.terminate_on_lidar is True


@pytest.mark.parametrize("args,message", [
    (["seeds=[0,0]"], "a seed is given twice"),
    (["seed=3"], "seed is set for each run by the sweep"),
    (['train=["optim.lrr=1"]'], "did you mean optim.lr"),
    (['train=["seed=3"]'], "seed is set for each run by the sweep"),
    (['train=["seeds=[1]"]'], "seeds is a sweep key: give it outside train"),
    (["train=[optim.lr=1e-4]"], r"train is a list of quoted KEY=VALUE strings, e.g. 'train=\[\"optim.lr=1e-4\""),
    (["recipe=smokey"], r"recipe=smokey: not a training recipe \(did you mean smoke\?\)"),
    (["recipe_dir=no/such/folder"], "recipe_dir=no/such/folder: not a folder"),
    # the old command line: the new form
    (["--config-name", "baseline"], "--config-name baseline: the training recipe is a sweep key now: give "
                                    "recipe=baseline"),
    (["--config-dir=studies/config"], "give recipe_dir=studies/config"),
    (["optim.lr=1e-4"], r"optim.lr is not a sweep key; an override of the training recipe goes in train, each "
                        r"quoted: 'train=\[\"optim.lr=1e-4\"\]'"),
    (["grid={optim.lr: []}"], "grid.optim.lr: must be a non-empty list"),
    (["compare.pair=[a,b]"], r"compare.pair=\['a', 'b'\]: must name two of the groups \['smoke'\]"),
    (["compare.metric=speed"], "compare.metric='speed'"),
    (["evaluation.maps=[map_z]"], "map_z"),
    # an ablation on the validation protocol flies no test map, not even the generalisation ones
    (["evaluation.role=validation"], r"evaluation.role=validation: .*\['map_a', 'map_b', 'map_c'\] are test maps"),
    (["evaluation.role=validation", "evaluation.maps=[procedural:80001]", "eval_generalisation=true"],
     r"\['procedural:90001', 'procedural:90002', 'procedural:90003'\] are generalisation maps, test maps of the Table I"),
    (["grid={recipe: [smoke, smokey]}"], "smokey: not a training recipe"),
    # the simulator's own rules, before Ray: the baseline reward takes none of the proposed reward's readings
    (["grid={env.sim.reward: [proposed, baseline]}"], "baseline_s0: env.sim.reward .*takes no readings"),
    # the sweep's own keys are typed (SweepConfig): "did you mean", the type, the rule
    (["resources.num_cpu=2"], r"resources.num_cpu is not a setting of this recipe \(did you mean resources.num_cpus\?\)"),
    (["resources.threads=two"], r"resources.threads must be an integer, in \[1, 256\]"),
    (["resources.num_cpus=0"], r"resources.num_cpus must be > 0 and finite, got 0"),
    (["ray.num_cpus=0"], r"ray.num_cpus must be in \[1, inf\), got 0"),
    (["evaluation.trails=3"], r"evaluation.KEY is a key of evaluate.py: .*\(did you mean trials\?\)"),
    (["sweep_dri=x"], r"sweep_dri is not a sweep key \(did you mean sweep_dir\?\)"),
    (['train=["sweep_dri=x"]'], r"; or a sweep key \(did you mean sweep_dir\?\)"),
])
def test_bad_sweep_settings_are_refused_before_anything_runs(tmp_path, args, message):
    argv = ["recipe=smoke", f"sweep_dir={tmp_path}", *args]
    with pytest.raises(SystemExit, match=message):
        _sweep_module().prepare(argv)
    assert not any(tmp_path.iterdir())


def test_override_values_are_written_in_hydras_grammar():
    assert override_value([1, "a b", None, True]) == "[1,'a b',null,true]"
    assert override_value({"swept_path": {"half_width": 0.5}}) == "{swept_path:{half_width:0.5}}"
    with pytest.raises(SweepError, match="get the same run name 'x-y'"):
        plan_runs([0], {"env.sim.reward": ["x y", "x-y"]}, "/tmp/x", "g", 1)
    with pytest.raises(SweepError, match="-1 is not an integer >= 0"):
        plan_runs([0, -1], None, "/tmp/x", "g", 1)


def test_the_table_has_seed_means_and_a_fixed_seed_bootstrap_interval():
    runs = [Run(f"{g}_s{s}", g, s, f"/r/{g}_s{s}", []) for g in ("new", "old") for s in range(4)]
    td = {"new": [10, 12, 8, 14], "old": [5, 6, 5, 4]}
    trials = {(f"{g}_s{s}", "map_a"): [{"travel_distance": td[g][s] + d, "flight_time": 1.0, "end": "time cap"}
                                       for d in (-1.0, 1.0)] for g in td for s in range(4)}
    table = sweep_table(runs, trials, "travel_distance", ["new", "old"], 2000, 0)
    assert [r["travel_distance"] for r in table["per_run"]] == td["new"] + td["old"]  # per-run means over trials
    assert [g["mean"] for g in table["per_group"]] == [11.0, 5.0]
    ratio = table["ratio"][0]
    assert ratio["ratio"] == pytest.approx(11 / 5) and ratio["a_wins"] == 4 and ratio["seeds"] == [0, 1, 2, 3]
    lo, hi = ratio["ci95"]
    assert lo < 11 / 5 < hi and (lo, hi) == bootstrap_ratio_ci(np.array(td["new"], float), np.array(td["old"], float),
                                                                2000, 0)
    paired = np.array(td["new"], float)  # seed pairs are resampled together: a run against itself is 1 every time
    assert bootstrap_ratio_ci(paired, paired.copy(), 2000, 1) == (1.0, 1.0)
    text = render_table(table)
    assert "new / old: ratio of seed means" in text and "| map_a | 2.20 |" in text
    assert "| map_a | new | 4 | 11.00 |" in text


# ------------------------------------------------------------------------------------ a real local Ray
try:
    import ray
except ImportError:  # the tests above need no Ray
    ray = None
needs_ray = pytest.mark.skipif(ray is None, reason="Ray is not installed: pip install -e '.[ray]' (CI installs it)")


def _wait_until_no_process_names(path: Path, timeout: float):
    """Until no live process has ``path`` on its command line (the training runs of a sweep into it)."""
    deadline = time.monotonic() + timeout
    while True:
        alive = []
        for proc_dir in Path("/proc").iterdir():
            try:
                if proc_dir.name.isdigit() and str(path) in (proc_dir / "cmdline").read_bytes().decode(errors="replace") \
                        and (proc_dir / "stat").read_text().split(") ")[-1][:1] not in "ZX":
                    alive.append(proc_dir.name)
            except OSError:
                continue
        if not alive:
            return
        assert time.monotonic() < deadline, f"processes {alive} still run in {path} {timeout} s after the kill"
        time.sleep(0.2)


def _wait_for_a_checkpoint(proc, sweep_dir: Path, log: Path, timeout: float):
    """Until a run of the sweep ``proc`` has written its first checkpoint; the sweep must still run."""
    deadline = time.monotonic() + timeout
    while not list(sweep_dir.glob("*/checkpoint.pt")):
        assert proc.poll() is None, log.read_text()[-3000:]
        assert time.monotonic() < deadline, f"no checkpoint after {timeout} s"
        time.sleep(0.05)


@needs_ray
def test_a_killed_sweep_resumes_each_run_from_its_checkpoint(tmp_path):
    # 1600 frames: the runs are ~1500 frames from their end when the first checkpoint (64 frames) is seen, so the
    # kill lands mid-run even on a fast machine (with 320 frames both runs could finish before their SIGTERM came)
    cmd = [*SWEEP, f"sweep_dir={tmp_path}", train(f"collector.total_frames={KILLED_FRAMES}")]
    with open(tmp_path / "killed.log", "w") as log:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, process_group=0)
        try:
            _wait_for_a_checkpoint(proc, tmp_path, tmp_path / "killed.log", timeout=300)
        finally:  # the sweep and its Ray, at once
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    # a training process outside that group gets SIGTERM as its Ray worker dies: it writes one more checkpoint
    _wait_until_no_process_names(tmp_path, timeout=120)
    at_kill = {name: checkpoint_frames(tmp_path / name) for name in ("smoke_s0", "smoke_s1")}
    # at least one run was stopped mid-way; on an idle machine the other may have finished before the kill
    resumed = {name: frames for name, frames in at_kill.items() if frames and frames < KILLED_FRAMES}
    logs = {name: (tmp_path / name / "train.log").read_text()[-1500:] for name in at_kill
            if (tmp_path / name / "train.log").exists()}
    assert resumed, (at_kill, logs)

    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert out.stdout.strip().splitlines()[-1] == "seeds_done=2"
    for name, frames in at_kill.items():
        assert checkpoint_frames(tmp_path / name) == KILLED_FRAMES
        log = (tmp_path / name / "train.log").read_text()
        if frames == KILLED_FRAMES:  # finished before the kill: evaluated, not trained again
            assert f"[trained] {name}: complete at {KILLED_FRAMES} frames (not trained again)" in out.stdout
        elif frames:  # continued from the checkpoint, not trained from 0 again
            assert f"[start] {name}: resumes from {frames} frames" in out.stdout
            assert f"[trained] {name}: {frames} -> {KILLED_FRAMES} frames" in out.stdout
            assert f"resumed from {tmp_path / name / 'checkpoint.pt'} at {frames} frames" in log
        assert f"[done] {name}: evaluated" in out.stdout
    table = json.loads((tmp_path / "sweep.json").read_text())
    assert sorted(r["run"] for r in table["per_run"]) == ["smoke_s0", "smoke_s1"]
    assert [r["trials"] for r in table["per_run"]] == [2, 2]
    assert table["per_group"][0]["group"] == "smoke" and table["per_group"][0]["seeds"] == [0, 1]
    assert (tmp_path / "sweep.md").read_text() in out.stdout
    assert len((tmp_path / "trials.csv").read_text().splitlines()) == 1 + 4

    again = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and again.stdout.strip().splitlines()[-1] == "seeds_done=2"
    for name in at_kill:
        assert f"[trained] {name}: complete at {KILLED_FRAMES} frames (not trained again)" in again.stdout
        assert f"[done] {name}: evaluation reused" in again.stdout
    assert "Started a local Ray" not in again.stdout + again.stderr  # nothing to run: Ray is not started
    assert json.loads((tmp_path / "sweep.json").read_text())["per_run"] == table["per_run"]


def test_ctrl_c_stops_the_running_runs_and_cancels_the_queued_ones(tmp_path):
    """Three runs on two CPUs: the third is queued when Ctrl-C comes; the two running ones checkpoint and
    stop, the queued one never starts (no folder), and the sweep exits 130 without a traceback."""
    cmd = [*SWEEP[:SWEEP.index("seeds=[0,1]")], "seeds=[0,1,2]", *SWEEP[SWEEP.index("seeds=[0,1]") + 1:],
           f"sweep_dir={tmp_path}", train("collector.total_frames=3200")]  # long enough that the Ctrl-C lands mid-run
    with open(tmp_path / "sweep.log", "w") as log:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
        try:
            _wait_for_a_checkpoint(proc, tmp_path, tmp_path / "sweep.log", timeout=600)
            proc.send_signal(signal.SIGINT)
            rc = proc.wait(timeout=120)
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                proc.wait(timeout=60)
    text = (tmp_path / "sweep.log").read_text()
    assert rc == 130, text[-3000:]
    assert "Traceback" not in text, text[-3000:]
    assert "training runs write their checkpoints and stop, 1 queued ones do not start" in text, text[-3000:]
    assert not (tmp_path / "smoke_s2").exists()
    _wait_until_no_process_names(tmp_path, timeout=120)
    assert any(checkpoint_frames(tmp_path / name) for name in ("smoke_s0", "smoke_s1"))
    assert "[stopped] smoke_s" in text
