"""Two clocks, one interface: everything that waits asks a clock.

The real clock sleeps. The virtual clock advances at once and tells its listeners
(the simulated plant) how far, so dry runs are instant and deterministic and tests
never sleep.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Protocol


class Clock(Protocol):
    """Bench time in seconds, and a way to wait for it."""

    def now(self) -> float:
        """Return bench time in s (monotonic)."""
        ...

    def sleep(self, seconds: float) -> None:
        """Wait `seconds` of bench time."""
        ...


class RealClock:
    """Wall time: `time.monotonic` and `time.sleep`."""

    def __init__(self) -> None:
        self._start = time.monotonic()

    def now(self) -> float:
        """Return seconds since this clock was made."""
        return time.monotonic() - self._start

    def sleep(self, seconds: float) -> None:
        """Sleep `seconds` of wall time (nothing for zero or negative)."""
        if seconds > 0:
            time.sleep(seconds)


class VirtualClock:
    """Bench time that jumps forward on `sleep`; thread-safe.

    Listeners are called as `listener(t_from_s, t_to_s)` after every advance, under
    the clock's lock, so a plant can integrate its dynamics over the interval. Periodic
    callbacks (`every`) are called at each multiple of their period that an advance
    passes, with the listeners already brought to that time and the lock released, so a
    callback may talk to the simulated instruments (whose servers read the clock).
    """

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = float(start_s)
        self._lock = threading.RLock()
        self._listeners: tuple[Callable[[float, float], None], ...] = ()  # replaced, never changed in place
        self._tickers: list[_Ticker] = []

    def now(self) -> float:
        """Return the current virtual time in s (one attribute read: atomic, no lock needed)."""
        return self._now_s

    def sleep(self, seconds: float, until: Callable[[], bool] | None = None) -> None:
        """Advance virtual time by `seconds` at once (nothing for zero or negative), stopping
        at every tick of a periodic callback on the way; with `until`, ending early at the
        first tick after which `until()` is true (a watchdog that tripped)."""
        if not seconds > 0:  # also skips NaN
            return
        with self._lock:
            end_s = self._now_s + float(seconds)
        while True:
            with self._lock:
                t_from = self._now_s
                if not (t_from < end_s):  # another thread's sleep went past our end
                    return
                ticker, t_to = self._next_tick(t_from, end_s)
                self._now_s = t_to
                for listener in self._listeners:
                    listener(t_from, t_to)
            if ticker is None:
                return
            ticker.fire(t_to)
            if until is not None and until():
                return

    def add_listener(self, listener: Callable[[float, float], None]) -> None:
        """Call `listener(t_from_s, t_to_s)` after every advance."""
        with self._lock:
            self._listeners = (*self._listeners, listener)

    def every(self, period_s: float, callback: Callable[[float], None]) -> Callable[[], None]:
        """Call `callback(t_s)` at every t = now + k * period_s (k = 1, 2, ...) that bench time
        passes; return a function that cancels it. A callback is never re-entered."""
        if not (0.0 < period_s < math.inf):
            raise ValueError(f"period_s must be > 0 and finite, got {period_s!r}")
        with self._lock:
            ticker = _Ticker(self._now_s, float(period_s), callback)
            self._tickers.append(ticker)

        def cancel() -> None:
            with self._lock:
                if ticker in self._tickers:
                    self._tickers.remove(ticker)

        return cancel

    def _next_tick(self, t_from: float, end_s: float) -> tuple[_Ticker | None, float]:
        """The first ticker due in (t_from, end_s], and when; else (None, end_s)."""
        best: _Ticker | None = None
        best_s = end_s
        for ticker in self._tickers:
            due_s = ticker.next_after(t_from)
            if due_s is not None and due_s <= best_s and (best is None or due_s < best_s):
                best, best_s = ticker, due_s
        return best, best_s


class _Ticker:
    """A periodic callback on a VirtualClock: due at origin + k * period."""

    def __init__(self, origin_s: float, period_s: float, callback: Callable[[float], None]) -> None:
        self.origin_s = origin_s
        self.period_s = period_s
        self.callback = callback
        self._running = False

    def next_after(self, t_s: float) -> float | None:
        """The first tick strictly after `t_s`, or None where bench time has no room for one."""
        k = math.floor((t_s - self.origin_s) / self.period_s) + 1
        due_s = self.origin_s + k * self.period_s
        if not (due_s > t_s):  # rounding put it on t_s: the next one
            due_s = self.origin_s + (k + 1) * self.period_s
        return due_s if due_s > t_s else None  # t + period == t at huge bench times

    def fire(self, t_s: float) -> None:
        if self._running:  # the callback itself let time pass: no nested tick
            return
        self._running = True
        try:
            self.callback(t_s)
        finally:
            self._running = False
