"""Shared fixtures. Installed third-party plugins are kept out of every test
(SWARMKIT_DISABLE_PLUGIN_AUTOLOAD) except those that opt in explicitly."""

from __future__ import annotations

import os

import pytest

os.environ["SWARMKIT_DISABLE_PLUGIN_AUTOLOAD"] = "1"
os.environ.pop("SWARMKIT_BLOCK_PLUGINS", None)


@pytest.fixture
def registry():
    """A fresh registry of swarmkit's built-ins."""
    from swarmkit import testing

    return testing.registry()


@pytest.fixture
def small():
    """A tiny valid scenario dict."""
    from swarmkit import testing

    return testing.small_scenario()


def default_signals() -> None:
    """`preexec_fn` for CLI subprocesses: Ctrl-C, SIGTERM and SIGHUP as a
    terminal would deliver them. A shell running the tests in the background
    (or under nohup) ignores SIGINT (or SIGHUP), and children inherit that;
    swarmkit rightly keeps an ignored signal ignored."""
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)
