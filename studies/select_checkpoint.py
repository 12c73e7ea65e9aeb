"""Pick the snapshot of a training run to keep, by greedy TD on validation maps (never the test maps).

    python studies/select_checkpoint.py runs/d3qn_proposed [--min-frames 80000] [--export checkpoints/d3qn_proposed.pt]

Scores every ``run_dir/snapshots/frames_*.pt`` with ``studies/selection.py``
(the training map plus procedural maps 80001/80002 by default, 10 trials of
200 s each), prints one line per snapshot, writes ``run_dir/selection.json``
and, with ``--export``, writes the winner as a slim policy file.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from selection import DEFAULT_VALIDATION_MAPS, select_snapshot
from vertinav.policy import export_policy


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir")
    ap.add_argument("--maps", default=",".join(DEFAULT_VALIDATION_MAPS), help="comma-separated validation maps")
    ap.add_argument("--trials", type=int, default=10, help="trials per validation map")
    ap.add_argument("--cap", type=float, default=200.0, help="flight-time cap per trial (s)")
    ap.add_argument("--min-frames", type=int, default=80000, help="skip snapshots before this (exploration phase)")
    ap.add_argument("--seed", type=int, default=4321)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--export", default=None, help="write the selected snapshot here as a slim policy")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    result = select_snapshot(args.run_dir, args.min_frames, maps=tuple(args.maps.split(",")), trials=args.trials,
                             cap_s=args.cap, seed=args.seed)
    for s in result["scores"]:
        per_map = "  ".join(f"{m} {v['td_mean']:6.1f}" for m, v in s["maps"].items())
        mark = "  <- selected" if s["path"] == result["best"] else ""
        print(f"frames {s['frames']:7d}  TD {s['td_mean']:6.1f} m  |progress| {s['net_progress_mean']:5.1f} m  "
              f"bars {s['bars_crossed_mean']:4.1f}  collisions {s['collisions']:2d}   [{per_map}]{mark}")
    result["settings"] = {"maps": args.maps.split(","), "trials": args.trials, "cap_s": args.cap,
                          "min_frames": args.min_frames, "seed": args.seed}
    out = Path(args.run_dir) / "selection.json"
    out.write_text(json.dumps(result, indent=1))
    print(f"wrote {out}")
    if args.export:
        note = f"selected from {args.run_dir} at {result['best_frames']} frames by studies/select_checkpoint.py"
        print(f"wrote {export_policy(result['best'], args.export, note)}")
    return result


if __name__ == "__main__":
    main()
