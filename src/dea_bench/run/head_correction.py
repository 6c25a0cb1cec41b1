"""When the head is corrected for a finite reservoir, and by how much (pure: no I/O, no clock).

The water a dome holds comes out of the reservoir, so the pressure at the membrane falls
below the commanded head as the dome fills (first when a case sets its pressure, then as
the voltage grows it) and rises again as it shrinks. With a transducer the guard moves the
head by the measured deficit (`dea_bench.safety.guard.BenchGuard.correct_head`); this module says
whether a deficit may be taken for a reservoir's and where the head goes.

What is never corrected, so that a real leak still aborts (leak, pressure_not_settled):

- a head that would end further from the target than a reservoir can explain: 10 % of the
  target, or, with the bench file's `reservoir_diameter`, 1.5 x the drop of a spherical
  cap at the case's largest predicted apex (the model's dome holds 4-5 % more than that
  cap at a = 16 mm; the margin covers a specimen that departs from the protocol). The
  bound is on the total correction, so repeated corrections cannot follow a leak far;
- with a declared reservoir, a step's moves beyond 1.5 x the drop the step's own change
  of the predicted dome explains (the caps at the last and this step's predicted apex)
  plus the settling tolerance (the rest a correction leaves, and the reading's noise): a
  leak can ride on a step's correction by about half its drop and the tolerance at most;
- a deficit where the dome did not grow (after a step whose voltage went down or stayed),
  or an excess where it did not shrink: a reservoir cannot explain those;
- a command outside the head's pressure range.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from dea_bench.core.constants import STANDARD_GRAVITY_M_S2, WATER_DENSITY_KG_M3
from dea_bench.model.hydrostatics import cap_volume_m3, pa_per_m3

# Without a declared reservoir, the largest total correction, as a fraction of the target.
MAX_CORRECTION_FRACTION = 0.10
# The reservoir's bound: this many times the spherical cap's drop at the largest predicted apex.
RESERVOIR_BOUND_MARGIN = 1.5
# A deficit beyond this fraction of the settling tolerance is corrected: a rest within the
# tolerance plus the next step's drop must not add up past it.
CORRECT_BEYOND = 0.5
# Moves per correction: each takes the deficit times k dV/dp (< 0.2 for 1 cm^2, a = 16 mm) away.
MAX_MOVES = 3


@dataclass(frozen=True)
class Correction:
    """One decision: the new commanded pressure (Pa), or None with `why` it is not moved."""

    command_pa: float | None
    why: str


def correction_limit_pa(
    target_pa: float,
    reservoir_diameter_m: float | None = None,
    clamp_radius_m: float | None = None,
    apex_max_m: float | None = None,
    water_density_kg_m3: float = WATER_DENSITY_KG_M3,
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2,
) -> float:
    """Return the largest total correction of the head a reservoir can explain, Pa.

    10 % of the target; with a declared reservoir (diameter, m) and the case's dome (clamp
    radius and largest predicted apex, m), at least 1.5 x rho g V_cap / A, V_cap = pi d0
    (3 a^2 + d0^2) / 6 the spherical cap through apex and rim.
    """
    limit_pa = MAX_CORRECTION_FRACTION * abs(target_pa)
    if reservoir_diameter_m and clamp_radius_m and apex_max_m and apex_max_m > 0.0:
        k_pa_per_m3 = pa_per_m3(reservoir_diameter_m, water_density_kg_m3, gravity_m_s2)
        limit_pa = max(limit_pa, RESERVOIR_BOUND_MARGIN * k_pa_per_m3 * cap_volume_m3(apex_max_m, clamp_radius_m))
    return limit_pa


def next_command(
    target_pa: float,
    measured_pa: float,
    commanded_pa: float,
    tolerance_pa: float,
    limit_pa: float,
    range_pa: tuple[float, float],
    expect: str = "either",
    moved_pa: float = 0.0,
    max_move_pa: float | None = None,
) -> Correction:
    """Decide one move of the head (all Pa): to `commanded_pa` + (target - measured), or None.

    `expect` says which way a reservoir can have moved the pressure since the last
    command: "fall" (the dome grew), "rise" (it shrank) or "either" (a new head);
    `moved_pa` is what this correction has moved the head already, and `max_move_pa`
    (None: no bound) the most it may (`step_allowance_pa`).
    """
    deficit_pa = target_pa - measured_pa
    if not (abs(deficit_pa) > tolerance_pa):  # within tolerance (NaN: no reading to act on)
        return Correction(None, "within tolerance" if abs(deficit_pa) <= tolerance_pa else "no reading")
    if (expect == "fall" and deficit_pa < 0.0) or (expect == "rise" and deficit_pa > 0.0):
        way = "above" if deficit_pa < 0.0 else "below"
        return Correction(None, f"{way} the target where the dome {'grew' if expect == 'fall' else 'shrank'}")
    if expect not in ("fall", "rise", "either"):
        raise ValueError(f"expect {expect!r} is not 'fall', 'rise' or 'either'")
    command_pa = commanded_pa + deficit_pa
    if not (abs(command_pa - target_pa) <= limit_pa):
        return Correction(
            None,
            f"a head {command_pa - target_pa:+.0f} Pa off the target is more than a reservoir explains "
            f"({limit_pa:.0f} Pa)",
        )
    if max_move_pa is not None and not (abs(moved_pa + deficit_pa) <= max_move_pa):
        return Correction(
            None,
            f"a move of {moved_pa + deficit_pa:+.0f} Pa is more than this step's change of the dome explains "
            f"({max_move_pa:.0f} Pa)",
        )
    low_pa, high_pa = range_pa
    if not (low_pa <= command_pa <= high_pa):
        return Correction(None, f"{command_pa:.0f} Pa is outside the head's range [{low_pa:g}, {high_pa:g}] Pa")
    return Correction(command_pa, "corrected")


def step_allowance_pa(
    bench_config: Any, clamp_radius_m: float, apex_from_m: float | None, apex_to_m: float | None, tolerance_pa: float
) -> float | None:
    """Return the most a step's correction may move the head, Pa: 1.5 x rho g |dV_cap| / A
    between the caps at the predicted apexes before and after the step (m), plus the
    settling tolerance; None without a declared reservoir or a prediction (no bound but the case's)."""
    head = getattr(bench_config, "pressure_head", None)
    diameter_m = getattr(head, "reservoir_diameter", None)
    if not diameter_m or apex_from_m is None or apex_to_m is None:
        return None
    density, gravity = _hydrostatics(head)
    change_m3 = abs(cap_volume_m3(apex_to_m, clamp_radius_m) - cap_volume_m3(apex_from_m, clamp_radius_m))
    return tolerance_pa + RESERVOIR_BOUND_MARGIN * pa_per_m3(diameter_m, density, gravity) * change_m3


def case_limit_pa(bench_config: Any, step: Any, checks: list[Any]) -> float:
    """Return `correction_limit_pa` for the case of `step` (a protocol Step) on a bench
    (its file's [pressure_head], read duck-typed), from the case's predicted apexes (StepChecks)."""
    head = getattr(bench_config, "pressure_head", None)
    apexes = [
        float(c.apex_predicted_m)
        for c in checks
        if c.step.case == step.case and c.status == "ok" and c.apex_predicted_m is not None
    ]
    return correction_limit_pa(
        step.pressure_pa,
        getattr(head, "reservoir_diameter", None),
        step.radius_m,
        max(apexes, default=None),
        *_hydrostatics(head),
    )


def _hydrostatics(head: Any) -> tuple[float, float]:
    """(water density kg/m^3, gravity m/s^2) of a bench file's [pressure_head] (the constants without one)."""
    return (
        float(getattr(head, "water_density_kg_m3", WATER_DENSITY_KG_M3)),
        float(getattr(head, "gravity_m_s2", STANDARD_GRAVITY_M_S2)),
    )


def apex_at_rest_m(step: Any, checks: list[Any]) -> float | None:
    """Return the predicted apex (m) of the case of `step` at 0 V (as its pressure is set, HV
    off), from a 0 V step of the case's StepChecks; None when the case has none."""
    for c in checks:
        if c.step.case == step.case and c.step.voltage_v == 0.0 and c.status == "ok":
            return None if c.apex_predicted_m is None else float(c.apex_predicted_m)
    return None
