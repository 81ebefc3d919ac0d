"""`swarmkit new-plugin`: start a third-party plugin package."""

from __future__ import annotations

from pathlib import Path

import click

from .base import clean_errors, main


@main.command("new-plugin")
@click.argument("name")
@click.option(
    "--into",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("."),
    show_default=True,
    help="Folder to create the package in.",
)
@clean_errors
def new_plugin(name, into):
    """Create the plugin package NAME (e.g. my-lab): one sensor, selection,
    task and observer, tests using the conformance kit, a demo scenario."""
    from ..template import new_plugin as create

    folder = create(name, into)
    click.echo(f"created {folder}: a swarmkit plugin package")
    click.echo("next:")
    click.echo(f"  cd {folder}")
    click.echo('  pip install -e ".[test]"')
    click.echo("  python -m pytest")
    click.echo(
        f"  swarmkit run scenarios/{folder.name.removeprefix('swarmkit-')}-demo.toml"
    )
