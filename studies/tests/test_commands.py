"""The studies run as scripts from the repository root (``python studies/NAME.py``), their
imports of each other included."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=120, cwd=ROOT)


@pytest.mark.parametrize("script,sibling", [("pillar_reward", "scripted"), ("select_checkpoint", "selection"),
                                            ("seed_study", "compare_seeds")])
def test_a_study_that_imports_another_runs_as_a_script(script, sibling):
    out = run(f"studies/{script}.py", "--help")
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(f"usage: {script}.py")


def test_trial_detail_runs_on_the_kept_table(tmp_path):
    out = run("studies/trial_detail.py", "docs/results/trials.csv", "--trials", "2", "--maps", "map_a")
    assert out.returncode == 0, out.stderr
    lines = [line for line in out.stdout.splitlines() if line.startswith("| map_a |")]
    assert sorted(line.split("|")[2].strip() for line in lines) == ["baseline", "proposed", "random"]
    assert all(line.endswith("/2 |") for line in lines)


def test_nothing_in_the_package_imports_the_studies():
    names = ["studies", *(p.stem for p in (ROOT / "studies").glob("*.py"))]
    imports = re.compile(rf"^\s*(from|import)\s+({'|'.join(names)})\b", re.M)
    hits = [str(p.relative_to(ROOT)) for p in (ROOT / "vertinav").rglob("*.py") if imports.search(p.read_text())]
    assert not hits
