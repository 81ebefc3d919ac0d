"""The command group and the error handling every command shares."""

from __future__ import annotations

import functools
import sys

import click

from ..errors import RunInterrupted, SwarmkitError


def clean_errors(fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except RunInterrupted as exc:
            click.echo(f"swarmkit: {exc}", err=True)
            sys.exit(130)
        except SwarmkitError as exc:
            raise click.ClickException(str(exc)) from None

    return wrapper


@click.group()
@click.version_option(package_name="swarmkit")
def main():
    """Distributed embodied evolution of robot swarms."""
