"""The cycle summary's hysteresis (dea_bench.protocols.cyclic.summary): zero excess for an apex
that follows the voltage, a clear one for an apex that lags it, and the area's uncertainty
against a Monte Carlo of the frames' noise."""

from __future__ import annotations

import numpy as np
import pytest

from dea_bench.drivers.hv_output import Wave
from dea_bench.protocols.cyclic.row import FrameRow
from dea_bench.protocols.cyclic.summary import loop_area_m_v, loop_area_sigma_m_v

WAVE = Wave("SIN", 0.0, 2000.0, 1.0)
PHASES = (np.arange(16) + 0.5) / 16


def apex_m(voltage_v: np.ndarray) -> np.ndarray:
    return 7.4e-3 + 1e-10 * voltage_v**2  # a curved apex(V), as the model's


def rows(measured_m: np.ndarray, sigma_m: float = 5e-6) -> list[FrameRow]:
    v = WAVE.level_v(PHASES)
    return [
        FrameRow(
            time_s=float(p),
            step=0,
            case=0,
            waveform="sine",
            frequency_hz=1.0,
            cycle=0,
            phase=float(p),
            voltage_set_v=float(vi),
            voltage_peak_v=2000.0,
            voltage_monitor_v=None,
            current_a=None,
            pressure_set_pa=1370.0,
            pressure_measured_pa=None,
            radius_m=0.016,
            apex_predicted_m=float(apex_m(vi)),
            apex_measured_m=float(m),
            apex_uncertainty_m=sigma_m,
            error_m=None,
            vision_quality="ok",
            step_status="ok",
            cycles=0,
            time_at_voltage_s=0.0,
        )
        for p, vi, m in zip(PHASES, v, measured_m)
    ]


def test_an_apex_that_follows_the_voltage_has_the_predictions_loop():
    cycle = rows(apex_m(WAVE.level_v(PHASES)))
    assert loop_area_m_v(cycle) == pytest.approx(loop_area_m_v(cycle, "apex_predicted_m"), abs=1e-15)


def test_an_apex_that_lags_the_voltage_encloses_an_area():
    lagging = apex_m(WAVE.level_v(PHASES - 0.05))  # 18 degrees behind
    cycle = rows(lagging)
    excess = loop_area_m_v(cycle) - loop_area_m_v(cycle, "apex_predicted_m")
    assert abs(excess) > 10 * loop_area_sigma_m_v(cycle)


def test_the_areas_uncertainty_matches_the_scatter_of_noisy_frames():
    rng = np.random.default_rng(3)
    clean = apex_m(WAVE.level_v(PHASES))
    areas = [loop_area_m_v(rows(clean + rng.normal(0.0, 5e-6, clean.size))) for _ in range(2000)]
    assert np.std(areas) == pytest.approx(loop_area_sigma_m_v(rows(clean)), rel=0.08)
