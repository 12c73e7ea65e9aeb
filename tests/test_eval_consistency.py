"""Evaluation and replay fly what the policy file says, recordings agree with their replay, committed
results are not overwritten, and bad input ends with one line."""

from __future__ import annotations

import csv
import hashlib
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from vertinav.deploy.recording import FlightRecorder, RecordingError, read_flight
from vertinav.modules import make_q_network
from vertinav.policy import save_atomic
from script_loader import load_script

ROOT = Path(__file__).resolve().parent.parent
EVALUATE = load_script("recipes/evaluate.py")
REPLAY = load_script("recipes/replay.py")
AGENT = ROOT / "checkpoints" / "d3qn_proposed.pt"  # a trained agent: its actions change along a flight

# a non-default env: 10 Hz decisions and six actions of other speeds and names
FAST_ACTIONS = [{"name": "ahead", "vx": 0.6}, {"name": "creep", "vx": 0.2}, {"name": "left", "wz": 0.4},
                {"name": "right", "wz": -0.4}, {"name": "up", "vz": 0.3}, {"name": "down", "vz": -0.3}]
FAST_SIM = {"control_hz": 10.0, "actions": FAST_ACTIONS}
IMAGE = {"mode": "scale", "min_depth": 0.1, "max_depth": 6.0, "size": None}


def write_policy(path, sim=None, num_actions=10, seed=0):
    """A policy file (vertinav.policy's writer) of an untrained network 'trained' with ``sim`` (env.sim)."""
    torch.manual_seed(seed)
    net_cfg = {"arch": "tsm", "shift": "forward", "channels": [8, 16, 16], "hidden": 32}
    net = make_q_network(net_cfg, num_actions=num_actions, frames=6, height=36, width=48)
    cfg = {"env": {"frames": 6, "image": dict(IMAGE), "sim": dict(sim or {})}, "network": net_cfg}
    save_atomic({"format": "vertinav-d3qn-1", "config": yaml.safe_dump(cfg), "model": net.state_dict()}, path)
    return path


@pytest.fixture(scope="module")
def fast_policy(tmp_path_factory):
    return write_policy(tmp_path_factory.mktemp("fast") / "fast.pt", FAST_SIM, num_actions=len(FAST_ACTIONS))


@pytest.fixture(scope="module")
def default_policy(tmp_path_factory):
    return write_policy(tmp_path_factory.mktemp("default") / "default.pt")


def _spy_envs(monkeypatch):
    """Every env ``evaluate_job`` builds, appended to the returned list."""
    from vertinav.eval import protocol

    built, real = [], protocol.trial_env

    def spy(*args, **kwargs):
        env = real(*args, **kwargs)
        built.append(env)
        return env

    monkeypatch.setattr(protocol, "trial_env", spy)
    return built


# ------------------------------------------------------------ the policy file's env is the one flown
def test_a_policy_trained_at_another_rate_and_action_list_flies_them(fast_policy, tmp_path, monkeypatch):
    """evaluate.py flies a 10 Hz, six-action policy at 10 Hz with its six actions, and so does the random
    policy beside it; its recording names them and replays at 10 Hz with full agreement."""
    built = _spy_envs(monkeypatch)
    out = tmp_path / "out"
    summary = EVALUATE.main(["trials=2", "maps=[map_a]", "generalisation=null", "methods.baseline=null",
                             f"methods.proposed={fast_policy}", "flight_time_cap=1.5", f"out_dir={out}", "jobs=1",
                             "record.trials=1", f"record.dir={tmp_path / 'rec'}"])
    assert len(built) == 3  # proposed, random, baseline (null: random)
    for env in built:
        sim = env.base_env.sim
        assert sim.cfg["control_hz"] == 10.0 and sim.step_time == pytest.approx(0.1)
        assert env.base_env.action_names == [a["name"] for a in FAST_ACTIONS]
        assert [(a.vx, a.wz, a.vz) for a in sim.actions] == [(a.get("vx", 0.0), a.get("wz", 0.0), a.get("vz", 0.0))
                                                            for a in FAST_ACTIONS]
        assert env.action_spec.shape[-1] == 6 and sim.cfg["max_steps"] == 15  # 1.5 s at 10 Hz
    rows = list(csv.DictReader((out / "trials.csv").open()))
    for r in rows:  # a trial flying to the cap made 15 decisions of 0.1 s
        steps = sum(int(r[f"n_{k}"]) for k in ("forward", "turn", "climb", "descend"))
        assert steps == round(float(r["flight_time"]) / 0.1)
    assert all(summary["map_a"][m]["t_mean"] <= 1.5 + 1e-6 for m in ("random", "baseline", "proposed"))
    rec_path = tmp_path / "rec" / "proposed_map_a_trial0.mcap"
    rec = read_flight(rec_path)
    meta = rec["metadata"]
    assert meta["control_hz"] == 10.0 and meta["action_names"] == [a["name"] for a in FAST_ACTIONS]
    np.testing.assert_allclose(np.diff(rec["depth_stamps"]), 0.1, atol=1e-5)
    res = REPLAY.main([f"recording={rec_path}", f"checkpoint={fast_policy}", "plot=false", f"out={tmp_path / 'rp'}"])
    decided = [r for r in res["rows"] if r["source"] == "frame"]
    assert res["runner"].control_period == pytest.approx(0.1) and len(decided) == len(rec["action"])
    assert res["agreement"] == 1.0


def test_the_job_and_trial_env_carry_every_flight_key(fast_policy, default_policy):
    """policy_flight reads the file's env; trial_env builds it; a job whose settings contradict its policy
    file is refused naming the key; a default policy's env is the default env, key for key."""
    from vertinav.envs.config import DEFAULT_ENV_CONFIG
    from vertinav.eval.protocol import FLIGHT_SIM_KEYS, evaluate_job, flight_differences, policy_flight, trial_env
    from vertinav.policy import CheckpointError, load_q_network

    fast = policy_flight(load_q_network(fast_policy)[1])
    default = policy_flight(load_q_network(default_policy)[1])
    assert fast["sim"]["control_hz"] == 10.0 and [a["name"] for a in fast["sim"]["actions"]] == \
        [a["name"] for a in FAST_ACTIONS]
    assert default["sim"] == {k: DEFAULT_ENV_CONFIG[k] for k in FLIGHT_SIM_KEYS}
    assert set(flight_differences(fast, default)) == {"env.sim.control_hz", "env.sim.actions"}
    assert flight_differences(default, {"sim": {}, "frames": 6, "image": IMAGE}) == []
    env = trial_env("map_a", 2, 2.0, {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}, fast["image"], fast["frames"],
                    sim=fast["sim"])
    assert env.base_env.sim.cfg["max_steps"] == 20 and env.base_env.action_names == [a["name"] for a in FAST_ACTIONS]
    env.close()
    plain = trial_env("map_a", 2, 2.0, {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}, IMAGE, 6)
    with_default = trial_env("map_a", 2, 2.0, {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}, default["image"],
                             default["frames"], sim=default["sim"])
    assert plain.base_env.sim.cfg == with_default.base_env.sim.cfg  # the default env, exactly
    plain.close(), with_default.close()
    with pytest.raises(ValueError, match="map"):
        trial_env("map_a", 1, 1.0, {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0}, IMAGE, 6, sim={"map": "map_b"})
    cfg = {"jobs": 1, "threads": 1, "seed": 1, "flight_time_cap": 0.4, "start_noise": {"xy": 0.0, "z": 0.0,
           "yaw_deg": 0.0}, "methods": {"fast": str(fast_policy)}, "epsilon": 0.0, "record": {"trials": 0}}
    with pytest.raises(CheckpointError, match=r"env\.sim\.control_hz.*env\.sim\.actions|env\.sim\.actions"):
        evaluate_job(("map_a", "fast", 1, cfg, IMAGE, 6, None, default["sim"]))
    with pytest.raises(CheckpointError, match=r"env\.frames"):
        evaluate_job(("map_a", "fast", 1, cfg, IMAGE, 4))


def test_agents_of_different_envs_are_refused_naming_the_key(fast_policy, default_policy, tmp_path, monkeypatch):
    monkeypatch.setattr(EVALUATE, "evaluate_job", lambda job: pytest.fail("flew before refusing"))
    with pytest.raises(SystemExit, match=r"different simulator settings.*env\.sim\.control_hz"):
        EVALUATE.main(["trials=1", "maps=[map_a]", "generalisation=null", f"methods.baseline={default_policy}",
                       f"methods.proposed={fast_policy}", f"out_dir={tmp_path}"])


# ------------------------------------------------------------ recordings agree with their replay
def test_replay_of_an_evaluation_recording_agrees_on_every_decision(tmp_path):
    """A trained agent's recorded trial: each action is stamped with the frame it was chosen on, so replaying
    the frames through the same policy decides every recorded action again (and the actions change)."""
    EVALUATE.main(["trials=1", "maps=[map_a]", "generalisation=null", "~methods",
                   f"+methods={{proposed: {AGENT}}}", "flight_time_cap=12", f"out_dir={tmp_path / 'out'}", "jobs=1",
                   "record.trials=1", f"record.dir={tmp_path / 'rec'}"])
    path = tmp_path / "rec" / "proposed_map_a_trial0.mcap"
    rec = read_flight(path)
    n = len(rec["action"])
    assert n == len(rec["depth"]) == len(rec["reward"]) >= 30 and len(set(rec["action"].tolist())) >= 2
    np.testing.assert_array_equal(rec["action_stamps_ns"], rec["depth_stamps_ns"])  # one stamp per decision
    assert rec["depth_stamps"][0] == 0.0  # the first frame, on which the first action was chosen
    np.testing.assert_allclose(rec["reward_stamps"], rec["depth_stamps"] + 0.2, atol=1e-5)  # earned, then given
    res = REPLAY.main([f"recording={path}", f"checkpoint={AGENT}", "plot=false", f"out={tmp_path / 'rp'}"])
    frames = [r for r in res["rows"] if r["source"] == "frame"]
    assert [r["action_index"] for r in frames] == rec["action"].tolist()
    assert [r["rec_action"] for r in frames] == rec["action"].tolist() and res["agreement"] == 1.0


def test_replay_refuses_a_policy_of_another_action_list_or_camera(fast_policy, default_policy, tmp_path):
    from vertinav.envs import DEFAULT_ACTIONS
    from vertinav.envs.simulator import parse_actions
    from vertinav.eval.trial_recorder import TrialRecorder

    g = np.random.default_rng(0)
    steps = [{"time": 0.2 * k, "depth": (1.0 + 4 * g.random((36, 48))).astype(np.float32),
              "pose": np.zeros(4, np.float32), "action": 0, "reward": 0.0, "terms": {}, "zone": 0,
              "lidar": np.ones(5, np.float32)} for k in range(4)]
    camera = {"height": 36, "width": 48, "hfov_deg": 80.0, "vfov_deg": 50.0, "max_range": 6.0}
    path = tmp_path / "trial.mcap"
    TrialRecorder(tmp_path / "trial", 1, "map_a", parse_actions(DEFAULT_ACTIONS), video=False,
                  metadata={"camera": camera, "control_hz": 5.0}).write(path, steps, 0)
    with pytest.raises(RecordingError, match=r"env\.sim\.actions"):
        REPLAY.main([f"recording={path}", f"checkpoint={fast_policy}", "plot=false", f"out={tmp_path / 'a'}"])
    other = tmp_path / "other_camera.mcap"
    TrialRecorder(tmp_path / "o", 1, "map_a", parse_actions(DEFAULT_ACTIONS), video=False,
                  metadata={"camera": {**camera, "hfov_deg": 70.0}}).write(other, steps, 0)
    with pytest.raises(RecordingError, match=r"env\.sim\.camera.*hfov_deg"):
        REPLAY.main([f"recording={other}", f"checkpoint={default_policy}", "plot=false", f"out={tmp_path / 'b'}"])
    res = REPLAY.main([f"recording={path}", f"checkpoint={default_policy}", "plot=false", f"out={tmp_path / 'c'}"])
    assert len([r for r in res["rows"] if r["source"] == "frame"]) == 4


# ------------------------------------------------------------ committed results are not overwritten
def _tree_digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(folder)).encode() + p.read_bytes())
    return h.hexdigest()


@pytest.mark.parametrize("argv, match", [
    (["out_dir=docs/results"], r"out_dir=docs/results is inside docs/.*--config-name table1 / table1_seeds"),
    (["out_dir=docs"], "out_dir=docs is inside docs/"),
    (["out_dir=docs/results/new"], "inside docs/"),
    (["record.trials=1", "record.dir=docs/rec"], "record.dir=docs/rec is inside docs/"),
    (["--config-name", "validation", "out_dir=docs/results"], "inside docs/"),
    (["--config-name", "table1", "trials=3"], r"--config-name table1 writes .* changes trials"),
    (["--config-name", "table1", "quick=true"], "changes flight_time_cap, generalisation, trials"),
    (["--config-name", "table1", "maps=[map_a]"], "changes maps"),
    (["--config-name", "table1", "generalisation=null"], "changes generalisation"),
    (["--config-name", "table1", "out_dir=docs/other"], "writes into docs/ only out_dir=docs/results"),
    (["--config-name", "table1_seeds", "seed_table.out_dir=docs/x"], "only seed_table.out_dir=docs/results"),
    (["--config-name", "table1_seeds", "epsilon=0.05"], "changes epsilon"),
])
def test_outputs_inside_docs_are_refused_before_anything_flies(argv, match, monkeypatch):
    monkeypatch.chdir(ROOT)  # the folders are relative to the repository, as the configs' own are
    monkeypatch.setattr(EVALUATE, "evaluate_job", lambda job: pytest.fail("flew before refusing"))
    before = _tree_digest(ROOT / "docs")
    with pytest.raises(SystemExit, match=match):
        EVALUATE.main([*argv, "methods.baseline=null", "methods.proposed=null"] if argv[0] != "--config-name" or
                      "table1" not in argv[1] else argv)
    assert _tree_digest(ROOT / "docs") == before


def test_a_link_into_docs_is_refused_and_the_owners_pass(tmp_path, monkeypatch):
    link = tmp_path / "results"
    link.symlink_to(ROOT / "docs" / "results")
    monkeypatch.setattr(EVALUATE, "evaluate_job", lambda job: pytest.fail("flew before refusing"))
    with pytest.raises(SystemExit, match="inside docs/"):
        EVALUATE.main([f"out_dir={link}", "methods.baseline=null", "methods.proposed=null"])
    monkeypatch.chdir(ROOT)  # the configs' own folders are relative to the repository
    for name in ("table1", "table1_seeds"):  # as they stand, and with overrides that change no result
        config = EVALUATE.CONFIG_DIR / f"{name}.yaml"
        for overrides in ([], ["jobs=1", "threads=1", "record.trials=0"]):
            EVALUATE.check_outputs(EVALUATE.load_config(config, overrides), config, EVALUATE.load_config(config, []))
    assert EVALUATE.__doc__.count("out_dir=docs") == 0  # the docstring's example writes elsewhere


# ------------------------------------------------------------ bad input and Ctrl-C: one line
def test_any_number_of_methods_gets_its_table_and_pictures(tmp_path):
    """31 methods on a procedural map: every method a colour of its own, the table and pictures written."""
    methods = ["random", *(f"agent_s{i}" for i in range(30))]
    colors = EVALUATE.method_colors(methods)
    assert len(colors) == 31 and len({str(c) for c in colors.values()}) == 31
    m = "procedural:80001"
    from vertinav.envs.maps import load_map

    start = np.asarray(load_map(m).starts[0][:3], float)
    rows, summary, paths = [], {m: {}}, {m: {}}
    for k, method in enumerate(methods):
        path = start + np.linspace(0, 1, 5)[:, None] * np.array([0.1 * k, 0.05, 0.0])
        rows.append({"map": m, "method": method, "trial": 0, "travel_distance": 0.1 * k, "flight_time": 1.0,
                     "end": "collision" if k % 2 else "time cap", "net_progress": 0.0, "bars_crossed": 0})
        summary[m][method] = {"td_mean": 0.1 * k, "td_std": 0.0, "t_mean": 1.0, "t_std": 0.0, "trials": 1,
                              "collisions": k % 2, "net_progress_mean": 0.0, "bars_crossed_mean": 0.0}
        paths[m][method] = [path]
    EVALUATE.write_outputs(tmp_path, {"maps": [m]}, summary, rows, paths, 1.0)
    assert (tmp_path / "table1.md").read_text().count(f"| {m} |") == 31
    for pic in ("td_distributions.png", "trajectories_procedural_80001.png"):
        assert (tmp_path / pic).stat().st_size > 5000


def test_ctrl_c_in_evaluate_is_one_line(default_policy, tmp_path, monkeypatch, capsys):
    """Ctrl-C after the first job: exit status 130, one line, the finished job's trials kept."""
    real, calls = EVALUATE.evaluate_job, []

    def job(j):
        calls.append(j)
        if len(calls) > 1:
            raise KeyboardInterrupt
        return real(j)

    monkeypatch.setattr(EVALUATE, "evaluate_job", job)
    with pytest.raises(SystemExit) as err:
        EVALUATE.run(["trials=1", "maps=[map_a]", "generalisation=null", f"methods.proposed={default_policy}",
                      "methods.baseline=null", "flight_time_cap=0.6", f"out_dir={tmp_path}", "jobs=1",
                      "record.trials=0"])
    assert err.value.code == 130
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines[-1] == "evaluate: interrupted" and not any("Traceback" in ln for ln in lines)
    assert len((tmp_path / "trials.csv").read_text().splitlines()) == 1 + 1  # header + the finished job's trial


def _sigint_as_at_a_terminal():
    """In the child before exec: SIGINT at its default, as a terminal's shell starts a command. A test run started
    in the background of a non-interactive shell inherits SIGINT ignored, and Python then installs no handler."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_from_the_shell_stops_the_workers_without_a_traceback(tmp_path):
    """SIGINT to the process group (a terminal's Ctrl-C) while two worker processes fly: status 130, one line."""
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, str(ROOT / "recipes" / "evaluate.py"), "trials=2",
                             "maps=[map_a,map_b]", "generalisation=null", f"methods.proposed={AGENT}",
                             f"methods.baseline={ROOT / 'checkpoints' / 'd3qn_baseline.pt'}", "flight_time_cap=1000",
                             f"out_dir={tmp_path}", "jobs=2", "threads=1", "record.trials=0"],
                            cwd=ROOT, env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                            start_new_session=True, preexec_fn=_sigint_as_at_a_terminal)
    err: list[str] = []

    def read():  # tqdm's bar ends its lines with \r: read characters, not lines
        for char in iter(lambda: proc.stderr.read(1), ""):
            err.append(char)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 240
        while "evaluation:" not in "".join(err) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.5)  # the job bar shows once the worker pool is up
        time.sleep(8.0)  # the workers import and start flying
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=120)
        reader.join(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    text = "".join(err)
    assert proc.returncode == 130, text[-3000:]
    assert "Traceback" not in text and text.strip().splitlines()[-1].endswith("evaluate: interrupted"), text[-4000:]


@pytest.fixture
def recording_with(tmp_path):
    """``recording_with(metadata)`` -> a short recording whose ``vertinav`` record holds ``metadata``."""
    def make(metadata):
        path = tmp_path / "bad.mcap"
        g = np.random.default_rng(0)
        with FlightRecorder(path, metadata=metadata) as rec:
            for k in range(3):
                rec.write_depth(0.2 * k, (1.0 + 4 * g.random((36, 48))).astype(np.float32))
        return path
    return make


@pytest.mark.parametrize("metadata, match", [
    ({"frame_timeout": "soon"}, r"'frame_timeout' must be a positive finite number of seconds, got 'soon'"),
    ({"frame_timeout": -0.5}, "'frame_timeout' must be a positive finite number"),
    ({"frame_timeout": math.nan}, "'frame_timeout' must be a positive finite number"),
    ({"envelope": {"max_vx": 0.2, "bogus": 1}}, r"'envelope' is not a safety envelope: unknown envelope key\(s\) "
                                                r"\['bogus'\]"),
    ({"envelope": {"max_vx": math.nan}}, "'envelope' is not a safety envelope: SafetyEnvelope.max_vx"),
    ({"envelope": [1, 2]}, "'envelope' must be a mapping"),
    ({"twist_scale": {"max_linear": math.nan}}, "'twist_scale' must be a mapping of"),
    ({"twist_scale": {"max_speed": 1.0}}, "'twist_scale' must be a mapping of"),
    ({"twist_scale": {"max_linear": 0.01}}, "its envelope and twist_scale do not fly"),
    ({"control_period": -1}, "'control_period' must be a finite number of seconds >= 0"),
    ({"action_names": "forward"}, "'action_names' must be a list of names"),
])
def test_replay_of_bad_recording_metadata_is_one_line(metadata, match, recording_with, default_policy, tmp_path,
                                                      capsys, monkeypatch):
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    path = recording_with(metadata)
    with pytest.raises(SystemExit) as err:
        REPLAY.run([f"recording={path}", f"checkpoint={default_policy}", "plot=false", f"out={tmp_path / 'o'}"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert err.value.code == 2 and len(lines) == 1 and lines[0].startswith("error: "), lines
    assert str(path) in lines[0] and __import__("re").search(match, lines[0]), lines[0]


@pytest.mark.parametrize("argv, match", [
    (["frame_timeout=nan"], "frame_timeout must be a finite number"),
    (["frame_timeout=0"], "frame_timeout must be in (0, inf) s"),
    (["max_faults=0"], "max_faults must be in [1, inf)"),
    (["watchdog_hz=-1"], "watchdog_hz must be in [0, inf) Hz"),
    (["max_faults=abc"], "max_faults must be an integer"),
    (["frame_timout=1"], "frame_timout is not a setting of this recipe (did you mean frame_timeout?)"),
    (["--frame-timeout", "1"], "--frame-timeout is not an option of replay.py: its settings are KEY=VALUE"),
])
def test_replay_bad_arguments_are_refused(argv, match, recording_with, default_policy, capsys):
    path = recording_with({})
    with pytest.raises(SystemExit) as err:
        REPLAY.run([f"recording={path}", f"checkpoint={default_policy}", "plot=false", *argv])
    assert err.value.code == 2 and match in capsys.readouterr().err


def test_replay_of_a_missing_recording_is_one_line(default_policy, tmp_path, capsys):
    with pytest.raises(SystemExit) as err:
        REPLAY.run([f"recording={tmp_path / 'absent.mcap'}", f"checkpoint={default_policy}", "plot=false"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert err.value.code == 2 and lines == [f"error: recording {tmp_path / 'absent.mcap'} does not exist"]
