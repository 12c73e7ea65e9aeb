"""Export a training checkpoint as a slim policy file (config + network) for evaluation and deployment.

    python recipes/export_policy.py runs/d3qn_proposed/checkpoint.pt checkpoints/d3qn_proposed.pt [--note TEXT]
"""

import argparse

from vertinav.training.checkpoint import export_policy

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--note", default="")
    args = ap.parse_args()
    path = export_policy(args.src, args.dst, args.note)
    print(f"wrote {path}")
