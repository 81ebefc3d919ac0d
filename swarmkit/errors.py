"""The exceptions swarmkit raises for bad input and failed runs.

Every message is one paragraph that says what is wrong, where (the file and
the dotted key), and how to fix it. The CLI turns these into a clean
message and a non-zero exit; the Python API lets them propagate.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class SwarmkitError(Exception):
    """Base class of every error swarmkit reports to a user."""


class ScenarioError(SwarmkitError):
    """A scenario file or override is malformed, unknown or out of range."""

    def __init__(self, source: str, key: str | None, message: str):
        self.source = source
        self.key = key
        self.message = message
        where = f"{source}: {key}" if key else source
        super().__init__(f"{where}: {message}")

    @property
    def detail(self) -> str:
        """The message with its key but without the file (for nesting)."""
        return f"{self.key}: {self.message}" if self.key else self.message


class PluginError(SwarmkitError):
    """A plugin could not be loaded or registers something inconsistent."""


class RunFileError(SwarmkitError):
    """A run file is missing, truncated, foreign or from a newer format."""


class OutputError(SwarmkitError):
    """The output folder cannot be used (unwritable, or holds another run)."""


class RunFailed(SwarmkitError):
    """A component raised during a run; the run file keeps what was written."""

    def __init__(self, path, component: str, message: str):
        self.path = path
        self.component = component
        super().__init__(
            f"the run failed in {component}: {message}. The run file {path} "
            f"keeps everything logged up to the failure, with status 'failed'."
        )


class RunInterrupted(SwarmkitError):
    """The run was interrupted (Ctrl-C); the file is closed and readable."""

    def __init__(self, path, step: int):
        self.path = path
        self.step = step
        super().__init__(
            f"interrupted at step {step}; {path} is closed with status "
            f"'interrupted' and everything logged so far is readable."
        )


def closest(name: str, known: Iterable[str]) -> str:
    """Return ' Did you mean X?' for the closest known name, or ''."""
    match = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f" Did you mean '{match[0]}'?" if match else ""
