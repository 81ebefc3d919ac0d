"""`swarmkit new-plugin NAME`: a new third-party plugin package, ready to
install, test and publish.

The package has one component of four common kinds (a sensor, a parent
selection, a task and an observer), each a short working example of its
part of the contract; tests that put every component through the
conformance kit and run a scenario that uses them all; and a README that
says how to install, test and publish it.
"""

from __future__ import annotations

import re
from importlib.resources import files
from pathlib import Path

from ..errors import SwarmkitError

NAME = re.compile(r"[a-z][a-z0-9]*(-[a-z0-9]+)*")
# template file (.tmpl: not Python to the linters) -> where it goes
LAYOUT = {
    "pyproject.toml.tmpl": "pyproject.toml",
    "README.md.tmpl": "README.md",
    "gitignore.tmpl": ".gitignore",
    "package/__init__.py.tmpl": "{package}/__init__.py",
    "package/sensors.py.tmpl": "{package}/sensors.py",
    "package/selection.py.tmpl": "{package}/selection.py",
    "package/tasks.py.tmpl": "{package}/tasks.py",
    "package/observers.py.tmpl": "{package}/observers.py",
    "tests/test_components.py.tmpl": "tests/test_components.py",
    "scenarios/demo.toml.tmpl": "scenarios/{plugin}-demo.toml",
}


def names(plugin: str) -> dict[str, str]:
    """The names the package uses: the plugin (entry point and first part of
    qualified component names), its distribution and its import package."""
    if not NAME.fullmatch(plugin):
        raise SwarmkitError(
            f"new-plugin: {plugin!r} is not a plugin name: use lower-case "
            "letters, digits and single hyphens, starting with a letter "
            "(e.g. 'my-lab')."
        )
    dist = plugin if plugin.startswith("swarmkit-") else f"swarmkit-{plugin}"
    short = plugin.removeprefix("swarmkit-")
    from .. import __version__

    return {
        "plugin": short,
        "dist": dist,
        "package": dist.replace("-", "_"),
        "swarmkit_version": __version__.split("+")[0],
    }


def render(text: str, values: dict[str, str]) -> str:
    """Replace every `{{key}}` of `text`; a key the template does not know
    is a bug in the template, so it fails loudly."""

    def value(match: re.Match) -> str:
        return values[match.group(1)]

    return re.sub(r"\{\{(\w+)\}\}", value, text)


def new_plugin(plugin: str, parent: Path | str = ".") -> Path:
    """Write the package for `plugin` into `parent/<distribution name>`;
    return that folder. Refuses to write into a folder that exists."""
    values = names(plugin)
    target = Path(parent) / values["dist"]
    if target.exists():
        raise SwarmkitError(
            f"new-plugin: {target} exists; choose another name or folder "
            "(nothing was written)."
        )
    source = files(__name__) / "files"
    rendered = {
        dest.format(**values): render((source / src).read_text(), values)
        for src, dest in LAYOUT.items()
    }
    for rel, text in rendered.items():
        path = target / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return target
