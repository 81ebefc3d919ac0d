"""Ctrl-C as a request, not an exception in the middle of something.

Inside `deferred_sigint()`, the first SIGINT only sets `.requested`; the
code polls it at safe points (the engine between steps, the experiment
loop between runs) and stops cleanly. A second SIGINT raises
KeyboardInterrupt at once. Outside the main thread, or where SIGINT is
ignored (e.g. under nohup), nothing changes.
"""

from __future__ import annotations

import contextlib
import signal
import threading


class InterruptState:
    """Whether Ctrl-C was pressed while the context was active."""

    def __init__(self) -> None:
        self.requested = False
        self.immediate = False  # raise on the first Ctrl-C (e.g. during set-up)


@contextlib.contextmanager
def deferred_sigint():
    """Defer the first Ctrl-C; yield the `InterruptState` to poll."""
    state = InterruptState()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return
    previous = signal.getsignal(signal.SIGINT)
    if previous is signal.SIG_IGN:
        yield state
        return

    def handler(signum, frame):
        if state.requested or state.immediate:
            raise KeyboardInterrupt
        state.requested = True

    signal.signal(signal.SIGINT, handler)
    try:
        yield state
    finally:
        signal.signal(signal.SIGINT, previous)


def absorb_sigint() -> None:
    """Make SIGINT a no-op in this process (idle pool workers): their parent
    decides what to stop, and a run in progress installs its own handler."""
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, lambda signum, frame: None)
