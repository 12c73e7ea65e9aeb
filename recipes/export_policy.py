"""Export a training checkpoint as a slim policy file (config + network), or describe one.

    python recipes/export_policy.py runs/d3qn_proposed/checkpoint.pt my_policy.pt [--note TEXT]
    python recipes/export_policy.py checkpoints/d3qn_proposed.pt --describe
    python recipes/export_policy.py OLD.pt NEW.pt --rehash   # a file from before policy files carried a hash

The policy file (vertinav.policy) is what evaluation and deployment read.
"""

import argparse

from vertinav.cli import one_line_errors
from vertinav.policy import CheckpointError, describe_policy, export_policy, rehash_policy


def main(argv=None) -> int:
    """Bad files, the file system (read-only, full disk, a name too long) and Ctrl-C end in one line."""
    with one_line_errors("export_policy"):
        return run(argv)


def run(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src")
    ap.add_argument("dst", nargs="?")
    ap.add_argument("--note", default="")
    ap.add_argument("--describe", action="store_true", help="print what the file holds, write nothing")
    ap.add_argument("--rehash", action="store_true",
                    help="copy a file written before policy files carried a content hash, every key kept, with one "
                         "(only for a file you trust: its damage since then cannot be told)")
    args = ap.parse_args(argv)
    if not args.describe and args.dst is None:
        ap.error("give a destination file, or --describe")
    try:
        if args.describe:
            print(describe_policy(args.src))
        elif args.rehash:
            print(f"wrote {rehash_policy(args.src, args.dst)}")
        else:
            print(f"wrote {export_policy(args.src, args.dst, args.note)}")
    except CheckpointError as err:
        raise SystemExit(str(err)) from None
    return 0


if __name__ == "__main__":
    main()  # errors end the process with their own status
