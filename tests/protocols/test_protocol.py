"""Protocol files: validation that names file, field and value, and the expanded steps."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from dea_bench.core.errors import ConfigError
from dea_bench.core.units import parse_quantity
from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.common import DEFAULT_BREAKDOWN_FIELD_V_PER_M

REPO = Path(__file__).resolve().parents[2]

BASE = """
name = "t"
pressure = "1.37kPa"
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
{voltage}
"""


def write(tmp_path: Path, text: str, name: str = "p.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_units_are_parsed_to_si(tmp_path: Path) -> None:
    protocol = load_protocol(
        write(tmp_path, BASE.format(voltage='steps = ["0kV", "1.5kV", "2500V"]\nramp_rate = "1kV/s"\ndwell = "500ms"'))
    )
    steps = protocol.steps()
    assert [s.voltage_v for s in steps] == [0.0, 1500.0, 2500.0]
    assert {s.radius_m for s in steps} == {0.016}
    assert {s.pressure_pa for s in steps} == {1370.0}
    assert {s.dwell_s for s in steps} == {0.5}
    assert protocol.spec.voltage.ramp_rate == 1000.0
    membrane = protocol.membrane(steps[0].radius_m)
    assert (membrane.thickness_m, membrane.youngs_modulus_pa) == pytest.approx((100e-6, 0.8e6))
    assert protocol.spec.safety.breakdown_field == DEFAULT_BREAKDOWN_FIELD_V_PER_M


def test_range_sweep_up_down_with_repeats(tmp_path: Path) -> None:
    text = BASE.format(voltage='start = "0kV"\nstop = "1kV"\nstep = "0.25kV"\nsweep = "up-down"\nrepeats = 2')
    voltages = [s.voltage_v for s in load_protocol(write(tmp_path, text)).steps()]
    one = [0.0, 250.0, 500.0, 750.0, 1000.0, 750.0, 500.0, 250.0, 0.0]
    assert voltages == one + one
    assert [s.index for s in load_protocol(write(tmp_path, text)).steps()] == list(range(len(voltages)))


def test_tenth_kv_steps_are_exact(tmp_path: Path) -> None:
    text = BASE.format(voltage='start = "0kV"\nstop = "3kV"\nstep = "0.1kV"')
    voltages = [s.voltage_v for s in load_protocol(write(tmp_path, text)).steps()]
    assert len(voltages) == 31
    assert voltages == [100.0 * i for i in range(31)]


def test_cases_override_radius_and_pressure(tmp_path: Path) -> None:
    text = (
        BASE.format(voltage='steps = ["0V", "1kV"]')
        + """
[[cases]]
radius = "9mm"
[[cases]]
pressure = "1.17kPa"
label = "low head"
"""
    )
    protocol = load_protocol(write(tmp_path, text))
    cases = protocol.cases()
    assert [c.radius_m for c in cases] == pytest.approx([0.009, 0.016])
    assert [c.pressure_pa for c in cases] == pytest.approx([1370.0, 1170.0])
    assert cases[1].label == "low head"
    steps = protocol.steps()
    assert [(s.case, s.voltage_v) for s in steps] == [(0, 0.0), (0, 1000.0), (1, 0.0), (1, 1000.0)]


def test_every_problem_is_listed_with_file_field_and_value(tmp_path: Path) -> None:
    text = """
name = "bad name!"
frames_per_step = 0
[specimen]
radius = "16 furlongs"
thickness = "-100um"
modulus = "0.8MPa"
colour = "red"
[voltage]
steps = ["1kV"]
ramp_rate = "fast"
[safety]
snap_through_margin = 1.5
"""
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_protocol(path)
    problems = info.value.problems
    joined = "\n".join(problems)
    assert all(p.startswith(str(path)) for p in problems)
    for field, value in [
        ("name", "bad name!"),
        ("frames_per_step", "0"),
        ("specimen.radius", "16 furlongs"),
        ("specimen.thickness", "= -0.0001 m: must be at least 1e-06 m"),  # the value is shown in SI once parsed
        ("specimen.colour", "red"),
        ("voltage.ramp_rate", "fast"),
        ("safety.snap_through_margin", "1.5"),
    ]:
        assert any(field in p and value in p for p in problems), (field, joined)


@pytest.mark.parametrize(
    "voltage, message",
    [
        ('steps = ["1kV"]\nstart = "0kV"', "not both"),
        ('start = "0kV"\nstop = "1kV"', "all of start, stop and step"),
        ('start = "0kV"\nstop = "1kV"\nstep = "0.3kV"', "evenly"),
        ('start = "2kV"\nstop = "1kV"\nstep = "0.5kV"', "must not exceed"),
        ('steps = ["-1kV"]', ">= 0 V"),
        ("steps = []", "at least one"),
        ('steps = ["nan V"]', "steps"),
    ],
)
def test_voltage_forms_are_checked(tmp_path: Path, voltage: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_protocol(write(tmp_path, BASE.format(voltage=voltage)))


def test_a_case_without_pressure_is_refused(tmp_path: Path) -> None:
    text = BASE.format(voltage='steps = ["0V"]').replace('pressure = "1.37kPa"\n', "")
    with pytest.raises(ConfigError, match="no pressure"):
        load_protocol(write(tmp_path, text))


def test_modulus_from_a_material_file_relative_to_the_protocol(tmp_path: Path) -> None:
    (tmp_path / "materials").mkdir()
    (tmp_path / "materials" / "pdms.toml").write_text(
        '[material]\nyoungs_modulus = "0.93MPa"\nyoungs_modulus_uncertainty = "0.05MPa"\nsource = "uniaxial run 7"\n'
    )
    text = BASE.format(voltage='steps = ["0V"]').replace('modulus = "0.8MPa"', 'material = "materials/pdms.toml"')
    sub = tmp_path / "protocols"
    sub.mkdir()
    protocol = load_protocol(write(sub, text.replace("materials/", "../materials/")))
    assert protocol.youngs_modulus_pa == pytest.approx(0.93e6)
    assert protocol.youngs_modulus_uncertainty_pa == pytest.approx(0.05e6)
    assert "uniaxial run 7" in protocol.modulus_source
    assert protocol.membrane(0.016).youngs_modulus_pa == pytest.approx(0.93e6)


def test_a_bad_material_file_names_both_files(tmp_path: Path) -> None:
    (tmp_path / "m.toml").write_text('[material]\nyoungs_modulus = "soft"\n')
    text = BASE.format(voltage='steps = ["0V"]').replace('modulus = "0.8MPa"', 'material = "m.toml"')
    with pytest.raises(ConfigError) as info:
        load_protocol(write(tmp_path, text))
    joined = "\n".join(info.value.problems)
    assert "specimen.material" in joined and "m.toml: material.youngs_modulus = 'soft'" in joined


@pytest.mark.parametrize(
    ("lines", "thickness", "expected"),
    [
        ("", "100um", None),  # an old file: no thickness, nothing to compare
        ('thickness = "100um"\nthickness_tolerance = "5.0%"', "100um", None),
        ('thickness = ["80um", "100um", "120um"]', "100.0um", None),  # one of the strips'
        ('thickness = "80.0um"\nthickness_tolerance = "5.0%"', "100um", "80 um thick strips, stated to 5 %"),
        ('thickness = ["80um", "120um"]', "100um", "80/120 um thick strips;"),
    ],
)
def test_a_material_file_says_the_thickness_its_modulus_assumed(
    tmp_path: Path, lines: str, thickness: str, expected: str | None
) -> None:
    (tmp_path / "m.toml").write_text(f'[material]\nyoungs_modulus = "0.790MPa"\n{lines}\n')
    text = BASE.format(voltage='steps = ["0V"]').replace('modulus = "0.8MPa"', 'material = "m.toml"')
    protocol = load_protocol(write(tmp_path, text.replace('thickness = "100um"', f'thickness = "{thickness}"')))
    notes = protocol.notes()
    if expected is None:
        assert notes == []
    else:
        assert len(notes) == 1 and expected in notes[0], notes
        assert "specimen.material = 'm.toml'" in notes[0] and "[specimen] thickness is 100 um" in notes[0]
    assert protocol.material_thicknesses_m == pytest.approx(
        [parse_quantity(t, "m") for t in re.findall(r'"([0-9.]+um)"', lines)]
    )


def test_a_bad_thickness_in_a_material_file_names_the_file_and_field(tmp_path: Path) -> None:
    (tmp_path / "m.toml").write_text('[material]\nyoungs_modulus = "0.79MPa"\nthickness = "100"\n')
    text = BASE.format(voltage='steps = ["0V"]').replace('modulus = "0.8MPa"', 'material = "m.toml"')
    with pytest.raises(ConfigError) as info:
        load_protocol(write(tmp_path, text))
    joined = "\n".join(info.value.problems)
    assert "specimen.material" in joined and "m.toml: material.thickness.0 = '100': a bare number has no unit" in joined


def test_modulus_and_material_are_exclusive(tmp_path: Path) -> None:
    text = BASE.format(voltage='steps = ["0V"]').replace(
        'modulus = "0.8MPa"', 'modulus = "0.8MPa"\nmaterial = "x.toml"'
    )
    with pytest.raises(ConfigError, match="exactly one of modulus"):
        load_protocol(write(tmp_path, text))


def test_the_shipped_protocols_express_the_papers_experiments() -> None:
    fig5c = load_protocol(REPO / "protocols/paper-fig5c-radius.toml")
    assert sorted(c.radius_m for c in fig5c.cases()) == pytest.approx([9e-3, 12e-3, 16e-3])
    assert {c.pressure_pa for c in fig5c.cases()} == {1370.0}
    assert {s.voltage_v for s in fig5c.steps()} == {0.0}
    fig5d = load_protocol(REPO / "protocols/paper-fig5d-pressure.toml")
    assert sorted(c.pressure_pa for c in fig5d.cases()) == pytest.approx([1170.0, 1270.0, 1370.0])
    assert {c.radius_m for c in fig5d.cases()} == {16e-3}
    fig7 = load_protocol(REPO / "protocols/paper-fig7-voltage-sweep.toml")
    voltages = [s.voltage_v for s in fig7.steps()]
    assert voltages[0] == 0.0 and voltages[-1] == 3000.0 and len(voltages) == 31
    for protocol in (fig5c, fig5d, fig7, load_protocol(REPO / "protocols/default-sweep.toml")):
        specimen = protocol.spec.specimen
        assert (specimen.thickness, protocol.youngs_modulus_pa) == pytest.approx((100e-6, 0.8e6))
        assert (specimen.poisson_ratio, specimen.permittivity_rel) == (0.5, 2.72)


def test_estimated_duration_counts_ramps_dwells_and_settling(tmp_path: Path) -> None:
    text = (
        BASE.format(voltage='steps = ["0V", "1kV"]\nramp_rate = "500V/s"\ndwell = "3s"')
        + '[settling]\nsettle = "10s"\n'
    )
    protocol = load_protocol(write(tmp_path, text))
    # settle 10 + dwell 3 + ramp 2 + dwell 3 + ramp down 2
    assert protocol.estimated_duration_s() == pytest.approx(20.0)
