"""studies/seed_study.py: trains a recipe over seeds, flies each run, and compares the groups."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

import seed_study as study_script

ROOT = Path(__file__).resolve().parents[2]
QUICK_EVAL = ["--eval", "maps=[map_a]", "flight_time_cap=2.0"]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    runs = tmp_path_factory.mktemp("study")
    report = study_script.main(["smoke", "--group", "smk", "--seeds", "0", "1", "--trials", "2", "--push",
                         "--runs", str(runs), *QUICK_EVAL])
    return runs, report


def test_every_seed_is_trained_and_flown_greedy_and_with_the_push(study):
    runs, report = study
    for seed in (0, 1):
        assert (runs / f"smk_s{seed}" / "checkpoint.pt").exists()
        for kind in ("greedy", "push"):
            with open(runs / f"eval_smk_s{seed}_{kind}" / "trials.csv", newline="") as f:
                rows = list(csv.DictReader(f))
            assert {r["method"] for r in rows} == {f"smk_s{seed}"} and len(rows) == 2
    assert "## smk, greedy" in report and "## smk, push" in report
    assert "| map_a | smk | s0 " in report and ", s1 " in report


def test_a_second_call_reuses_the_runs_and_gives_the_same_report(study):
    runs, report = study
    mtime = (runs / "eval_smk_s0_greedy" / "trials.csv").stat().st_mtime
    again = study_script.main(["smoke", "--group", "smk", "--seeds", "0", "1", "--trials", "2", "--push",
                        "--runs", str(runs), *QUICK_EVAL])
    assert again == report
    assert (runs / "eval_smk_s0_greedy" / "trials.csv").stat().st_mtime == mtime
    assert "run already complete" in (runs / "smk_s0.log").read_text()


def test_an_evaluation_with_fewer_trials_is_flown_again(study):
    runs, _ = study
    report = study_script.main(["smoke", "--group", "smk", "--seeds", "0", "--trials", "3", "--runs", str(runs), *QUICK_EVAL])
    with open(runs / "eval_smk_s0_greedy" / "trials.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == 3
    assert "| map_a | smk | s0 " in report


def test_against_another_group_gives_the_ratio(study, tmp_path):
    runs, _ = study
    other = tmp_path / "other.csv"  # the same flights under another group's name: the ratio is 1
    with open(runs / "eval_smk_s0_greedy" / "trials.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    with open(other, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows({**r, "method": "ref_s0"} for r in rows)
    report = study_script.main(["smoke", "--group", "smk", "--seeds", "0", "--trials", "2", "--runs", str(runs),
                         "--against", str(other), "--metric", "flight_time", *QUICK_EVAL])
    assert "| map_a | smk | s0 2.0 |" in report and "| map_a | ref | s0 2.0 |" in report
    assert "| map_a | 1.00 | 0/1 | 1.00-1.00 |" in report


def test_bad_arguments_are_refused_with_the_reason(tmp_path):
    with pytest.raises(SystemExit):
        study_script.main(["no_such_recipe", "--group", "x", "--seeds", "0", "--runs", str(tmp_path)])
    with pytest.raises(SystemExit):
        study_script.main(["smoke", "--group", "bad_name", "--seeds", "0", "--runs", str(tmp_path)])
    with pytest.raises(SystemExit, match="not named <group>_s<seed>"):
        study_script._group_of([str(ROOT / "docs" / "results" / "trials.csv")])
    assert not any(tmp_path.iterdir())  # refused before anything ran


def test_a_config_of_studies_config_is_trained_through_the_config_dir(monkeypatch, tmp_path):
    """combined lives in studies/config: the training command adds it to Hydra's search path."""
    calls = []

    def record(cmd, log):
        calls.append(cmd)
        raise RuntimeError("stop after the first command")

    monkeypatch.setattr(study_script, "_run", record)
    with pytest.raises(RuntimeError, match="stop after"):
        study_script.main(["combined", "--group", "cmb", "--seeds", "0", "--runs", str(tmp_path)])
    cmd = calls[0]
    assert cmd[1] == str(ROOT / "recipes" / "d3qn.py")
    assert cmd[cmd.index("--config-dir") + 1] == str(ROOT / "studies" / "config")
    assert cmd[cmd.index("--config-name") + 1] == "combined" and "seed=0" in cmd and "name=cmb_s0" in cmd
