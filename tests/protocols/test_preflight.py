"""The pre-flight check against a fake model whose limits are known exactly."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.preflight import ModelApi, preflight

VC_V = 2500.0  # the fake model's snap-through voltage at every pressure
PLIM_PA = 2000.0  # its limit pressure at 0 V, falling with V^2


def limit_pa(voltage_v: Any) -> Any:
    return PLIM_PA * (1.0 - (np.asarray(voltage_v) / 5000.0) ** 2)


def predict(membrane: Any, pressure_pa: Any, voltage_v: Any = 0.0, *, model: str | None = None, **_: Any) -> Any:
    p, v = np.broadcast_arrays(np.asarray(pressure_pa, float), np.asarray(voltage_v, float))
    status = np.where(v >= VC_V, "beyond_snap_through", "ok")
    if model == "paper":  # a linear model: no limits, never a bad status
        status = np.full(v.shape, "ok")
    return SimpleNamespace(
        model=model,
        apex_deflection_m=np.where(status == "ok", 7e-3 + v * 1e-7, np.nan),
        status=status,
        field_true_v_per_m=v / membrane.thickness_m * 1.5,
        pole_thickness_strain=np.full(v.shape, 0.3),
        snap_through_voltage_v=None if model == "paper" else np.full(v.shape, VC_V),
        limit_pressure_pa=None if model == "paper" else limit_pa(v),
    )


API = ModelApi(predict, lambda m, p: VC_V, lambda m, v: float(limit_pa(v)))
BENCH = SimpleNamespace(amplifier=SimpleNamespace(max_output_v=3000.0, slew_rate_v_per_s=1000.0, current_limit_a=1e-3))


def protocol(tmp_path: Path, voltage: str, extra: str = "", model: str = "neo-hookean") -> Any:
    path = tmp_path / "p.toml"
    path.write_text(
        f'name = "t"\nmodel = "{model}"\npressure = "1.37kPa"\n'
        '[specimen]\nradius = "16mm"\nthickness = "100um"\nmodulus = "0.8MPa"\n'
        f"[voltage]\n{voltage}\n{extra}"
    )
    return load_protocol(path)


def test_a_safe_protocol_passes_with_a_prediction_per_step(tmp_path: Path) -> None:
    checks, problems = preflight(protocol(tmp_path, 'steps = ["0V", "1kV", "2kV"]'), BENCH, API)
    assert problems == []
    assert [c.apex_predicted_m for c in checks] == pytest.approx([7e-3, 7.1e-3, 7.2e-3])
    assert all(c.snap_through_voltage_v == VC_V for c in checks)
    assert checks[2].field_true_v_per_m == pytest.approx(2000.0 / 100e-6 * 1.5)


def test_the_snap_through_margin_refuses_and_says_why(tmp_path: Path) -> None:
    # margin 0.15: at most 0.85 * 2500 = 2125 V
    checks, problems = preflight(protocol(tmp_path, 'steps = ["2.1kV", "2.2kV"]'), BENCH, API)
    assert checks[0].ok and not checks[1].ok
    (problem,) = problems
    assert "step 1" in problem and "snap-through" in problem and "2.500 kV" in problem and "2.125 kV" in problem


def test_every_problem_is_listed(tmp_path: Path) -> None:
    text = 'steps = ["1kV", "3.5kV"]\nramp_rate = "2kV/s"'
    extra = '[safety]\nbreakdown_field = "15V/um"\n'
    _, problems = preflight(protocol(tmp_path, text, extra), BENCH, API)
    joined = "\n".join(problems)
    assert "above the amplifier's slew rate 1000 V/s" in joined
    assert "step 1" in joined and "max output 3 kV" in joined
    assert "beyond_snap_through" in joined and "snap-through margin" in joined
    # 1 kV: true field 15 V/um is not above 15 V/um; 3.5 kV: 52.5 V/um is.
    field_problems = [p for p in problems if "breakdown_field" in p]
    assert len(field_problems) == 1 and "step 1" in field_problems[0]


def test_the_limit_pressure_margin(tmp_path: Path) -> None:
    # p_lim(2 kV) = 2000 * (1 - 0.16) = 1680 Pa; margin 0.2 allows 1344 Pa < 1370 Pa.
    _, problems = preflight(
        protocol(tmp_path, 'steps = ["0V", "2kV"]', "[safety]\nlimit_pressure_margin = 0.2\n"), BENCH, API
    )
    (problem,) = problems
    assert "step 1" in problem and "limit pressure" in problem and "1.680 kPa" in problem


def test_the_case_pressure_is_checked_at_0v_when_no_step_is(tmp_path: Path) -> None:
    _, problems = preflight(
        protocol(tmp_path, 'steps = ["1kV"]', "[safety]\nlimit_pressure_margin = 0.4\n"), BENCH, API
    )
    assert any("at 0 V" in p and "2.000 kPa" in p for p in problems)


def test_a_linear_protocol_model_is_still_checked_with_the_large_strain_limits(tmp_path: Path) -> None:
    checks, problems = preflight(protocol(tmp_path, 'steps = ["2.6kV"]', model="paper"), BENCH, API)
    assert checks[0].status == "ok" and checks[0].safety_status == "beyond_snap_through"
    assert any("neo-hookean model flags the state 'beyond_snap_through'" in p for p in problems)


def test_a_current_limit_above_the_amplifiers_is_refused(tmp_path: Path) -> None:
    _, problems = preflight(protocol(tmp_path, 'steps = ["0V"]', '[safety]\ncurrent_limit = "2mA"\n'), BENCH, API)
    assert any("current limit" in p and "2000 uA" in p for p in problems)


def test_without_a_bench_only_the_model_limits_apply(tmp_path: Path) -> None:
    _, problems = preflight(protocol(tmp_path, 'steps = ["2kV"]\nramp_rate = "50kV/s"'), None, API)
    assert problems == []
