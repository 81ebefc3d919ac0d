"""Docs follow the code: the generated reference is current, the README's
commands are the ones CI runs, and the user guide's Python example runs."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from swarmkit import testing
from swarmkit.reference import scenario_reference

ROOT = Path(__file__).resolve().parent.parent
TEST_COMMAND = (
    'pip install -e ".[test]" -e examples/swarmkit-example-plugin && python -m pytest'
)


def test_scenario_reference_is_generated_from_the_code():
    committed = (ROOT / "docs" / "scenario-reference.md").read_text()
    assert committed == scenario_reference(testing.registry()), (
        "docs/scenario-reference.md is stale: regenerate it with "
        "SWARMKIT_DISABLE_PLUGIN_AUTOLOAD=1 swarmkit plugins --markdown"
    )


def test_readme_commands_are_the_ones_ci_runs():
    readme = (ROOT / "README.md").read_text()
    assert "pip install -e . && swarmkit run scenarios/quickstart.toml" in readme
    assert TEST_COMMAND in readme
    assert TEST_COMMAND in (ROOT / ".ci" / "run").read_text()


def test_docs_link_to_existing_files():
    for doc in [ROOT / "README.md", *(ROOT / "docs").glob("*.md")]:
        for target in re.findall(r"\]\(([^)#:]+)\)", doc.read_text()):
            assert (doc.parent / target).exists(), f"{doc.name}: broken link {target}"


def test_user_guide_python_example_runs(tmp_path, monkeypatch):
    # ```python blocks are executed; ```py ones need data the test does not make
    guide = (ROOT / "docs" / "user-guide.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", guide, re.S)
    assert blocks
    shutil.copytree(ROOT / "scenarios", tmp_path / "scenarios")
    monkeypatch.chdir(tmp_path)
    for block in blocks:
        exec(compile(block, "user-guide.md", "exec"), {})
    assert (tmp_path / "runs" / "api-demo" / "quickstart-seed2.h5").exists()
