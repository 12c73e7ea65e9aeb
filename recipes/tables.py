"""Tables from flown trials: ``python recipes/tables.py mode=MODE inputs=[TRIALS.csv,...] out=DIR [KEY=VALUE ...]``.

``--help`` lists every key with its type and rule (schema: ``vertinav/eval/config.py``, ``TablesConfig``).

``mode=validation``: the validation table that chooses among candidates (``vertinav/eval/validation_table.py``)::

    python recipes/tables.py mode=validation inputs=[studies/data/validation/in24x32.csv,studies/data/validation/combined.csv,studies/data/validation/literal.csv] \\
        candidates=[default:in24x32,literal,combined] seeds=[0,1,2] out=docs/results name=validation

reads ``trials.csv`` files flown by the validation protocol (``recipes/evaluate.py --config-name validation``
or a sweep with ``evaluation.role=validation``), takes the methods named ``<group>_s<seed>`` of each
candidate (``LABEL:GROUP``, or ``GROUP`` for both), and writes ``NAME.json`` and ``NAME.md``: every seed's
TD, net progress, flight time and collisions per map, each candidate's score and the choice by the rule of
docs/table1_protocol.md. A test map in the files is refused.

``mode=tuning`` (``vertinav/eval/tuning.py``): the runs named ``<reward>_<candidate>_s<seed>``, every reward under
every candidate at seeds 0-2, one validation table per reward; writes ``tuning.json`` (the ``"tuning"`` and
``"winner"`` blocks of docs/table1_protocol.md and each reward's table) and ``tuning.md``. Missing runs are
named; ``partial=true`` writes the candidates that have every seed so far, and no winner::

    python recipes/tables.py mode=tuning inputs=[$(ls studies/data/tuning/*.csv | paste -sd,)] out=docs/results

``mode=seeds``: Table I over seeds (``vertinav/eval/seed_table.py``): the methods named ``<group>_s<seed>`` of
``proposed`` and ``baseline`` (and of any ``rows``) and the ``random`` method; writes ``NAME.json`` (per map:
every seed mean of TD, T and net progress, their means, the proposed / baseline ratios with seed-bootstrap
intervals, the paper's figures), ``NAME.md``, ``NAME.png`` (TD per seed) and ``NAME_trials.csv`` (the trial rows
the table was made from, so that it can be rebuilt and re-flown: ``vertinav.eval.reflight``)::

    python recipes/tables.py mode=seeds inputs=[runs/table1_seeds/trials.csv,runs/eval/RANDOM/trials.csv] \\
        proposed=d3qn baseline=baseline rows=[literal:literal] out=docs/results name=table1_seeds

``mode=final``: the tuned Table I (docs/table1_protocol.md, "The table";
``vertinav.eval.seed_table.final_table``): ``mode=seeds`` on every map but the fresh test maps, with the
fresh maps' table beside it and the ``tuning_block`` file's ``"tuning"`` and ``"winner"`` blocks.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

from vertinav.eval.config import check_command_line, expand_inputs, run_task, validate

NAMES = {"validation": "validation", "tuning": "tuning", "seeds": "table1_seeds", "final": "table1"}


def pairs(items, what: str, reserved=()) -> dict[str, str]:
    """``["default:in24x32", "literal"]`` -> ``{"default": "in24x32", "literal": "literal"}``."""
    out: dict[str, str] = {}
    for item in (str(x).strip() for x in items or []):
        label, sep, group = item.partition(":")
        label, group = label.strip(), (group.strip() or (label.strip() if not sep else ""))
        if not label or not group or label in out or label in reserved:
            rule = f", a row other than {' and '.join(reserved)}" if reserved else ""
            raise ValueError(f"{what} {item!r}: LABEL:GROUP or GROUP{rule}; empty or given twice")
        out[label] = group
    return out


def validation(cfg: dict, name: str) -> str:
    from vertinav.eval.report import write_json_md
    from vertinav.eval.seed_table import read_trials
    from vertinav.eval.validation_table import render_validation_table, validation_table

    candidates = pairs(cfg["candidates"], "candidates")
    if not candidates:
        raise ValueError("candidates: no candidate given (mode=validation needs candidates=[LABEL:GROUP,...])")
    table = validation_table(read_trials(cfg["inputs"]), candidates, tie=cfg["tie"], seeds=cfg["seeds"])
    table["trials_files"] = [str(p) for p in cfg["inputs"]]
    text = render_validation_table(table)
    write_json_md(Path(cfg["out"]), name, table, text)
    return text


def seeds(cfg: dict, name: str) -> str:
    from vertinav.eval.seed_table import (final_table, plot_seed_spread, read_trials, render_seed_table, seed_table,
                                          table_rows, write_trials)
    from vertinav.eval.splits import FRESH_TEST_MAPS

    groups = {"baseline": cfg["baseline"], "proposed": cfg["proposed"]}
    groups.update(pairs(cfg["rows"], "rows", reserved=("baseline", "proposed")))
    rows = read_trials(cfg["inputs"])
    if cfg["maps"]:
        keep = set(cfg["maps"])
        missing = sorted(keep - {r["map"] for r in rows})
        if missing:
            raise ValueError(f"maps {', '.join(missing)}: no trials on "
                             f"{'this map' if len(missing) == 1 else 'these maps'} in the files (their maps: "
                             f"{', '.join(sorted({r['map'] for r in rows}))})")
        rows = [r for r in rows if r["map"] in keep]
    kw = {"samples": cfg["bootstrap_samples"], "boot_seed": cfg["bootstrap_seed"],
          "protocol": {"trials_files": [str(p) for p in cfg["inputs"]]}}
    if cfg["mode"] == "final":
        if not cfg["tuning_block"]:
            raise ValueError("mode=final needs tuning_block=FILE.json (the 'tuning' and 'winner' blocks)")
        data = json.loads(Path(cfg["tuning_block"]).read_text())
        block = {k: data[k] for k in ("tuning", "winner") if k in data}
        table = final_table(rows, groups, block, FRESH_TEST_MAPS, **kw)
    else:
        table = seed_table(rows, groups, **kw)
    if len(table) == 1:
        raise ValueError("no trials of the named groups or of the random policy in the files")
    out = Path(cfg["out"])
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(table, indent=1))
    (out / f"{name}.md").write_text(render_seed_table(table))
    plot_seed_spread(table, out / f"{name}.png")
    write_trials(out / f"{name}_trials.csv", table_rows(rows, groups))
    return render_seed_table(table)


def run(cfg: dict) -> int:
    name = cfg["name"] or NAMES[cfg["mode"]]
    if cfg["mode"] != "validation" and (cfg["candidates"] or cfg["seeds"]):
        raise ValueError("candidates and seeds are keys of mode=validation (mode=tuning takes the protocol's: "
                         "vertinav/eval/tuning.py)")
    try:
        if cfg["mode"] == "validation":
            text = validation(cfg, name)
        elif cfg["mode"] == "tuning":
            from vertinav.eval.report import write_tuning

            text = write_tuning(cfg["inputs"], Path(cfg["out"]), name, cfg["partial"])
        else:
            text = seeds(cfg, name)
    except ValueError as err:
        raise SystemExit(f"tables: {err}") from None
    print(text)
    extra = ", .png, _trials.csv" if cfg["mode"] in ("seeds", "final") else ""
    print(f"written: {Path(cfg['out']) / name}.json, .md{extra}")
    return 0


CONFIG_DIR = Path(__file__).resolve().parent / "config"  # absolute: the recipe also runs loaded as a file


@hydra.main(config_path=str(CONFIG_DIR), config_name="tables", version_base="1.3")
def hydra_main(cfg: DictConfig) -> None:
    # the library's errors and the file system's as one line (vertinav.cli.one_line_errors)
    run_task("tables", lambda plain: run({**plain, "inputs": expand_inputs(plain["inputs"])}), cfg, validate)


def main(argv=None) -> None:
    """``argv``: the overrides (default: ``sys.argv[1:]``); a bad key or value ends in one line."""
    if argv is not None:
        sys.argv = [sys.argv[0], *argv]
    check_command_line("tables", sys.argv[1:])  # unknown key ("did you mean"), wrong type: before Hydra
    hydra_main()


if __name__ == "__main__":
    main()
