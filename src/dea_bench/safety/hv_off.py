"""Remove the HV and prove it: the HV output's own path first, the interlock path if that fails.

Writing `OUTPut OFF` proves nothing: a generator that stopped answering ignores it too.
So HV off is *verified*: the path's own state is read back (the HV output's
`output_reads_off`, on this bench the generator's output state; or the interlock relay
reads open) and the amplifier's voltage monitor falls
below a threshold within a bounded time. Only then does the record say `hv_off`. When
the generator path cannot be verified, the interlock (an independent relay in the
amplifier's HV-enable loop, on its own session pool) is opened and verified the same way,
with the interlock's own meter session when it has one (`RelayInterlock.monitor`), so
that neither path needs the other's sessions (docs/hv-seam.md). If neither is verified
the result says so, and the operator must switch the amplifier off by hand.

Every step is bounded: each instrument call by its transport timeout, the monitor
watch by `timeout_s` of bench time and a wall-clock limit, and an unreadable monitor is
given up after two failed reads in a row.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from dea_bench.core.clock import Clock
from dea_bench.drivers.hv_output import HvOutput

log = logging.getLogger(__name__)

# Between monitor reads while the output discharges: short against the amplifier's
# slew-down (3 kV at 10 kV/s is 0.3 s), long against one meter query (~1 ms).
MONITOR_POLL_S = 0.01
# Beyond the bench-time limit, the wall-clock margin for the instrument calls themselves
# (on a virtual clock a timed-out query costs wall time but no bench time).
WALL_MARGIN_S = 5.0
# Consecutive failed monitor reads after which the monitor counts as unreadable.
MONITOR_READ_FAILURES = 2

OPERATOR_ACTION = (
    "HV OFF NOT VERIFIED: SWITCH THE HV AMPLIFIER OFF AT ITS POWER SWITCH NOW, "
    "and treat the membrane and the water as live until an HV probe reads 0 V"
)


class _Interlock(Protocol):
    def open(self) -> None: ...
    def is_open(self) -> bool: ...


@dataclass(frozen=True)
class PathCheck:
    """One path's attempt: what was sent, what was read back, what the monitor showed."""

    path: str
    verified: bool
    readback: str
    monitor: str
    monitor_v: float | None = None
    errors: tuple[str, ...] = ()


@dataclass(frozen=True)
class HvOffResult:
    """How the HV was removed. `verified` only when a path's read-back and the monitor agree."""

    verified: bool
    path: str | None
    attempts: tuple[PathCheck, ...] = field(default_factory=tuple)
    elapsed_s: float = 0.0

    @property
    def monitor_v(self) -> float | None:
        """The last voltage-monitor reading, V (None: no monitor, or unreadable)."""
        for attempt in reversed(self.attempts):
            if attempt.monitor_v is not None:
                return attempt.monitor_v
        return None

    def summary(self) -> str:
        """One line: which path verified HV off, or why none did."""
        if self.verified:
            last = self.attempts[-1]
            return f"HV off, verified through the {self.path} ({last.readback}; {last.monitor})"
        parts = [f"{a.path}: {a.readback}; {a.monitor}" for a in self.attempts]
        return "HV off NOT verified (" + " | ".join(parts) + ")"

    def event(self) -> dict[str, Any]:
        """The record's event fields (kind `hv_off` or `hv_off_unverified`)."""
        return {
            "verified": self.verified,
            "path": self.path,
            "monitor_v": self.monitor_v,
            "elapsed_s": self.elapsed_s,
            "attempts": [vars(a) | {"errors": list(a.errors)} for a in self.attempts],
        }


def remove_hv(
    amplifier: HvOutput,
    interlock: _Interlock | None,
    clock: Clock,
    *,
    threshold_v: float,
    timeout_s: float,
) -> HvOffResult:
    """Remove the HV through the output's own path, then the interlock if needed; verify each.

    Never raises for an instrument failure: the result carries every error. Bounded in
    time (see the module docstring).
    """
    start_s = clock.now()
    attempts = []
    errors = _attempt(amplifier.make_safe, "output off and level 0")
    check = _verify(
        amplifier.off_path,
        amplifier.output_reads_off,
        "output reads off",
        amplifier.measured_voltage_v,
        clock,
        threshold_v,
        timeout_s,
        errors,
    )
    attempts.append(check)
    if not check.verified and interlock is not None:
        log.error(
            "HV off through the %s not verified (%s, %s): opening the interlock",
            check.path,
            check.readback,
            check.monitor,
        )
        errors = _attempt(interlock.open, "relay open")
        # The interlock path's own monitor session when it has one (not the generator path's).
        monitor = getattr(interlock, "monitor", None) or amplifier.measured_voltage_v
        check = _verify(
            "interlock", interlock.is_open, "relay reads open", monitor, clock, threshold_v, timeout_s, errors
        )
        attempts.append(check)
    result = HvOffResult(
        verified=check.verified,
        path=check.path if check.verified else None,
        attempts=tuple(attempts),
        elapsed_s=clock.now() - start_s,
    )
    (log.info if result.verified else log.critical)("%s", result.summary())
    return result


def _attempt(action: Callable[[], None], what: str) -> list[str]:
    try:
        action()
    except Exception as exc:  # the read-back decides; the error is kept as evidence
        return [f"{what}: {type(exc).__name__}: {exc}"]
    return []


def _verify(
    path: str,
    reads_off: Callable[[], bool],
    off_text: str,
    monitor: Callable[[], float | None],
    clock: Clock,
    threshold_v: float,
    timeout_s: float,
    errors: list[str],
) -> PathCheck:
    try:
        readback_ok = bool(reads_off())
        readback = off_text if readback_ok else off_text.replace("reads", "does NOT read")
    except Exception as exc:  # a path that cannot be read back is not verified
        readback_ok = False
        readback = f"no read-back ({type(exc).__name__}: {exc})"
        errors = [*errors, readback]
    monitor_ok, monitor_text, monitor_v = _watch_monitor(monitor, clock, threshold_v, timeout_s)
    if not monitor_ok and "unreadable" in monitor_text:
        errors = [*errors, monitor_text]
    return PathCheck(path, readback_ok and monitor_ok, readback, monitor_text, monitor_v, tuple(errors))


def _watch_monitor(
    read_voltage_v: Callable[[], float | None], clock: Clock, threshold_v: float, timeout_s: float
) -> tuple[bool, str, float | None]:
    """Read the voltage monitor until it is below `threshold_v`; return (ok, text, last V)."""
    deadline_s = clock.now() + timeout_s
    wall_deadline_s = time.monotonic() + timeout_s + WALL_MARGIN_S
    failures = 0
    last_v: float | None = None
    while True:
        try:
            reading = read_voltage_v()
            failures = 0
        except Exception as exc:
            failures += 1
            if failures >= MONITOR_READ_FAILURES:
                return False, f"voltage monitor unreadable ({type(exc).__name__}: {exc})", last_v
            reading = last_v
        else:
            if reading is None:  # no voltage monitor fitted: the read-back is all there is
                return True, "no voltage monitor fitted (read-back only)", None
            last_v = reading
            if abs(reading) <= threshold_v:
                return True, f"voltage monitor {reading:.0f} V <= {threshold_v:g} V", reading
        if not (clock.now() < deadline_s) or not (time.monotonic() < wall_deadline_s):
            shown = "no reading" if last_v is None else f"{last_v:.0f} V"
            return False, f"voltage monitor still {shown} after {timeout_s:g} s (threshold {threshold_v:g} V)", last_v
        clock.sleep(min(MONITOR_POLL_S, max(deadline_s - clock.now(), 0.0)))
