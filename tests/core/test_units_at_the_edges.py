"""Units at the edges: a bare number is refused by every file and flag that needs a unit,
and every unit the bench file accepts works on the simulated bench."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from dea_bench.bench.config import TransducerConfig, load_bench
from dea_bench.bench.open import open_bench
from dea_bench.cli import main
from dea_bench.core.clock import VirtualClock
from dea_bench.core.errors import ConfigError
from dea_bench.core.units import PRESSURE_UNITS_PA, TRANSDUCER_UNITS_PA, name_carries_unit, parse_quantity
from dea_bench.protocols.balloon.protocol import load_protocol

ROOT = Path(__file__).resolve().parents[2]

PROTOCOL = """
name = "units"
pressure = "1.37kPa"
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
steps = ["0kV", "1kV"]
"""


def _problems(path: Path, loader) -> list[str]:
    with pytest.raises(ConfigError) as info:
        loader(path)
    return info.value.problems


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ('radius = "16mm"', "radius = 16", "specimen.radius"),
        ('modulus = "0.8MPa"', "modulus = 0.8", "specimen.modulus"),
        ('pressure = "1.37kPa"', "pressure = 1370", "pressure"),
        ('steps = ["0kV", "1kV"]', 'steps = ["0kV", 1000]', "voltage.steps.1"),
    ],
)
def test_a_bare_number_in_a_protocol_is_refused_naming_the_field_with_an_example(tmp_path, old, new, field):
    path = tmp_path / "p.toml"
    path.write_text(PROTOCOL.replace(old, new))
    problems = _problems(path, load_protocol)
    assert len(problems) == 1
    assert problems[0].startswith(f"{path}: {field} = ") and "bare number has no unit" in problems[0]
    assert "e.g." in problems[0]


def test_zero_and_dimensionless_fields_stay_bare_in_a_protocol(tmp_path):
    path = tmp_path / "p.toml"
    text = PROTOCOL.replace('steps = ["0kV", "1kV"]', 'steps = [0, "1kV"]\nrepeats = 2')
    path.write_text(text + '[tolerances]\nwarn_rel = "5%"\nabort_rel = 0.2\n')
    protocol = load_protocol(path)
    assert protocol.spec.voltage.sequence_v() == [0.0, 1000.0, 0.0, 1000.0]
    assert protocol.spec.tolerances.warn_rel == pytest.approx(0.05)


def test_a_bench_field_whose_name_carries_its_unit_takes_a_bare_number(tmp_path):
    path = tmp_path / "b.toml"
    path.write_text("[pressure_head]\nmax_pressure_pa = 2000\nsettle_time_s = 3\n[simulation]\n")
    head = load_bench(path).pressure_head
    assert (head.max_pressure_pa, head.settle_time_s) == (2000.0, 3.0)


def test_a_bare_number_in_a_simulation_fault_is_refused(tmp_path):
    path = tmp_path / "b.toml"
    path.write_text('[simulation]\n[[simulation.faults]]\nkind = "breakdown"\nat_voltage = 2500\n')
    (problem,) = _problems(path, load_bench)
    assert "simulation.faults.0.at_voltage = 2500" in problem and '"3kV"' in problem


def test_python_construction_takes_si_floats():
    # Inside (and from Python) every number is SI; only the file loaders ask for units.
    assert TransducerConfig(timeout_s=1.5).timeout_s == 1.5
    assert parse_quantity(0.016, "m", bare=True) == 0.016


@pytest.mark.parametrize(
    ("name", "unit", "carries"),
    [
        ("timeout_s", "s", True),
        ("max_pressure_pa", "Pa", True),
        ("--metres-per-pixel", "m", True),
        ("radius", "m", False),
        ("dwell", "s", False),
        ("max_output_v", "Pa", False),
    ],
)
def test_name_carries_unit(name, unit, carries):
    assert name_carries_unit(name, unit) is carries


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (
            ["predict", "--radius", "16mm", "--thickness", "100um", "--modulus", "0.8", "--pressure", "1.37kPa"],
            "--modulus",
        ),
        (
            ["predict", "--radius", "16", "--thickness", "100um", "--modulus", "0.8MPa", "--pressure", "1.37kPa"],
            "--radius",
        ),
        (
            ["predict", "--radius", "16mm", "--thickness", "100um", "--modulus", "0.8MPa", "--pressure", "1370"],
            "--pressure",
        ),
        (
            ["predict", "--radius", "16mm", "--thickness", "100um", "--modulus", "0.8MPa", "--pressure", "1.37kPa"]
            + ["--voltage", "3000"],
            "--voltage",
        ),
    ],
)
def test_a_bare_number_on_the_command_line_is_one_line_naming_the_flag(capsys, argv, flag):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    (line,) = captured.err.strip().splitlines()
    assert f"{flag} = " in line and "bare number has no unit" in line and "e.g." in line


def test_measure_refuses_a_bare_pipe_radius(tmp_path, capsys):
    frame = tmp_path / "frame.png"
    cv2.imwrite(str(frame), np.zeros((48, 64), np.uint8))
    assert main(["measure", str(frame), "--pipe-radius", "16"]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "--pipe-radius = 16" in line and '"16mm"' in line


def test_a_water_column_on_the_command_line():
    common = ["predict", "--radius", "16mm", "--thickness", "100um", "--modulus", "0.8MPa", "--json"]
    assert main([*common, "--pressure", "139.7mmH2O"]) == 0


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "protocols").glob("*.toml")))
def test_every_shipped_protocol_writes_its_units(name):
    # The shipped files load under the rule they teach (no bare dimensional number).
    from dea_bench.protocols.registry import load_any

    load_any(ROOT / "protocols" / name)


def test_the_transducer_table_is_the_pressure_table():
    assert all(PRESSURE_UNITS_PA[name] == scale for name, scale in TRANSDUCER_UNITS_PA.items())


@pytest.mark.parametrize("unit", sorted(TRANSDUCER_UNITS_PA))
def test_every_transducer_unit_the_bench_file_accepts_works_on_the_simulated_bench(tmp_path, unit):
    path = tmp_path / "bench.toml"
    path.write_text(
        "[amplifier.voltage_monitor]\n[amplifier.current_monitor]\n[meter]\n"
        f'[transducer]\nunit = "{unit}"\n[simulation]\npressure_noise_pa = 0\n'
    )
    clock = VirtualClock()
    with open_bench(load_bench(path), clock) as bench:
        bench.pressure_head.set_pressure_pa(1370.0, clock)
        truth_pa = bench.plant.pressure_pa
        # Five significant digits of the gauge's display, in whatever unit it is set to.
        assert bench.transducer.read_pressure_pa() == pytest.approx(truth_pa, rel=1e-4)
