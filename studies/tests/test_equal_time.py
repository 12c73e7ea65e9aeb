"""Equal training time between two runs (studies/equal_time.py)."""

from __future__ import annotations

import pytest

import equal_time
from equal_time import EqualTimeError, frames_at, snapshot_at_or_before, training_times


def _run(root, name, rows, snapshots=()):
    run = root / name
    (run / "logs" / "scalars").mkdir(parents=True)
    (run / "logs" / "scalars" / "frames_per_s.csv").write_text("".join(f"{f},{r}\n" for f, r in rows))
    (run / "snapshots").mkdir()
    for frames in snapshots:
        (run / "snapshots" / f"frames_{frames:07d}.pt").write_bytes(b"")
    return run


def test_training_time_is_frames_over_the_logged_rate(tmp_path):
    run = _run(tmp_path, "a", [(2000, 100.0), (4000, 80.0), (6000, 60.0)])
    assert training_times(run) == [(2000, 20.0), (4000, 50.0), (6000, 100.0)]


def test_frames_at_interpolates_between_log_rows_and_from_zero(tmp_path):
    times = [(2000, 20.0), (4000, 50.0), (6000, 100.0)]
    assert frames_at(times, 10.0) == pytest.approx(1000.0)   # before the first row: from 0 frames at 0 s
    assert frames_at(times, 35.0) == pytest.approx(3000.0)   # halfway from 20 s to 50 s
    assert frames_at(times, 100.0) == pytest.approx(6000.0)
    with pytest.raises(EqualTimeError, match="train it further"):
        frames_at(times, 101.0)


def test_the_snapshot_is_the_last_one_at_or_before_the_frames(tmp_path):
    run = _run(tmp_path, "b", [(1000, 10.0)], snapshots=(5000, 10000, 15000))
    (run / "snapshots" / "frames_x.pt").write_bytes(b"")  # not a snapshot name
    assert snapshot_at_or_before(run, 14999.7)[0] == 10000
    assert snapshot_at_or_before(run, 15000)[0] == 15000
    with pytest.raises(EqualTimeError, match="no snapshot at or before 4999"):
        snapshot_at_or_before(run, 4999)


def test_the_slower_run_is_read_at_the_faster_runs_whole_time(tmp_path, capsys):
    fast = _run(tmp_path, "fast", [(5000, 100.0), (10000, 100.0)])  # 100 s for 10k frames
    slow = _run(tmp_path, "slow", [(5000, 62.5), (10000, 50.0)], snapshots=(5000, 10000))  # 80 s, 200 s
    r = equal_time.equal_time(fast, slow)
    assert r["seconds"] == pytest.approx(100.0)
    assert r["other_frames"] == pytest.approx(5000 + 5000 * 20 / 120)
    assert r["snapshot_frames"] == 5000
    assert equal_time.main([str(fast), str(slow)]) == 0
    assert "| 10000 | 100.0 |" in capsys.readouterr().out


def test_bad_logs_are_refused_in_one_line(tmp_path, capsys):
    assert equal_time.main([str(tmp_path / "nothing"), str(tmp_path / "nothing")]) == 2
    assert "no such log" in capsys.readouterr().err
    resumed = _run(tmp_path, "resumed", [(2000, 100.0), (4000, 100.0), (6000, 400.0)])  # 40 s then 15 s
    with pytest.raises(EqualTimeError, match="in one go"):
        training_times(resumed)
    bad = _run(tmp_path, "bad", [(2000, "fast")])
    with pytest.raises(EqualTimeError, match="expected 'frames,frames_per_s'"):
        training_times(bad)
    with pytest.raises(SystemExit):
        equal_time.main([str(bad)])  # runs come in pairs
