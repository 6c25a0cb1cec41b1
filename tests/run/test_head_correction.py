"""When the head is corrected for a finite reservoir (the pure decision; the runs are in
test_runner_reservoir.py)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from dea_bench.run.head_correction import (
    apex_at_rest_m,
    case_limit_pa,
    correction_limit_pa,
    next_command,
    step_allowance_pa,
)

RANGE_PA = (0.0, 3000.0)


def test_a_deficit_moves_the_head_by_itself() -> None:
    decision = next_command(1370.0, 1330.0, 1400.0, 20.0, 137.0, RANGE_PA, "fall")
    assert decision.command_pa == pytest.approx(1440.0)


def test_an_excess_where_the_dome_shrank_moves_the_head_down() -> None:
    decision = next_command(1370.0, 1400.0, 1450.0, 20.0, 137.0, RANGE_PA, "rise")
    assert decision.command_pa == pytest.approx(1420.0)


@pytest.mark.parametrize(
    "measured_pa, commanded_pa, expect, why",
    [
        (1360.0, 1370.0, "fall", "within tolerance"),
        (math.nan, 1370.0, "either", "no reading"),
        (1400.0, 1370.0, "fall", "above the target where the dome grew"),  # a reservoir cannot raise it
        (1330.0, 1370.0, "rise", "below the target where the dome shrank"),  # a leak, not a reservoir
        (1200.0, 1370.0, "either", "more than a reservoir explains"),  # 170 Pa > 10 %
        (1330.0, 1480.0, "fall", "more than a reservoir explains"),  # in total: 150 Pa above the target
    ],
)
def test_what_a_reservoir_cannot_explain_is_not_corrected(
    measured_pa: float, commanded_pa: float, expect: str, why: str
) -> None:
    decision = next_command(1370.0, measured_pa, commanded_pa, 20.0, 137.0, RANGE_PA, expect)
    assert decision.command_pa is None
    assert why in decision.why


def test_a_correction_outside_the_heads_range_is_refused() -> None:
    decision = next_command(1370.0, 1300.0, 1370.0, 20.0, 137.0, (0.0, 1400.0), "fall")
    assert decision.command_pa is None and "outside the head's range" in decision.why


def test_the_limit_is_ten_percent_or_what_the_declared_reservoir_can_draw() -> None:
    assert correction_limit_pa(1370.0) == pytest.approx(137.0)
    # A 1 cm^2 reservoir under a dome of a = 16 mm, apex 8.3 mm: the cap holds
    # pi h (3 a^2 + h^2) / 6 = 3.635 cm^3, i.e. 36.35 mm of the reservoir's water.
    d_m = math.sqrt(4e-4 / math.pi)
    cap_m3 = math.pi * 8.3e-3 * (3 * 16e-3**2 + 8.3e-3**2) / 6
    expected_pa = 1.5 * 998.2 * 9.80665 * cap_m3 / 1e-4
    assert correction_limit_pa(1370.0, d_m, 16e-3, 8.3e-3, 998.2, 9.80665) == pytest.approx(expected_pa, rel=1e-12)
    # A reservoir so wide that its drop is below 10 %: the 10 % stands.
    assert correction_limit_pa(1370.0, 1.0, 16e-3, 8.3e-3) == pytest.approx(137.0)


def test_the_case_limit_takes_the_largest_predicted_apex_of_its_own_case() -> None:
    step = SimpleNamespace(case=1, pressure_pa=1370.0, radius_m=16e-3)

    def check(case: int, apex_m: float | None, status: str = "ok") -> SimpleNamespace:
        return SimpleNamespace(step=SimpleNamespace(case=case), apex_predicted_m=apex_m, status=status)

    checks = [check(1, 7.4e-3), check(1, 8.3e-3), check(1, 9.9e-3, "beyond_snap_through"), check(2, 12e-3)]
    config = SimpleNamespace(
        pressure_head=SimpleNamespace(reservoir_diameter=0.0113, water_density_kg_m3=998.2, gravity_m_s2=9.80665)
    )
    assert case_limit_pa(config, step, checks) == correction_limit_pa(1370.0, 0.0113, 16e-3, 8.3e-3)
    assert case_limit_pa(SimpleNamespace(), step, checks) == pytest.approx(137.0)


def test_a_steps_moves_are_bounded_by_its_own_change_of_the_dome() -> None:
    # 20 Pa moved already, 25 Pa more asked: 45 Pa > 40 Pa allowed for this step.
    decision = next_command(1370.0, 1345.0, 1420.0, 10.0, 500.0, RANGE_PA, "fall", moved_pa=20.0, max_move_pa=40.0)
    assert decision.command_pa is None and "this step's change of the dome" in decision.why
    assert next_command(1370.0, 1345.0, 1420.0, 10.0, 500.0, RANGE_PA, "fall", 10.0, 40.0).command_pa == 1445.0


def test_a_steps_allowance_is_the_change_of_the_caps_drop() -> None:
    head = SimpleNamespace(reservoir_diameter=0.0113, water_density_kg_m3=1000.0, gravity_m_s2=10.0)
    config = SimpleNamespace(pressure_head=head)
    a, h0, h1 = 16e-3, 7.77e-3, 8.26e-3
    dv_m3 = math.pi / 6 * (h1 * (3 * a * a + h1 * h1) - h0 * (3 * a * a + h0 * h0))
    expected_pa = 1.5 * 1e4 * dv_m3 / (math.pi * 0.0113**2 / 4)  # ~36 Pa for 1 cm^2, 2 -> 3 kV
    assert step_allowance_pa(config, a, h0, h1, 20.0) == pytest.approx(20.0 + expected_pa, rel=1e-12)
    assert step_allowance_pa(config, a, h1, h0, 20.0) == pytest.approx(20.0 + expected_pa, rel=1e-12)  # down
    assert step_allowance_pa(config, a, h0, h0, 20.0) == 20.0  # the tolerance: a rest and the noise
    assert step_allowance_pa(config, a, None, h1, 20.0) is None
    assert step_allowance_pa(SimpleNamespace(pressure_head=SimpleNamespace()), a, h0, h1, 20.0) is None


def test_the_apex_at_rest_is_the_cases_own_zero_volt_prediction() -> None:
    def check(case: int, voltage_v: float, apex_m: float) -> SimpleNamespace:
        return SimpleNamespace(
            step=SimpleNamespace(case=case, voltage_v=voltage_v), apex_predicted_m=apex_m, status="ok"
        )

    checks = [check(0, 0.0, 7.0e-3), check(1, 1000.0, 8.0e-3), check(1, 0.0, 7.5e-3)]
    assert apex_at_rest_m(SimpleNamespace(case=1), checks) == 7.5e-3
    assert apex_at_rest_m(SimpleNamespace(case=2), checks) is None
