"""Snapshot selection on validation maps (studies/selection.py, studies/select_checkpoint.py)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

import select_checkpoint
from selection import run_snapshots, select_snapshot, validate_policy
from vertinav.policy import CheckpointError, load_checkpoint

ROOT = Path(__file__).resolve().parents[2]
PROPOSED, BASELINE = ROOT / "checkpoints" / "d3qn_proposed.pt", ROOT / "checkpoints" / "d3qn_baseline.pt"
FAST = {"maps": ("train",), "trials": 2, "cap_s": 6.0}


@pytest.fixture
def run_dir(tmp_path):
    snaps = tmp_path / "run" / "snapshots"
    snaps.mkdir(parents=True)
    shutil.copy(BASELINE, snaps / "frames_0000100.pt")
    shutil.copy(PROPOSED, snaps / "frames_0000200.pt")
    shutil.copy(PROPOSED, snaps / "frames_0000300.pt")  # the same weights as 200: a tie
    (snaps / "notes.txt").write_text("not a snapshot")
    return tmp_path / "run"


def test_snapshots_are_listed_in_frame_order_and_filtered(run_dir):
    assert [f for f, _ in run_snapshots(run_dir)] == [100, 200, 300]
    assert [f for f, _ in run_snapshots(run_dir, min_frames=200)] == [200, 300]
    with pytest.raises(CheckpointError, match="no frames_"):
        run_snapshots(run_dir.parent)


def test_best_mean_td_wins_and_ties_go_to_the_later_snapshot(run_dir):
    result = select_snapshot(run_dir, **FAST)
    scores = {s["frames"]: s for s in result["scores"]}
    assert scores[200]["td_mean"] == scores[300]["td_mean"]  # same weights, same seeded trials
    best = max(s["td_mean"] for s in result["scores"])
    assert result["scores"][[s["path"] for s in result["scores"]].index(result["best"])]["td_mean"] == best
    tied = select_snapshot(run_dir, min_frames=200, **FAST)  # only the two identical snapshots
    assert tied["best_frames"] == 300
    for s in result["scores"]:
        assert s["maps"]["train"]["collisions"] <= 2
        assert s["net_progress_mean"] <= 1.5 * s["td_mean"] + 0.5  # centre-line arc vs path: see test_evaluation


def test_validation_is_deterministic_and_refuses_test_maps():
    a = validate_policy(PROPOSED, **FAST)
    b = validate_policy(PROPOSED, **FAST)
    assert a == b and a["td_mean"] > 0
    with pytest.raises(ValueError, match="map_a"):
        validate_policy(PROPOSED, maps=("train", "map_a"))
    with pytest.raises(ValueError, match="procedural:90002"):
        validate_policy(PROPOSED, maps=("procedural:90002",))


def test_the_command_writes_selection_and_exports_the_winner(run_dir, tmp_path):
    dst = tmp_path / "selected.pt"
    result = select_checkpoint.main([str(run_dir), "--maps", "train", "--trials", "2", "--cap", "6", "--min-frames", "200",
                          "--export", str(dst)])
    saved = json.loads((run_dir / "selection.json").read_text())
    assert saved["best"] == result["best"] and saved["settings"]["min_frames"] == 200
    assert {s["frames"] for s in saved["scores"]} == {200, 300}
    exported, winner = load_checkpoint(dst), load_checkpoint(result["best"])
    assert "selected from" in exported["note"]
    for k, v in winner["model"].items():
        torch.testing.assert_close(exported["model"][k], v)
