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
    """A component raised during a run; the run file keeps what was written.

    `path` is the file holding the failed run (`NAME.h5.part`), `where` the
    scenario file and table of the component that raised.
    """

    def __init__(self, path, component: str, message: str, where: str = ""):
        self.path = path
        self.component = component
        prefix = f"{where}: " if where else ""
        super().__init__(
            f"{prefix}the run failed in {component}: {message.rstrip('.')}. The "
            f"run file {path} keeps everything logged up to the failure, with status "
            f"'failed'."
        )


class RunStopped(RunFailed):
    """The run stopped for lack of a resource (disk, quota, memory); it resumes.

    `checkpoint_step` is the step the last checkpoint holds (None: none yet).
    """

    def __init__(self, path, cause: str, step: int, checkpoint, detail: str = ""):
        self.path = path
        self.component = "resources"
        self.cause = cause
        self.step = step
        self.checkpoint_step = None if checkpoint is None else checkpoint[1]
        if checkpoint is None:
            resume = (
                "There is no checkpoint yet, so running the same command again "
                "starts from step 0."
            )
        else:
            resume = (
                f"The last checkpoint, {checkpoint[0]} (step {checkpoint[1]}), is "
                f"whole and readable: once that is fixed, run the same command "
                f"again to resume from step {checkpoint[1]}."
            )
        SwarmkitError.__init__(
            self,
            f"the run stopped at step {step}: {cause}"
            + (f" ({detail})" if detail else "")
            + f". {path} keeps what was written before. {resume}",
        )


class RunInterrupted(SwarmkitError):
    """The run was interrupted (Ctrl-C, SIGTERM, SIGHUP); its files are readable."""

    def __init__(self, path, step: int, checkpoint: bool = False):
        self.path = path
        self.step = step
        resume = (
            f" A checkpoint at step {step} was written: run the same command "
            f"again to resume from there."
            if checkpoint
            else ""
        )
        super().__init__(
            f"interrupted at step {step}; {path} is closed with status "
            f"'interrupted' and everything logged so far is readable.{resume}"
        )


def closest(name: str, known: Iterable[str]) -> str:
    """Return ' Did you mean X?' for the closest known name, or ''."""
    match = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f" Did you mean '{match[0]}'?" if match else ""


class ExperimentFailed(SwarmkitError):
    """Some runs of an experiment failed; the others completed.

    `experiment` is the loaded experiment (complete runs), `errors` a tuple
    of (run file, error) pairs.
    """

    def __init__(self, experiment, errors, total: int):
        self.experiment = experiment
        self.errors = tuple(errors)
        lines = "; ".join(f"{file}: {error}" for file, error in self.errors[:3])
        more = f" (and {len(self.errors) - 3} more)" if len(self.errors) > 3 else ""
        super().__init__(
            f"{len(self.errors)} of {total} runs of {experiment.folder} failed; "
            f"the others completed: {lines}{more}."
        )
