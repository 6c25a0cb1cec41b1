"""Call something that may hang (a camera grab, a driver's close) with a time limit.

The abort and shutdown paths must end: a camera that blocks in its read, or a
simulator thread that holds a lock, must not keep the bench from reaching its safe
state and its record. `call_bounded` runs the call in a daemon thread and gives up
after `timeout_s` of wall time, leaving the thread behind (it cannot be killed; it
ends when the call returns, or with the process).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TypeVar

from dea_bench.core.errors import InstrumentTimeout

T = TypeVar("T")


def call_bounded(fn: Callable[[], T], timeout_s: float, what: str) -> T:
    """Return `fn()`, or raise InstrumentTimeout naming `what` after `timeout_s` s (wall)."""
    outcome: list[tuple[bool, object]] = []

    def target() -> None:
        try:
            outcome.append((True, fn()))
        except BaseException as exc:  # handed to the caller's thread below
            outcome.append((False, exc))

    thread = threading.Thread(target=target, name=f"bounded {what}", daemon=True)
    thread.start()
    thread.join(timeout_s)
    if not outcome:
        raise InstrumentTimeout(f"{what}: no answer within {timeout_s:g} s (given up; the bench goes on)")
    ok, value = outcome[0]
    if not ok:
        assert isinstance(value, BaseException)
        raise value
    return value  # type: ignore[return-value]
