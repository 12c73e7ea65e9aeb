"""The tuning runs that were trained before the protocol, with the identical config at the same seed.

    python studies/tuning_reuse.py            # writes studies/data/tuning/reused.csv, checkpoints/tuning/*.pt

docs/table1_protocol.md counts a run already trained with a candidate's config at its seed, and does not
train it again. Each such run's kept validation trials are copied under the protocol's method name
(``<reward>_<candidate>_s<seed>``, vertinav/eval/tuning.py) with the SHA-256 of the policy file that flew
them, and its slim checkpoint is copied to ``checkpoints/tuning/<name>.pt`` (the same bytes: git stores them
once). ``tests/test_tuning_checkpoints.py`` holds every file there to its candidate's config.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vertinav.eval.seed_table import read_trials, write_trials  # noqa: E402
from vertinav.eval.tuning import SEEDS, run_name  # noqa: E402
from vertinav.policy import file_sha256  # noqa: E402

VALIDATION = ROOT / "studies" / "data" / "validation"
# (reward, candidate) -> (kept validation trials file or None, their method group, kept checkpoints "<dir>/<group>");
# the earlier table's baseline seeds had never flown the validation maps: their flights are studies/data/tuning's own
REUSED = {
    ("proposed", "default"): ("utd4.csv", "utd4", "validation/utd4"),
    ("proposed", "utd05"): ("combined.csv", "combined", "validation/combined"),
    ("proposed", "fast"): ("in12p4.csv", "in12p4", "validation/in12p4"),
    ("literal", "utd05"): ("literal.csv", "literal", "validation/literal"),
    ("baseline", "utd05"): (None, None, "table1_seeds/baseline"),
}


def main() -> int:
    out_rows = []
    dst = ROOT / "checkpoints" / "tuning"
    dst.mkdir(parents=True, exist_ok=True)
    for (reward, cand), (trials, group, ckpt_group) in REUSED.items():
        rows = []
        if trials is not None:
            rows = read_trials([VALIDATION / trials])
        for s in SEEDS:
            name = run_name(reward, cand, s)
            ckpt = ROOT / "checkpoints" / f"{ckpt_group}_s{s}.pt"
            shutil.copyfile(ckpt, dst / f"{name}.pt")
            if trials is None:
                continue
            sha = file_sha256(ckpt)
            mine = [r for r in rows if r["method"] == f"{group}_s{s}"]
            if len(mine) != 36:
                raise SystemExit(f"{trials}: {group}_s{s} has {len(mine)} trials, the protocol flies 36")
            out_rows += [{**r, "method": name, "policy_sha256": sha} for r in mine]
    out = ROOT / "studies" / "data" / "tuning"
    out.mkdir(parents=True, exist_ok=True)
    write_trials(out / "reused.csv", out_rows)
    print(f"written: {out / 'reused.csv'} ({len(out_rows)} trials), {len(REUSED) * len(SEEDS)} checkpoints in {dst}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
