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


class InterruptState:
    """Whether a stop signal arrived while the context was active."""

    def __init__(self) -> None:
        self.requested = False
        self.immediate = False  # raise on the first signal (e.g. during set-up)
        self.signal: int | None = None  # the first signal received


@contextlib.contextmanager
def deferred_signals():
    """Defer the first stop signal; yield the `InterruptState` to poll."""
    state = InterruptState()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return

    def handler(signum, frame):
        if state.requested or state.immediate:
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


#: the former name (Ctrl-C only, before SIGTERM and SIGHUP joined it)
deferred_sigint = deferred_signals


def absorb_sigint() -> None:
    """Make stop signals no-ops in this process (idle pool workers): their
    parent decides what to stop, and a run in progress installs its own
    handler."""
    for sig in STOP_SIGNALS:
        if signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, lambda signum, frame: None)
