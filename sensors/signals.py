"""SIGTERM and SIGHUP handled as Ctrl-C: how systemd, docker, CI and a closed terminal stop a command.

Inside `stop_signals()` either signal raises `Stopped` (a KeyboardInterrupt) in the main thread, so
every path that closes a recording, halts the platform or removes a temporary file on Ctrl-C does the
same for them. A second SIGTERM or SIGHUP while the first is being handled is ignored, so the clean-up
finishes (a supervisor that will not wait sends SIGKILL). Exit statuses follow the shell's 128 + N:
130 for Ctrl-C (SIGINT), 143 for SIGTERM, 129 for SIGHUP.
"""
from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator, Union

HANDLED = (signal.SIGTERM, signal.SIGHUP)
# What stopped a run, as its record says it (a capture run's halt reason).
RUN_STOPPED_BY = {signal.SIGINT: "interrupted by the operator (Ctrl-C)",
                  signal.SIGTERM: "stopped by SIGTERM (the system or a supervisor ended the run)",
                  signal.SIGHUP: "stopped by SIGHUP (its terminal closed)"}


class Stopped(KeyboardInterrupt):
    """The process was asked to stop by a signal other than Ctrl-C. signum: the signal's number."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal_name(signum))
        self.signum = signum


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def stop_signal(exc: BaseException) -> int:
    """The signal a KeyboardInterrupt stands for: a Stopped's own, else SIGINT (Ctrl-C)."""
    return exc.signum if isinstance(exc, Stopped) else signal.SIGINT


def stop_reason(exc: BaseException) -> str:
    """How a person reads the stop: 'Ctrl-C (SIGINT)' or 'SIGTERM'."""
    signum = stop_signal(exc)
    return "Ctrl-C (SIGINT)" if signum == signal.SIGINT else signal_name(signum)


def run_stopped_by(signum: int) -> str:
    """What a run's record says stopped it: 'interrupted by the operator (Ctrl-C)', 'stopped by
    SIGTERM (...)'; the signal's name for any other."""
    return RUN_STOPPED_BY.get(signum, signal_name(signum))


def exit_status(stop: Union[BaseException, int]) -> int:
    """128 + the signal's number (a signal number, or the KeyboardInterrupt that stands for one): 130
    for Ctrl-C, 143 for SIGTERM, 129 for SIGHUP."""
    return 128 + (stop if isinstance(stop, int) else stop_signal(stop))


@contextlib.contextmanager
def stop_signals() -> Iterator[None]:
    """Turn SIGTERM and SIGHUP into `Stopped` for the duration (main thread only; elsewhere, and when
    our handler is already installed, this is a no-op). The previous handlers come back afterwards."""
    if threading.current_thread() is not threading.main_thread() or \
            getattr(signal.getsignal(signal.SIGTERM), "_berrysense", False):
        yield
        return
    stopping = []

    def handler(signum, frame):
        if stopping:
            return          # already stopping: let the clean-up of the first signal finish
        stopping.append(signum)
        raise Stopped(signum)

    handler._berrysense = True
    previous = {s: signal.signal(s, handler) for s in HANDLED}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
