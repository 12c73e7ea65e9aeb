"""The recipes' typed schemas (vertinav/eval/config.py): --help lists every key with its type and rule, a
mistyped key gets "did you mean", a value of the wrong type names the key, as recipes/d3qn.py does."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from vertinav.eval.config import SCHEMAS, ConfigError, check_overrides, help_text, schema_keys, type_name

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("name", sorted(SCHEMAS))
def test_help_lists_every_key_with_its_type_and_rule(name):
    cls = SCHEMAS[name][0]
    text = help_text(name, hydra=False)
    for key, (tp, meta) in schema_keys(cls).items():
        line = next(ln for ln in text.splitlines() if ln.split() and ln.split()[0] == key)
        assert meta["doc"] in line and type_name(tp) in line
        if meta.get("rule"):
            assert meta["rule"] in line


@pytest.mark.parametrize("name, override, match", [
    ("tables", "inpts=[a.csv]", r"inpts is not a setting of this recipe \(did you mean inputs\?\)"),
    ("tables", "tie=abc", "tie must be a number, >= 0"),
    ("tables", "+extra=1", "adds a key nothing reads"),
    ("plots", "group=[g]", r"did you mean groups\?"),
    ("make_pictures", "ot=x", r"did you mean out\?"),
    ("evaluate", "trails=3", r"did you mean trials\?"),
    ("evaluate", "quick=maybe", "quick must be true or false"),
    ("evaluate", "jobs=two", "jobs must be an integer, in \\[1, 256\\]"),
    ("evaluate", "+seed_table={name: t}", r"seed_table is a setting already: give seed_table=VALUE, without \+"),
    ("replay", "max_fault=3", r"max_fault is not a setting of this recipe \(did you mean max_faults\?\)"),
    ("replay", "max_faults=abc", "max_faults must be an integer"),
    ("replay", "plot=maybe", "plot must be true or false"),
])
def test_a_wrong_key_or_type_is_refused_before_hydra(name, override, match):
    with pytest.raises(ConfigError, match=match):
        check_overrides(SCHEMAS[name][0], [override], name)
    check_overrides(SCHEMAS[name][0], ["hydra.run.dir=."], name)  # Hydra's own keys pass


def test_the_commands_print_the_typed_help_and_refuse_a_mistyped_key():
    out = subprocess.run([sys.executable, "recipes/tables.py", "--help"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0 and "bootstrap_samples" in out.stdout and "(an integer, >= 1)" in out.stdout
    bad = subprocess.run([sys.executable, "recipes/plots.py", "mode=curve", "inputs=[x]"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
        "error: mode must be 'curves' or 'runs', got 'curve'"]


@pytest.mark.parametrize("recipe, keys", [("evaluate", ["quick", "trials", "maps", "generalisation", "out_dir"]),
                                          ("replay", ["recording", "checkpoint", "frame_timeout", "every_frame"]),
                                          ("sweep", ["seeds", "grid", "resources.threads", "compare.metric"])])
def test_the_evaluation_and_replay_help_lists_the_keys_and_no_figures(recipe, keys):
    """``--help`` of evaluate.py, replay.py and sweep.py: every key with its type and rule, and no date or git
    revision."""
    import re

    out = subprocess.run([sys.executable, f"recipes/{recipe}.py", "--help"], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    cls = SCHEMAS[recipe][0]
    for key, (tp, meta) in schema_keys(cls).items():
        line = next(ln for ln in out.stdout.splitlines() if ln.split() and ln.split()[0] == key)
        assert type_name(tp) in line and (meta["rule"] or "") in line
    assert set(keys) <= set(schema_keys(cls))
    assert not re.search(r"\b(19|20)\d\d-\d\d-\d\d\b", out.stdout)  # a date
    assert not re.search(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}\b", out.stdout)  # a git revision


def test_evaluate_and_replay_refuse_a_mistyped_key_and_an_old_flag_in_one_line():
    bad = subprocess.run([sys.executable, "recipes/replay.py", "recording=x.mcap", "checkpoint=p.pt", "watchdog=5"],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
        "error: 'watchdog=5': watchdog is not a setting of this recipe (did you mean watchdog_hz?); "
        "`python recipes/replay.py --help` lists every key"]
    old = subprocess.run([sys.executable, "recipes/replay.py", "x.mcap", "--checkpoint", "p.pt"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert old.returncode == 2 and old.stderr.strip().splitlines() == [
        "error: --checkpoint is not an option of replay.py: its settings are KEY=VALUE "
        "(`python recipes/replay.py --help` lists every key)"]
    ev = subprocess.run([sys.executable, "recipes/evaluate.py", "--quick", "--maps", "map_a"], cwd=ROOT,
                        capture_output=True, text=True, timeout=300)
    assert ev.returncode == 1 and len(ev.stderr.strip().splitlines()) == 1
    assert ev.stderr.startswith("--quick is not an option of evaluate.py: settings are keys, e.g. quick=true")
    typed = subprocess.run([sys.executable, "recipes/evaluate.py", "trials=many"], cwd=ROOT, capture_output=True,
                           text=True, timeout=300)
    assert typed.returncode == 1 and typed.stderr.strip().splitlines() == [
        "evaluation config: 'trials=many': trials must be an integer, in [1, 100000]"]
