"""Table I evaluation protocol, MCAP flight recordings and trial videos."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import yaml

from vertinav.deploy.recording import read_flight
from vertinav.envs import DEFAULT_ACTIONS
from vertinav.envs.simulator import parse_actions
from vertinav.eval.trial_recorder import TrialRecorder
from vertinav.eval.video import write_trial_video
from vertinav.modules import make_q_network
from vertinav.policy import save_atomic
from script_loader import load_script

ROOT = Path(__file__).resolve().parent.parent
EVALUATE = load_script("recipes/evaluate.py")


ACTIONS = parse_actions(DEFAULT_ACTIONS)


def make_steps(n=7, h=4, w=5) -> list[dict]:
    """What TrialRecorder keeps of each simulator step, with a Lidar that saw nothing once (inf)."""
    g = np.random.default_rng(0)
    lidar = (g.random((n, 5)) * 3).astype(np.float32)
    lidar[2, 1] = math.inf
    return [{"time": float(np.float32(0.2 * (i + 1))), "depth": (g.random((h, w)) * 6).astype(np.float32),
             "pose": g.standard_normal(4).astype(np.float32), "action": int(g.integers(10)),
             "reward": float(np.float32(g.standard_normal())),
             "terms": {"high_speed": float(np.float32(g.standard_normal())), "collision": 0.0},
             "lidar": lidar[i], "zone": int(g.integers(-1, 5))} for i in range(n)]


def write_trial(path, steps):
    TrialRecorder(path.with_suffix(""), 1, "map_a", ACTIONS, video=False).write(path, steps, 3)
    return path


def test_recording_round_trip_is_identical(tmp_path):
    """A simulated trial in the one flight format (ROS 1 messages) reads back exactly."""
    steps = make_steps()
    back = read_flight(write_trial(tmp_path / "f.mcap", steps))
    np.testing.assert_array_equal(back["depth"], np.stack([s["depth"] for s in steps]))
    pose = np.stack([s["pose"] for s in steps]).astype(np.float64)
    np.testing.assert_array_equal(back["pose"][:, :3], pose[:, :3])
    np.testing.assert_allclose(back["pose_yaw"], np.angle(np.exp(1j * pose[:, 3])), atol=1e-6)
    for key in ("depth", "pose", "action", "command", "reward", "lidar", "zone"):
        np.testing.assert_allclose(back[key + "_stamps"], [s["time"] for s in steps], rtol=0, atol=1e-9)
    assert back["action"].tolist() == [s["action"] for s in steps]
    np.testing.assert_array_equal(back["command"], [[ACTIONS[s["action"]].vx, ACTIONS[s["action"]].wz,
                                                     ACTIONS[s["action"]].vz] for s in steps])
    np.testing.assert_array_equal(back["reward"], [s["reward"] for s in steps])
    for k in steps[0]["terms"]:
        np.testing.assert_array_equal(back["reward_terms"][k], [s["terms"][k] for s in steps])
    np.testing.assert_array_equal(back["lidar"], np.stack([s["lidar"] for s in steps]))
    assert back["lidar"][2, 1] == math.inf
    assert back["zone"].tolist() == [s["zone"] for s in steps]
    assert set(back["status"].tolist()) == {"ok:"}
    meta = back["metadata"]
    assert (meta["map"], meta["trial"], meta["action_names"]) == ("map_a", 3, [a.name for a in ACTIONS])
    assert meta["zone_names"][0] == "high_speed" and len(back["twist"]) == 0  # no cmd_vel: not a Bebop


def test_truncated_recording_is_a_clear_error(tmp_path):
    write_trial(tmp_path / "f.mcap", make_steps(n=120, h=36, w=48))  # 3 chunks of 256 KiB
    data = (tmp_path / "f.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"cut\.mcap is truncated"):
        read_flight(tmp_path / "cut.mcap")
    torn = read_flight(tmp_path / "cut.mcap", allow_truncated=True)  # the complete chunks
    assert torn["truncated"] and 0 < len(torn["depth"]) < 120 and torn["metadata"]["map"] == "map_a"


def test_foreign_file_is_a_clear_error(tmp_path):
    (tmp_path / "x.mcap").write_bytes(b"\x89PNG\r\n\x1a\n" + b"0" * 100)
    with pytest.raises(ValueError, match=r"x\.mcap is not an MCAP recording"):
        read_flight(tmp_path / "x.mcap")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        read_flight(tmp_path / "none.mcap")


def test_trial_video(tmp_path):
    steps = make_steps(n=6, h=36, w=48)
    for i, s in enumerate(steps):
        s["pose"][:2] = (1.0 + 0.2 * i, 0.0)
    n = write_trial_video(tmp_path / "t.mp4", read_flight(write_trial(tmp_path / "t.mcap", steps)), "map_a")
    cap = cv2.VideoCapture(str(tmp_path / "t.mp4"))
    frames = 0
    while cap.read()[0]:
        frames += 1
    assert n == 6 and frames == 6


def save_untrained_checkpoint(path, height=36, width=48, sim=None):
    """A recipe-shaped checkpoint of an untrained TSM net; ``sim``: the env.sim overrides it was 'trained' with."""
    torch.manual_seed(0)
    net_cfg = {"arch": "tsm", "shift": "forward", "channels": [8, 16, 16], "hidden": 32}
    net = make_q_network(net_cfg, num_actions=10, frames=6, height=height, width=width)
    cfg = {"env": {"frames": 6, "image": {"mode": "scale", "min_depth": 0.1, "max_depth": 6.0, "size": None},
                   "sim": sim or {}}, "network": net_cfg}
    save_atomic({"format": "vertinav-d3qn-1", "config": yaml.safe_dump(cfg), "model": net.state_dict()}, path)
    return path


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    return save_untrained_checkpoint(tmp_path_factory.mktemp("ckpt") / "agent.pt")


def test_evaluate_protocol_outputs(tmp_path, tiny_checkpoint):
    out = tmp_path / "results"
    summary = EVALUATE.main(["trials=3", "maps=[map_a,map_b]", f"methods.baseline={tiny_checkpoint}",
                             f"methods.proposed={tiny_checkpoint}", "flight_time_cap=6", f"out_dir={out}",
                             "generalisation.seeds=[90001]", "generalisation.trials=2", "record.trials=1",
                             f"record.dir={tmp_path / 'rec'}"])
    table = json.loads((out / "table1.json").read_text())
    assert set(table) == {"A", "B"}
    for row in table.values():
        assert set(row) == {"random", "baseline", "proposed"}
        for s in row.values():
            assert s["trials"] == 3 and s["t_mean"] <= 6.0 + 1e-6 and s["td_mean"] >= 0
    # the same network as "baseline" and "proposed" flies identical trials: same seeds, same starts
    assert table["A"]["baseline"] == table["A"]["proposed"]
    assert "procedural:90001" in summary
    assert (out / "table1.md").read_text().count("| A |") == 3 + 1  # three methods + the ratio row
    rows = (out / "trials.csv").read_text().splitlines()
    assert len(rows) == 1 + 3 * 3 * 2 + 3 * 2  # header + 2 maps x 3 methods x 3 trials + generalisation
    import csv

    for r in csv.DictReader((out / "trials.csv").open()):
        # progress is arc length of the centre line: a drone on the inside of a bend covers a little more
        # of it than it flies (measured: 67.8 m of progress for 64.7 m TD), never twice as much
        assert abs(float(r["net_progress"])) <= 1.5 * float(r["travel_distance"]) + 0.5
        assert int(r["bars_crossed"]) >= 0
    assert "net progress (m)" in (out / "table1.md").read_text()
    for pic in ("td_distributions.png", "trajectories_map_a.png"):
        assert (out / pic).stat().st_size > 5000
    rec = read_flight(tmp_path / "rec" / "proposed_map_a_trial0.mcap")
    assert rec["depth"].shape[1:] == (36, 48) and len(rec["depth"]) == len(rec["action"]) == len(rec["reward"]) > 0
    assert rec["lidar"].shape == (len(rec["depth"]), 5) and rec["metadata"]["method"] == "proposed"
    # a recorded trial flies the full simulator: its Lidars are read (inf: nothing in range), never NaN as a
    # flight-only simulator's are
    assert not np.isnan(rec["lidar"]).any() and np.isfinite(rec["lidar"]).any()
    assert (tmp_path / "rec" / "proposed_map_a_trial0.mp4").exists()


@pytest.mark.parametrize("record_trials, method, flight_only", [(0, "agent", True), (1, "agent", False),
                                                                 (1, "random", True)])
def test_a_trial_flies_the_flight_only_simulator_unless_it_is_recorded(record_trials, method, flight_only,
                                                                        tmp_path, tiny_checkpoint, monkeypatch):
    """evaluate_job: nothing in a trial reads the Lidars or the reward, so it flies ``flight_only``; a recorded
    trial (an agent's, ``record.trials`` > 0) keeps the Lidars its recording holds."""
    from vertinav.eval import protocol

    built = []
    real = protocol.trial_env

    def spy(*args, **kwargs):
        env = real(*args, **kwargs)
        built.append(kwargs["flight_only"])
        assert all(sim.cfg["flight_only"] == kwargs["flight_only"] for sim in env.base_env.sims)
        return env

    monkeypatch.setattr(protocol, "trial_env", spy)
    cfg = {"jobs": 1, "threads": 1, "seed": 1234, "flight_time_cap": 1.0, "start_noise": {"xy": 0.3, "z": 0.15,
           "yaw_deg": 15.0}, "methods": {"agent": str(tiny_checkpoint), "random": None}, "epsilon": 0.0,
           "record": {"trials": record_trials, "dir": str(tmp_path / "rec")}}
    image = {"mode": "scale", "min_depth": 0.1, "max_depth": 6.0, "size": None}  # the tiny checkpoint's
    _, _, results, _, _ = protocol.evaluate_job(("map_a", method, 1, cfg, image, 6))
    assert built == [flight_only] and len(results) == 1
    assert (tmp_path / "rec").exists() == (not flight_only)


def save_resized_checkpoint(path, size):
    """A recipe-shaped untrained checkpoint whose 36 x 48 training camera is resized to ``size`` for its net."""
    torch.manual_seed(0)
    net_cfg = {"arch": "tsm", "shift": "forward", "channels": [8, 16, 16], "hidden": 32}
    net = make_q_network(net_cfg, num_actions=10, frames=6, height=size[0], width=size[1])
    cfg = {"env": {"frames": 6, "image": {"mode": "scale", "min_depth": 0.1, "max_depth": 6.0, "size": list(size)},
                   "sim": {}}, "network": net_cfg}
    save_atomic({"format": "vertinav-d3qn-1", "config": yaml.safe_dump(cfg), "model": net.state_dict()}, path)
    return path


def test_agents_of_different_observation_pipelines_fly_one_evaluation_each_its_own(tmp_path):
    """Agents that see different image sizes of the same simulator (the tuned Table I's 12 x 16 and 24 x 32
    agents) fly in one evaluation, each through its own pipeline: its trials are those it flies alone."""
    small = save_resized_checkpoint(tmp_path / "small.pt", (12, 16))
    mid = save_resized_checkpoint(tmp_path / "mid.pt", (24, 32))
    common = ["trials=2", "maps=[map_a]", "generalisation=null", "flight_time_cap=4", "record.trials=0", "jobs=1",
              "~methods"]
    both = EVALUATE.main([*common, f"+methods={{small_s0: {small}, mid_s0: {mid}, random: null}}",
                          f"out_dir={tmp_path / 'both'}"])
    alone = {m: EVALUATE.main([*common, f"+methods={{{m}: {p}}}", f"out_dir={tmp_path / m}"])
             for m, p in (("small_s0", small), ("mid_s0", mid))}
    for m in ("small_s0", "mid_s0"):
        assert both["map_a"][m] == alone[m]["map_a"][m]
    rows = csv_rows(tmp_path / "both" / "trials.csv")
    flown = {m: [(r["end"], r["flight_time"]) for r in rows if r["method"] == m] for m in ("small_s0", "mid_s0")}
    assert flown["small_s0"] != flown["mid_s0"]  # two networks, two different flights


def csv_rows(path):
    import csv

    with open(path) as f:
        return list(csv.DictReader(f))


def test_agent_flies_the_camera_it_was_trained_with(tmp_path, tiny_checkpoint):
    """A checkpoint trained with a non-default depth camera is evaluated through that camera, not resized."""
    camera = {"height": 24, "width": 32, "hfov_deg": 70.0}
    small = save_untrained_checkpoint(tmp_path / "small_camera.pt", 24, 32, {"camera": camera})
    from vertinav.policy import load_q_network

    info = load_q_network(small)[1]
    assert (info["height"], info["width"]) == (24, 32)
    assert info["camera"]["hfov_deg"] == 70.0 and info["camera"]["vfov_deg"] == 50.0  # merged over the defaults
    summary = EVALUATE.main(["trials=2", "maps=[map_a]", "generalisation=null", f"methods.proposed={small}",
                             "methods.baseline=null", "flight_time_cap=3", f"out_dir={tmp_path / 'out'}",
                             "record.trials=1", f"record.dir={tmp_path / 'rec'}"])
    assert "map_a" in summary
    rec = read_flight(tmp_path / "rec" / "proposed_map_a_trial0.mcap")
    assert rec["depth"].shape[1:] == (24, 32)
    with pytest.raises(SystemExit, match=r"different simulator settings.*env\.sim\.camera"):
        EVALUATE.main(["trials=2", "maps=[map_a]", "generalisation=null", f"methods.proposed={small}",
                       f"methods.baseline={tiny_checkpoint}", "flight_time_cap=3", f"out_dir={tmp_path / 'out2'}"])


def test_trials_start_from_pose_i_mod_n(tiny_checkpoint):
    env = EVALUATE.trial_env("map_a", 6, 2.0, {"xy": 0.0, "z": 0.0, "yaw_deg": 0.0},
                             {"mode": "scale", "min_depth": 0.1, "max_depth": 6.0, "size": None}, 6)
    env.set_seed(0)
    td = env.reset()
    starts = env.base_env.sim.map.starts
    for i in range(6):
        torch.testing.assert_close(td["pose"][i, :2], torch.tensor(starts[i % len(starts)][:2], dtype=torch.float32))


def test_unknown_map_and_key_are_refused(tiny_checkpoint):
    from vertinav.envs import MapError

    with pytest.raises(MapError, match="map_a"):
        EVALUATE.main(["maps=[nowhere]", "methods.baseline=null", "methods.proposed=null"])
    with pytest.raises(SystemExit, match="bogus"):
        EVALUATE.main(["bogus=1"])


def test_default_outputs_go_to_an_ignored_run_folder():
    """A quick look from the README never writes into the committed docs/results/."""
    import subprocess

    cfg = EVALUATE.load_config(EVALUATE.CONFIG, [])
    assert cfg["out_dir"].startswith("runs/eval/20")  # runs/eval/<date_time>
    ignored = subprocess.run(["git", "check-ignore", "-q", cfg["out_dir"] + "/table1.md"], cwd=ROOT)
    assert ignored.returncode == 0
    # only the named config of the committed table writes into docs/results/
    assert EVALUATE.load_config(EVALUATE.CONFIG_DIR / "table1.yaml", [])["out_dir"] == "docs/results"
    assert {k: v for k, v in EVALUATE.load_config(EVALUATE.CONFIG_DIR / "table1.yaml", []).items()
            if k != "out_dir"} == {k: v for k, v in cfg.items() if k != "out_dir"}
    with pytest.raises(SystemExit, match="trials must be"):
        EVALUATE.main(["trials=-3"])
    with pytest.raises(SystemExit, match="known: .*table1"):
        EVALUATE.main(["--config-name", "tabel1"])


def test_a_map_given_by_path_evaluates_and_draws(tmp_path, tiny_checkpoint):
    src = ROOT / "vertinav" / "maps" / "map_a.yaml"
    nested = tmp_path / "some" / "dir"
    nested.mkdir(parents=True)
    (nested / "my_map.yaml").write_text(src.read_text())
    out = tmp_path / "out"
    summary = EVALUATE.main(["trials=2", f"maps=[{nested / 'my_map.yaml'}]", "generalisation=null",
                             f"methods.proposed={tiny_checkpoint}", "methods.baseline=null", "flight_time_cap=2",
                             f"out_dir={out}", "record.trials=0"])
    assert str(nested / "my_map.yaml") in summary
    assert (out / "trajectories_my_map.png").stat().st_size > 5000
    assert EVALUATE.picture_name("procedural:90001") == "procedural_90001"


def test_quick_look_flies_two_short_trials_and_writes_rows_per_job(tmp_path, tiny_checkpoint, capsys):
    summary = EVALUATE.main(["quick=true", "maps=[map_a]", "generalisation=null", f"methods.proposed={tiny_checkpoint}",
                             "methods.baseline=null", "flight_time_cap=4", f"out_dir={tmp_path}", "record.trials=0"])
    assert "quick look: trials=2" in capsys.readouterr().out
    assert all(summary["map_a"][m]["trials"] == 2 for m in ("random", "baseline", "proposed"))
    rows = (tmp_path / "trials.csv").read_text().splitlines()
    assert len(rows) == 1 + 3 * 2 and rows[0].startswith("map,method,trial,")


def test_a_method_is_added_with_hydras_plus(tmp_path, tiny_checkpoint):
    summary = EVALUATE.main(["trials=1", "maps=[map_a]", "generalisation=null", "~methods.baseline",
                             "~methods.proposed", f"+methods.agent_s1={tiny_checkpoint}", "flight_time_cap=1",
                             f"out_dir={tmp_path}", "record.trials=0"])
    assert set(summary["map_a"]) == {"random", "agent_s1"}
    with pytest.raises(SystemExit, match="agent_s2"):
        EVALUATE.main([f"methods.agent_s2={tiny_checkpoint}"])


def _job(checkpoint, epsilon, trials=3, disturbance=None):
    from vertinav.eval.protocol import evaluate_job

    cfg = yaml.safe_load(EVALUATE.CONFIG.read_text())
    cfg.update(methods={"agent": str(checkpoint)}, flight_time_cap=8.0, epsilon=epsilon, jobs=1, threads=1,
               record={"dir": "unused", "trials": 0}, disturbance=disturbance)
    image = {"mode": "scale", "min_depth": 0.1, "max_depth": 6.0, "size": None}
    return evaluate_job(("map_a", "agent", trials, cfg, image, 6))[2]


def test_eval_epsilon_is_seeded_and_changes_the_actions(tiny_checkpoint):
    greedy = _job(tiny_checkpoint, 0.0)
    explore = _job(tiny_checkpoint, 1.0)
    assert _job(tiny_checkpoint, 1.0) == explore  # the same seed gives the same epsilon draws
    assert _job(tiny_checkpoint, 0.0) == greedy
    counts = lambda rs: [(r["n_forward"], r["n_turn"], r["n_climb"], r["n_descend"]) for r in rs]
    # a greedy net picks one action per input, so its trials' counts differ from uniform-random ones
    assert counts(greedy) != counts(explore)
    # epsilon = 1: every action group gets used (4 climb/descend of 10 actions, 40 steps per trial)
    assert all(min(c) > 0 for c in counts(explore))


def test_eval_disturbance_is_seeded_and_changes_the_flights(tiny_checkpoint):
    push = {"force_std": 0.1, "time_constant": 1.0}
    calm, pushed = _job(tiny_checkpoint, 0.0), _job(tiny_checkpoint, 0.0, disturbance=push)
    assert _job(tiny_checkpoint, 0.0, disturbance=push) == pushed  # the same trials for every method and run
    assert [r["travel_distance"] for r in pushed] != [r["travel_distance"] for r in calm]


def test_malformed_eval_disturbance_is_refused_before_flying(tiny_checkpoint):
    with pytest.raises(SystemExit, match="time_constant"):
        EVALUATE.main(["methods.baseline=null", "methods.proposed=null", "disturbance={force_std: 0.1}"])


def test_eval_epsilon_out_of_range_is_refused(tiny_checkpoint):
    with pytest.raises(ValueError, match="epsilon"):
        _job(tiny_checkpoint, 1.5)


def test_training_time_evaluation_flies_the_protocols_trials(tiny_checkpoint):
    """The recipe's periodic greedy evaluation is the protocol's flight loop: the same trials
    (start pose i mod n, the same seed) give the same results as fly_trials directly."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from vertinav.eval.protocol import fly_trials
    from vertinav.modules import make_qvalue_actor
    from vertinav.policy import load_q_network
    from vertinav.training.builders import make_eval_env
    from vertinav.training.evaluation import fly_greedy

    net, _ = load_q_network(tiny_checkpoint)
    env_cfg = {"frames": 6, "image": {"mode": "scale", "min_depth": 0.1, "max_depth": 6.0, "size": None}, "sim": {}}
    env = make_eval_env(env_cfg, "map_a", 15, trials=3)
    actor = make_qvalue_actor(net, env.action_spec)
    got = fly_greedy(env, actor, 3, seed=7)
    starts = env.base_env.sim.map.starts
    assert len(got) == 3 and all(r["flight_time"] <= 3.0 + 1e-6 for r in got)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        want, paths = fly_trials(make_eval_env(env_cfg, "map_a", 15, trials=3), actor, 3, 7, "direct",
                                 progress=False)
    assert got == want
    for i, p in enumerate(paths):  # trial i from start pose i (perturbed by the env's start noise)
        assert abs(p[0][0] - starts[i][0]) < 0.5 and abs(p[0][1] - starts[i][1]) < 0.5


def test_the_validation_protocol_flies_only_validation_maps(tmp_path):
    """--config-name validation: procedural maps 80001-80003, no generalisation maps; a test map is refused."""
    from vertinav.eval.splits import VALIDATION_MAPS

    for bad, why in (("maps=[map_a]", "test maps"), ("maps=[train]", "training maze"),
                     ("generalisation={seeds: [90001], trials: 1}", "generalisation")):
        with pytest.raises(SystemExit, match=why):
            EVALUATE.main(["--config-name", "validation", bad])
    summary = EVALUATE.main(["--config-name", "validation", "trials=1", "flight_time_cap=1.0",
                             "methods.baseline=null", "methods.proposed=null", f"out_dir={tmp_path}", "jobs=1"])
    assert list(summary) == list(VALIDATION_MAPS)
    assert all(summary[m]["random"]["trials"] == 1 for m in VALIDATION_MAPS)
