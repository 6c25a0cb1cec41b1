"""The pressure head under a run: set a pressure and wait for it, and correct a finite
reservoir's drop (the rules in `dea_bench.run.head_correction`; docs/runs.md).

Functions over the run's `BenchGuard`: they move the head and read the transducer through
its bounded calls, poll and abort through it, and keep the head's last command on it
(`head_command_pa`), which its leak check and the next correction read.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from dea_bench.run.head_correction import CORRECT_BEYOND, MAX_MOVES, next_command

if TYPE_CHECKING:
    from dea_bench.safety.guard import BenchGuard


def set_pressure(
    guard: BenchGuard, pressure_pa: float, tolerance_pa: float, timeout_s: float, correction_limit_pa: float = 0.0
) -> None:
    """Move the head to `pressure_pa` and, with a transducer, wait until it reads within
    `tolerance_pa` (abort `pressure_not_settled` after `timeout_s`); first correct the
    head for a finite reservoir up to `correction_limit_pa` (`correct_head`). Leak checks
    stop until `hold_pressure` is called again."""
    guard.leak = None
    guard._pressure = None  # the head moves: the next poll reads anew
    guard.call("pressure head", guard.bench.pressure_head.set_pressure_pa, pressure_pa, guard.clock)
    guard.head_command_pa = pressure_pa
    transducer = getattr(guard.bench, "transducer", None)
    if transducer is None:
        return
    if correction_limit_pa > 0.0:
        correct_head(guard, pressure_pa, tolerance_pa, correction_limit_pa, at="set")
    deadline_s = guard.clock.now() + timeout_s
    while True:
        measured_pa = guard.call("pressure transducer", transducer.read_pressure_pa)
        if abs(measured_pa - pressure_pa) <= tolerance_pa:
            return
        if not (guard.clock.now() < deadline_s):
            guard.abort(
                "pressure_not_settled",
                f"pressure {measured_pa:.0f} Pa did not reach {pressure_pa:.0f} Pa "
                f"+- {tolerance_pa:.0f} Pa within {timeout_s:g} s",
            )
        guard.clock.sleep(guard.safety.poll_interval)


def correct_head(
    guard: BenchGuard,
    target_pa: float,
    tolerance_pa: float,
    limit_pa: float,
    *,
    at: str,
    expect: str = "either",
    max_move_pa: float | None = None,
) -> None:
    """Correct the head for a finite reservoir: with a transducer and a motorised head, once
    two readings a poll apart agree (the head has settled), move it by the measured deficit
    (Pa) when that is beyond half `tolerance_pa`, at most MAX_MOVES times and `max_move_pa`
    in all (None: no bound but `limit_pa` off the target), each an event `head_corrected`. A deficit a reservoir
    cannot explain (`dea_bench.run.head_correction.next_command`) is left as it is, for the
    leak check and the settling timeout to judge, with an event `head_not_corrected`."""
    transducer = getattr(guard.bench, "transducer", None)
    head = guard.bench.pressure_head
    settings = getattr(head, "settings", None)
    if transducer is None or getattr(head, "stage", None) is None or settings is None:
        return  # nothing to measure with, or a head set by hand
    if guard.head_command_pa is None:
        return
    pressure_range = (float(settings.min_pressure_pa), float(settings.max_pressure_pa))
    # Act beyond half the tolerance: a rest left within it, and the next step's drop, would
    # otherwise add up past it before the next correction.
    act_pa = CORRECT_BEYOND * tolerance_pa
    moves, previous_pa, start_pa = 0, None, guard.head_command_pa
    for _ in range(3 * MAX_MOVES):  # two readings before each move, and one more to spare
        measured_pa = float(guard.call("pressure transducer", transducer.read_pressure_pa))
        if abs(measured_pa - target_pa) <= act_pa:
            return
        if previous_pa is None or not (abs(measured_pa - previous_pa) <= 0.5 * act_pa):
            previous_pa = measured_pa  # still moving (or a first reading): look again
            guard.wait(guard.safety.poll_interval)
            continue
        moved_pa = guard.head_command_pa - start_pa
        decision = next_command(
            target_pa,
            measured_pa,
            guard.head_command_pa,
            act_pa,
            limit_pa,
            pressure_range,
            expect,
            moved_pa,
            max_move_pa,
        )
        data: dict[str, Any] = {"at": at, "pressure_target_pa": target_pa, "pressure_measured_pa": measured_pa}
        if decision.command_pa is None:
            detail = decision.why
            guard.event(
                "head_not_corrected",
                level="warning",
                pressure_commanded_pa=guard.head_command_pa,
                detail=detail,
                **data,
            )
            return
        guard.call("pressure head", head.set_pressure_pa, decision.command_pa, guard.clock)
        guard._pressure = None
        guard.head_command_pa = decision.command_pa
        moves += 1
        guard.event("head_corrected", pressure_commanded_pa=decision.command_pa, move=moves, **data)
        if moves >= MAX_MOVES:
            return
        previous_pa = None
    # Still moving after every look: a reservoir's drop is steady at a steady voltage, a leak is not.
    why = "the pressure did not settle: no two readings a poll apart agreed"
    guard.event("head_not_corrected", level="warning", at=at, pressure_target_pa=target_pa, detail=why)
