"""The generator waveform the plant samples: closed forms, bursts, and fast waveforms as their mean."""

from __future__ import annotations

import math

import pytest

from dea_bench.simulators.waveform import MIN_STEP_S, Waveform, cycle_mean, unit_shape


@pytest.mark.parametrize("symmetry", [1.0, 0.5, 0.25, 0.0])
def test_ramp_spans_minus_one_to_one_with_its_symmetry(symmetry: float) -> None:
    xs = [k / 1000 for k in range(1000)]
    values = [unit_shape("RAMP", x, symmetry=symmetry) for x in xs]
    assert min(values) == pytest.approx(-1.0, abs=3e-3) and max(values) == pytest.approx(1.0, abs=3e-3)
    # The mean of a ramp between -1 and 1 is 0 whatever its symmetry.
    assert sum(values) / len(values) == pytest.approx(0.0, abs=3e-3)


@pytest.mark.parametrize("duty", [0.1, 0.5, 0.8])
def test_pulse_mean_is_its_duty_weighted_level(duty: float) -> None:
    xs = [(k + 0.5) / 1000 for k in range(1000)]
    numeric = sum(unit_shape("PULS", x, duty=duty) for x in xs) / len(xs)
    assert cycle_mean("PULS", duty) == pytest.approx(numeric, abs=1e-9)


def test_a_waveform_too_fast_for_the_step_gives_its_mean() -> None:
    wave = Waveform("PULS", frequency_hz=1e6, amplitude_vpp=2.0, offset_v=1.0, duty=0.25)
    step_s = wave.step_s(0.02)
    assert step_s == 0.02  # 1 MHz cannot be resolved at MIN_STEP_S: the plant does not try
    assert 1.0 / (32 * 1e6) < MIN_STEP_S
    assert wave.level_v(0.123, 0.0, step_s) == pytest.approx(1.0 + 1.0 * (2 * 0.25 - 1))


def test_inverted_polarity_mirrors_about_the_offset() -> None:
    normal = Waveform("SIN", frequency_hz=1.0, amplitude_vpp=2.0, offset_v=0.5)
    inverted = Waveform("SIN", frequency_hz=1.0, amplitude_vpp=2.0, offset_v=0.5, inverted=True)
    assert normal.level_v(0.25, 0.0, 0.01) == pytest.approx(1.5)
    assert inverted.level_v(0.25, 0.0, 0.01) == pytest.approx(-0.5)


def test_timer_bursts_repeat_with_the_trigger_interval() -> None:
    wave = Waveform("SIN", frequency_hz=10.0, amplitude_vpp=2.0, offset_v=0.0, burst_cycles=2, burst_timer_s=1.0)
    # Inside the 0.2 s burst the sine runs; after it the channel rests at its start level 0.
    assert wave.level_v(3.025, 0.0, 0.001) == pytest.approx(math.sin(2 * math.pi * 0.25))
    assert wave.level_v(3.5, 0.0, 0.001) == 0.0


@pytest.mark.parametrize("shape, expected", [("PRN", 0.3), ("GAUS", 1.3), ("USER1", 1.3)])
def test_unmodelled_shapes_drive_at_the_mean_of_noise_or_the_peak(shape: str, expected: float) -> None:
    wave = Waveform(shape, frequency_hz=1e3, amplitude_vpp=2.0, offset_v=0.3)
    assert wave.level_v(0.1, 0.0, 0.02) == pytest.approx(expected)


def test_only_a_resolved_or_bursting_waveform_keeps_the_plant_stepping() -> None:
    """A 1 MHz sine acts through its mean, a constant: the plant may take one step to any time."""
    assert Waveform("SIN", 1.0, 2.0, 0.0).changes_with_time(0.02)
    assert not Waveform("SIN", 1e6, 2.0, 0.0).changes_with_time(0.02)
    assert Waveform("SIN", 1e6, 2.0, 0.0, burst_cycles=5, burst_timer_s=1e-3).changes_with_time(0.02)
    assert not Waveform("PRN", 1e3, 2.0, 0.0).changes_with_time(0.02)
