"""SIGTERM and Ctrl-C around a run: a stop request that raises, and a shutdown nothing can cut.

SIGTERM sets the run's stop event and raises `Terminated` (a KeyboardInterrupt) in the
main thread, so every `finally` runs. While the bench is being made safe, Ctrl-C is
ignored (with a log line), so one impatient key press cannot leave HV on.
"""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

log = logging.getLogger(__name__)


class Terminated(KeyboardInterrupt):
    """Raised into the main thread by the SIGTERM handler (a KeyboardInterrupt, so every
    `finally` runs and nothing catches it by accident as an Exception)."""

    reason = "sigterm"


def install_sigterm_handler(stop_event: threading.Event) -> Callable[[], None]:
    """Make SIGTERM set `stop_event` and raise Terminated in the main thread; return undo.

    A second signal while the run is already stopping (the event set) is ignored, so
    it cannot interrupt the shutdown.
    """

    def handler(signum: int, frame: Any) -> None:
        if stop_event.is_set():
            log.warning("signal %d while stopping: ignored", signum)
            return
        stop_event.set()
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, handler)

    def undo() -> None:
        signal.signal(signal.SIGTERM, previous)

    return undo


@contextmanager
def sigterm_stops() -> Iterator[threading.Event]:
    """Yield a stop event that SIGTERM sets (`install_sigterm_handler`), undone on exit."""
    stop_event = threading.Event()
    undo = install_sigterm_handler(stop_event)
    try:
        yield stop_event
    finally:
        undo()


@contextmanager
def signals_deferred() -> Iterator[None]:
    """Ignore Ctrl-C (with a log line) while the bench is being made safe."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        log.warning("Ctrl-C while making the bench safe: ignored until it is done")

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def sigusr1_pauses() -> Iterator[threading.Event]:
    """Yield a pause event that each SIGUSR1 toggles (`kill -USR1 PID`: pause, again: resume).

    Only on the main thread of a system that has SIGUSR1; elsewhere the event is yielded
    and nothing toggles it but the caller (the Python API's `pause_event`).
    """
    pause_event = threading.Event()
    usr1 = getattr(signal, "SIGUSR1", None)
    if usr1 is None or threading.current_thread() is not threading.main_thread():
        yield pause_event
        return

    def handler(signum: int, frame: Any) -> None:
        if pause_event.is_set():
            pause_event.clear()
            log.warning("SIGUSR1: resume asked")
        else:
            pause_event.set()
            log.warning("SIGUSR1: pause asked (HV off at the next frame or step; SIGUSR1 again resumes)")

    previous = signal.signal(usr1, handler)
    try:
        yield pause_event
    finally:
        signal.signal(usr1, previous)
