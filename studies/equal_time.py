"""Equal training time: where a slower run stood when a faster one finished.

    python studies/equal_time.py runs/wall/utd4_s1 runs/wall/utd8_s1 [more pairs: REF OTHER ...]

Two recipes that cost different time per frame (e.g. update-to-data ratios 0.25 and 0.5)
compare at equal frames from their final checkpoints, and at equal time from the slower
run's snapshot at the time the faster run took for its whole budget. Both runs should train
side by side on one machine (the same seed, ``threads=1`` each), so a second of one is a
second of the other.

A run's time is what its own log says: the recipe logs ``frames_per_s`` every
``logger.log_interval`` frames as frames over the seconds of collection and learning since the
start (``recipes/d3qn.py``; the periodic greedy evaluation and checkpoint writing are not in
them), so ``frames / frames_per_s`` is the training time at each logged frame count. That holds
for a run trained in one go; a resumed run counts from its resume and is refused when its
times stop rising.

For each pair it prints the reference run's training time, the other run's frame count at
that time (interpolated linearly between its log rows) and its last snapshot at or before
it (``run_dir/snapshots/frames_<n>.pt``), the weights to fly at equal time.
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from pathlib import Path


class EqualTimeError(ValueError):
    """A run whose log or snapshots cannot answer the question."""


def training_times(run_dir: str | Path) -> list[tuple[int, float]]:
    """``(frames, seconds of collection and learning)`` at every logged frame count of a run."""
    path = Path(run_dir) / "logs" / "scalars" / "frames_per_s.csv"
    if not path.is_file():
        raise EqualTimeError(f"{path}: no such log (a run of recipes/d3qn.py with the csv logger writes it)")
    rows = []
    with path.open(newline="") as f:
        for line, row in enumerate(csv.reader(f), 1):
            try:
                frames, rate = int(float(row[0])), float(row[1])
            except (IndexError, ValueError):
                raise EqualTimeError(f"{path}:{line}: expected 'frames,frames_per_s', got {row!r}") from None
            if rate <= 0:
                raise EqualTimeError(f"{path}:{line}: frames_per_s must be > 0, got {rate}")
            rows.append((frames, frames / rate))
    if not rows:
        raise EqualTimeError(f"{path}: empty log")
    for (f0, s0), (f1, s1) in zip(rows, rows[1:]):
        if f1 <= f0 or s1 < s0:
            raise EqualTimeError(f"{path}: frames {f0} -> {f1} take {s0:.1f} -> {s1:.1f} s: not one run trained "
                                 f"in one go (a resumed run counts its time from the resume)")
    return rows


def frames_at(times: list[tuple[int, float]], seconds: float) -> float:
    """The frame count at ``seconds`` of training, linear between log rows (from 0 frames at 0 s)."""
    prev_f, prev_s = 0, 0.0
    for frames, s in times:
        if s >= seconds:
            return prev_f + (frames - prev_f) * (seconds - prev_s) / max(s - prev_s, 1e-12)
        prev_f, prev_s = frames, s
    raise EqualTimeError(f"the run's log ends at {prev_f} frames and {prev_s:.1f} s, before {seconds:.1f} s: "
                         f"train it further")


def snapshot_at_or_before(run_dir: str | Path, frames: float) -> tuple[int, Path]:
    """The run's last slim snapshot ``snapshots/frames_<n>.pt`` with ``n <= frames``."""
    found = []
    for path in (Path(run_dir) / "snapshots").glob("frames_*.pt"):
        m = re.fullmatch(r"frames_(\d+)\.pt", path.name)
        if m and int(m.group(1)) <= frames:
            found.append((int(m.group(1)), path))
    if not found:
        raise EqualTimeError(f"{run_dir}: no snapshot at or before {frames:.0f} frames")
    return max(found)


def equal_time(reference: str | Path, other: str | Path) -> dict:
    """Where ``other`` stood at the training time ``reference`` took for all its logged frames."""
    ref = training_times(reference)
    ref_frames, seconds = ref[-1]
    frames = frames_at(training_times(other), seconds)
    snap_frames, snap = snapshot_at_or_before(other, frames)
    return {"reference": str(reference), "reference_frames": ref_frames, "seconds": seconds,
            "other": str(other), "other_frames": frames, "snapshot_frames": snap_frames, "snapshot": str(snap)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", metavar="REF OTHER", help="pairs of run folders: reference, other")
    args = ap.parse_args(argv)
    if len(args.runs) % 2:
        ap.error("give run folders in pairs: REF OTHER [REF OTHER ...]")
    print("| reference | its frames | training time (s) | other | other's frames then | snapshot |")
    print("|---|---|---|---|---|---|")
    try:
        for ref, other in zip(args.runs[::2], args.runs[1::2]):
            r = equal_time(ref, other)
            print(f"| {r['reference']} | {r['reference_frames']} | {r['seconds']:.1f} | {r['other']} | "
                  f"{r['other_frames']:.0f} | {r['snapshot']} |")
    except EqualTimeError as err:
        print(f"equal_time: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
