"""`swarmkit new-plugin`: the package it writes installs, lints clean, is
found by swarmkit, and its own tests pass; bad names and existing folders
are refused without writing anything."""

from __future__ import annotations

import keyword
import os
import re
import shlex
import subprocess
import sys
import venv

import pytest
from click.testing import CliRunner
from hypothesis import given
from hypothesis import strategies as st

from swarmkit.cli import main
from swarmkit.errors import SwarmkitError
from swarmkit.template import NAME, names, new_plugin


def sh(args, cwd) -> subprocess.CompletedProcess:
    """Run `args` as a user would: with every installed plugin loading (the
    suite's conftest turns third-party autoloading off for itself)."""
    env = {
        k: v for k, v in os.environ.items() if k != "SWARMKIT_DISABLE_PLUGIN_AUTOLOAD"
    }
    done = subprocess.run(args, cwd=cwd, capture_output=True, text=True, env=env)
    assert done.returncode == 0, f"{args}:\n{done.stdout}\n{done.stderr}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The package for `my-lab`, pip-installed into a fresh virtual
    environment that sees this one's packages (swarmkit, pytest, ...) but
    not the new package: nothing leaks into the other tests."""
    root = tmp_path_factory.mktemp("new-plugin")
    result = CliRunner().invoke(main, ["new-plugin", "my-lab", "--into", str(root)])
    assert result.exit_code == 0, result.output
    package = root / "swarmkit-my-lab"
    assert str(package) in result.output
    env = root / "venv"
    venv.create(env, system_site_packages=True, with_pip=False)
    python = env / "bin" / "python"
    # no build isolation: the build uses this environment's setuptools, so
    # the test needs no network
    sh(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "-q"]
        + ["--no-deps", "--no-build-isolation", "-e", str(package)],
        root,
    )
    return package, python


def test_the_package_has_a_component_of_each_common_kind_tests_and_a_scenario(
    installed,
):
    package, _ = installed
    modules = {p.name for p in (package / "swarmkit_my_lab").glob("*.py")}
    assert modules == {
        "__init__.py",
        "sensors.py",
        "selection.py",
        "tasks.py",
        "observers.py",
    }
    assert (package / "tests" / "test_components.py").exists()
    assert (package / "scenarios" / "my-lab-demo.toml").exists()
    assert "{{" not in "".join(
        p.read_text() for p in package.rglob("*.*") if p.is_file()
    )


def test_the_package_passes_its_linters(installed):
    package, _ = installed
    sh([sys.executable, "-m", "ruff", "check", "."], package)
    sh([sys.executable, "-m", "ruff", "format", "--check", "."], package)


def test_swarmkit_finds_the_installed_components(installed):
    package, python = installed
    listed = sh([str(python), "-m", "swarmkit.cli", "plugins"], package).stdout
    for name in ("neighbours", "truncation", "coverage", "birth-counter"):
        assert re.search(
            rf"\b{name}\s+\[plugin my-lab, swarmkit-my-lab 0\.1\.0\]", listed
        )


def test_an_existing_folder_is_refused_and_left_alone(tmp_path):
    new_plugin("my-lab", tmp_path)
    readme = tmp_path / "swarmkit-my-lab" / "README.md"
    readme.write_text("mine")
    result = CliRunner().invoke(main, ["new-plugin", "my-lab", "--into", str(tmp_path)])
    assert result.exit_code == 1
    assert "exists" in result.output and "Traceback" not in result.output
    assert readme.read_text() == "mine"


@pytest.mark.parametrize("bad", ["My Lab", "1lab", "lab_", "lab--x", "lab-", ""])
def test_a_bad_name_is_refused_before_anything_is_written(tmp_path, bad):
    result = CliRunner().invoke(main, ["new-plugin", bad, "--into", str(tmp_path)])
    assert result.exit_code != 0
    assert "not a plugin name" in result.output
    assert list(tmp_path.iterdir()) == []


@given(st.from_regex(NAME, fullmatch=True))
def test_every_accepted_name_gives_an_importable_package_name(plugin):
    values = names(plugin)
    assert values["package"].isidentifier()
    assert not keyword.iskeyword(values["package"])
    assert values["dist"].startswith("swarmkit-")
    assert values["package"] == values["dist"].replace("-", "_")
    assert f"swarmkit-{values['plugin']}" == values["dist"]


def test_a_name_with_the_prefix_is_not_doubled():
    assert names("swarmkit-my-lab")["dist"] == "swarmkit-my-lab"
    with pytest.raises(SwarmkitError):
        names("swarmkit_lab")


def test_the_commands_of_the_packages_readme_work(installed):
    """The README's install-and-try block works as a user types it, the
    package's own tests included (pip's install is the fixture's; the run
    is shortened)."""
    package, python = installed
    readme = (package / "README.md").read_text()
    block = re.search(r"## Install, try, test\n\n```bash\n(.*?)```", readme, re.S)
    lines = [ln.split("#")[0].strip() for ln in block.group(1).splitlines()]
    assert lines[0] == 'pip install -e ".[test]"'
    ran = []
    for line in filter(None, lines[1:]):
        words = shlex.split(line)
        if words[0] == "swarmkit":
            args = [str(python), "-m", "swarmkit.cli", *words[1:]]
            if words[1] == "run":
                args += ["--steps", "400"]
        else:
            assert words[:3] == ["python", "-m", "pytest"], line
            args = [str(python), *words[1:], "-q", "-p", "no:cacheprovider"]
        ran.append((words[1], sh(args, package).stdout))
    outputs = dict(ran)
    assert "neighbours" in outputs["plugins"]
    assert "valid" in outputs["validate"]
    assert "7 passed" in outputs["-m"]  # the package's own tests
    assert "status          complete" in outputs["run"]
    assert (package / "runs" / "my-lab-demo" / "my-lab-demo-seed1.h5").exists()
