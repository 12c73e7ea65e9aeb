"""Export a training checkpoint as a slim policy file (config + network), or describe one.

    python recipes/export_policy.py src=runs/d3qn_proposed/checkpoint.pt dst=my_policy.pt [note=TEXT]
    python recipes/export_policy.py mode=describe src=checkpoints/d3qn_proposed.pt
    python recipes/export_policy.py mode=rehash src=OLD.pt dst=NEW.pt   # a file from before policy files carried a hash

``--help`` lists every key with its type and rule (schema: ``vertinav/eval/config.py``, ``ExportPolicyConfig``).
The policy file (vertinav.policy) is what evaluation and deployment read.
"""

from __future__ import annotations

import sys
from pathlib import Path

import hydra

from vertinav.eval.config import ConfigError, check_command_line, run_task, validate


def run(cfg: dict) -> int:
    from vertinav.policy import describe_policy, export_policy, rehash_policy

    if cfg["mode"] != "describe" and cfg["dst"] is None:
        raise ConfigError(f"mode={cfg['mode']} needs dst=FILE, the policy file written (or mode=describe)")
    if cfg["mode"] == "describe":
        print(describe_policy(cfg["src"]))
    elif cfg["mode"] == "rehash":
        print(f"wrote {rehash_policy(cfg['src'], cfg['dst'])}")
    else:
        print(f"wrote {export_policy(cfg['src'], cfg['dst'], cfg['note'])}")
    return 0


CONFIG_DIR = Path(__file__).resolve().parent / "config"  # absolute: the recipe also runs loaded as a file


@hydra.main(config_path=str(CONFIG_DIR), config_name="export_policy", version_base="1.3")
def hydra_main(cfg) -> None:
    """Bad files, the file system (read-only, full disk, a name too long) and Ctrl-C end in one line and a
    non-zero exit status (:func:`vertinav.cli.one_line_errors`), never a traceback."""
    run_task("export_policy", run, cfg, validate)


def main(argv=None) -> None:
    """``argv``: the overrides (default: ``sys.argv[1:]``); a bad key or value ends in one line."""
    if argv is not None:
        sys.argv = [sys.argv[0], *argv]
    check_command_line("export_policy", sys.argv[1:])  # unknown key ("did you mean"), wrong type: before Hydra
    hydra_main()


if __name__ == "__main__":
    main()
