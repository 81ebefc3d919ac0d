"""The documentation site builds with warnings as errors, and its API
reference documents every public class, function and hook.

The build is the README's command, `sphinx-build -W -n docs site` (MyST
for the Markdown pages, autodoc for the API pages).
"""

from __future__ import annotations

import inspect
import shutil
import subprocess
import sys
import zlib
from pathlib import Path

import pytest
from doc_commands import DOCS_BUILD_ARGS, ROOT

import swarmkit
import swarmkit.hookspecs
import swarmkit.testing

# The README's flags (doc_commands checks the README says DOCS_BUILD_ARGS).
FLAGS = DOCS_BUILD_ARGS[:-2]

pytest.importorskip("sphinx", reason="the docs extra is not installed")
pytest.importorskip("myst_parser", reason="the docs extra is not installed")


def build(docs: Path, out: Path, builder: str = "html") -> subprocess.CompletedProcess:
    """`sphinx-build -W -n --keep-going -q -b BUILDER docs out`."""
    return subprocess.run(
        [sys.executable, "-m", "sphinx", *FLAGS, "--keep-going", "-q"]
        + ["-b", builder, str(docs), str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    done = build(ROOT / "docs", out)
    assert done.returncode == 0, done.stderr + done.stdout
    assert "WARNING" not in done.stderr, done.stderr
    return out


def inventory(site: Path) -> dict[str, str]:
    """Object name -> role ("py:class", ...) from the site's objects.inv."""
    raw = (site / "objects.inv").read_bytes()
    header_end = 0
    for _ in range(4):  # four text lines, then the zlib-compressed body
        header_end = raw.index(b"\n", header_end) + 1
    entries = {}
    for line in zlib.decompress(raw[header_end:]).decode().splitlines():
        name, role = line.split(" ", 2)[:2]
        entries[name] = role
    return entries


def public_objects() -> list[tuple[str, str, object]]:
    """(package, name, object) for every name a user or plugin author is
    told to use: the packages' `__all__` and the hooks."""
    found = []
    for module in (swarmkit, swarmkit.testing):
        for name in module.__all__:
            if name != "__version__":
                found.append((module.__name__, name, getattr(module, name)))
    for name, obj in inspect.getmembers(swarmkit.hookspecs, inspect.isfunction):
        if name.startswith("swarmkit_"):
            found.append(("swarmkit.hookspecs", name, obj))
    return found


def is_documented(package: str, name: str, obj: object, names: dict) -> bool:
    """Documented where it is defined (classes and functions), or, for data
    re-exported by a package, in one of the package's modules."""
    if inspect.isclass(obj) or inspect.isfunction(obj):
        return f"{obj.__module__}.{obj.__qualname__}" in names
    return any(
        entry.startswith(package + ".") and entry.endswith("." + name)
        for entry in names
    )


def test_every_public_object_is_in_the_api_reference(site):
    names = inventory(site)
    missing = [
        f"{package}.{name}"
        for package, name, obj in public_objects()
        if not is_documented(package, name, obj, names)
    ]
    assert not missing, f"not in the API reference: {missing}"


def test_every_component_method_is_documented(site):
    names = inventory(site)
    missing = []
    for cls in (getattr(swarmkit, n) for n in swarmkit.__all__):
        if not (inspect.isclass(cls) and issubclass(cls, swarmkit.Component)):
            continue
        for attr, value in vars(cls).items():
            if (
                attr.startswith("_")
                or not callable(value)
                and not isinstance(value, (classmethod, staticmethod, property))
            ):
                continue
            qualified = f"{cls.__module__}.{cls.__qualname__}.{attr}"
            if qualified not in names:
                missing.append(qualified)
    assert not missing, f"component methods not documented: {missing}"


def test_every_page_is_built(site):
    pages = sorted(p.relative_to(ROOT / "docs") for p in (ROOT / "docs").rglob("*.md"))
    missing = [str(p) for p in pages if not (site / p.with_suffix(".html")).exists()]
    assert not missing, missing


def test_a_broken_link_fails_the_build(tmp_path):
    docs = tmp_path / "docs"
    shutil.copytree(ROOT / "docs", docs, ignore=shutil.ignore_patterns("figures"))
    shutil.copytree(ROOT / "docs" / "figures", docs / "figures")
    page = docs / "benchmarks.md"
    page.write_text(
        page.read_text() + "\n[gone](no-such-page.md) and "
        "[no heading](user-guide.md#no-such-heading)\n"
    )
    api = docs / "api" / "errors.md"
    api.write_text(
        api.read_text() + "\n```{eval-rst}\n.. autoclass:: swarmkit.Nope\n```\n"
    )
    done = build(docs, tmp_path / "site", builder="dummy")  # resolves, writes nothing
    assert done.returncode != 0
    assert "no-such-page.md" in done.stderr
    assert "no-such-heading" in done.stderr
    assert "swarmkit.Nope" in done.stderr or "Nope" in done.stderr
