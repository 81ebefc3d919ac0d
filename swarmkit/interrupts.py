"""Ctrl-C, SIGTERM and SIGHUP as requests, not exceptions in the middle of something.

Inside `deferred_signals()`, the first SIGINT, SIGTERM or SIGHUP only sets
`.requested`; the code polls it at safe points (the engine between steps,
where it writes a checkpoint; the experiment loop between runs) and stops
cleanly. A second signal raises KeyboardInterrupt at once. Outside the main
thread nothing changes; a signal that was ignored (SIGINT under nohup,
SIGHUP under nohup) stays ignored.
"""

from __future__ import annotations

import contextlib
import signal
import threading

#: the signals that stop a run cleanly (SIGHUP: the terminal went away)
STOP_SIGNALS = tuple(
    s for s in (signal.SIGINT, getattr(signal, "SIGTERM", None),
                getattr(signal, "SIGHUP", None)) if s is not None
)  # fmt: skip


_STOP = threading.Event()


def request_stop() -> None:
    """Ask the run in progress (in this process) to stop at its next step.

    For threads (a pool worker's control channel, a watcher of the parent
    process): unlike a signal it never counts as a second Ctrl-C.
    """
    _STOP.set()


def clear_stop() -> None:
    """Forget a `request_stop()` (before a worker's next task)."""
    _STOP.clear()


class InterruptState:
    """Whether a stop signal (or `request_stop()`) came while the context was active."""

    def __init__(self) -> None:
        self._requested = False
        self.immediate = False  # raise on the first signal (e.g. during set-up)
        self.signal: int | None = None  # the first signal received

    @property
    def requested(self) -> bool:
        """Whether the code should stop at its next safe point."""
        return self._requested or _STOP.is_set()

    @requested.setter
    def requested(self, value: bool) -> None:
        self._requested = value


@contextlib.contextmanager
def deferred_signals():
    """Defer the first stop signal; yield the `InterruptState` to poll."""
    state = InterruptState()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return

    def handler(signum, frame):
        if state._requested or state.immediate:
            raise KeyboardInterrupt
        state.requested = True
        state.signal = signum

    previous = {}
    for sig in STOP_SIGNALS:
        old = signal.getsignal(sig)
        if old is signal.SIG_IGN:
            continue
        previous[sig] = old
        signal.signal(sig, handler)
    try:
        yield state
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def absorb_sigint() -> None:
    """Make stop signals no-ops in this process (idle pool workers): their
    parent decides what to stop, and a run in progress installs its own
    handler."""
    for sig in STOP_SIGNALS:
        if signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, lambda signum, frame: None)
