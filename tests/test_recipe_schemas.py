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
