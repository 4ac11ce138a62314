"""The worked example in docs/formulations.md runs as written."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def python_blocks(path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def test_formulations_guide_examples_run():
    blocks = python_blocks(DOCS / "formulations.md")
    assert len(blocks) >= 3
    env = {"BUDGET_S": 25.0}
    for block in blocks:
        exec(compile(block, "docs/formulations.md", "exec"), env)
    result = env["result"]
    assert result.formulation == "weed-weighted-local"
    assert result.trajectory.duration <= 25.0 + 1e-9
    assert result.final.entropy_bits < result.metrics[0].entropy_bits
    import formulations

    assert "weed-weighted-local" in formulations.names()
    # the custom optimiser, written against the Optimiser protocol, flew a mission with
    # its own moves (an OptimisationProblem per replan)
    searched = env["searched"]
    assert searched.formulation == "random-search"
    assert searched.trajectory.duration <= 25.0 + 1e-9
    assert {r.status["optimiser"] for r in searched.replans} == {"random search"}
    assert any(r.status["path"] == "optimised" for r in searched.replans)


def test_readme_python_example_runs():
    (block,) = python_blocks(ROOT / "README.md")
    env: dict = {}
    exec(compile(block.replace("budget_s=120.0", "budget_s=30.0"), "README.md", "exec"), env)
    result = env["result"]
    assert result.formulation == "information-global"
    assert result.trajectory.duration <= 30.0 + 1e-9
