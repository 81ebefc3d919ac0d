"""`swarmkit view`: the browser viewer, for a run file or an experiment folder,
and the live view `swarmkit run --view` starts."""

from __future__ import annotations

import sys
import webbrowser
from pathlib import Path

import click

from .base import clean_errors, main


def start_server(viewer, port: int, browser: bool):
    """Serve `viewer` on 127.0.0.1 in a daemon thread; print the address."""
    from ..viewer.server import ViewerServer

    try:
        server = ViewerServer(viewer, port=port)
    except OSError as exc:
        raise click.ClickException(
            f"cannot listen on 127.0.0.1:{port} ({exc.strerror or exc}); choose "
            f"another --port, or leave it out for a free one."
        ) from None
    server.start()
    click.echo(f"viewer at {server.url} (Ctrl-C to stop)", err=True)
    sys.stderr.flush()
    if browser:
        webbrowser.open(server.url)
    return server


def wait_for_ctrl_c(message: str = "") -> None:
    """Say `message`, then block until Ctrl-C (or SIGTERM, which the CLI
    turns into one); a Ctrl-C as soon as the message shows is a clean stop."""
    import threading

    try:
        if message:
            click.echo(message, err=True)
        threading.Event().wait()
    except KeyboardInterrupt:
        click.echo("viewer stopped", err=True)


@main.command()
@click.argument("target", type=click.Path(exists=True))
@click.option("--port", type=click.IntRange(0, 65535), default=0,
              help="Port on 127.0.0.1 (default: a free one).")  # fmt: skip
@click.option("--no-browser", is_flag=True, help="Print the address only.")
@click.option(
    "--export", "export", type=click.Path(dir_okay=False),
    help="Write one self-contained FILE.html instead of serving.",
)  # fmt: skip
@click.option(
    "--max-size", type=click.FloatRange(min=0.1), default=10.0, show_default=True,
    help="Size cap of --export in MB: frames are decimated to fit.",
)  # fmt: skip
@clean_errors
def view(target, port, no_browser, export, max_size):
    """Watch TARGET (a run file or an experiment folder) in the browser.

    Play, pause, scrub, colour robots, click one to see its genome, fitness,
    ancestry and network. Served from 127.0.0.1 only; works offline.
    """
    from ..viewer.server import Viewer

    target = Path(target)
    if export:
        if target.is_dir():
            raise click.ClickException(
                f"{target}: --export writes one run; name a run file of the folder."
            )
        from ..viewer.export import write_export

        out = write_export(target, export, max_size)
        click.echo(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
        return
    viewer = Viewer(target)
    viewer.view(viewer.runs()["runs"][0]["key"])  # a clear error before serving
    try:  # a Ctrl-C as soon as the address shows is a clean stop too
        start_server(viewer, port, not no_browser)
    except KeyboardInterrupt:
        click.echo("viewer stopped", err=True)
        return
    wait_for_ctrl_c()
