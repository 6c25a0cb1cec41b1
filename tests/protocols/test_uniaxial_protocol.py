"""The uniaxial study file: the shipped paper protocol, expansion into steps, every error named."""

from __future__ import annotations

from pathlib import Path

import pytest

from dea_bench.core.errors import ConfigError
from dea_bench.protocols.registry import declared_kind
from dea_bench.protocols.uniaxial.kind import format_plan
from dea_bench.protocols.uniaxial.protocol import DEFAULT_THICKNESS_TOLERANCE, load_uniaxial

PAPER = Path(__file__).resolve().parents[2] / "protocols" / "paper-fig2-uniaxial.toml"

MINIMAL = """
kind = "uniaxial"
name = "mini"
[[samples]]
thickness = "100um"
[voltage]
steps = ["0kV", "1kV", "2kV"]
dwell = "1s"
"""


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_paper_protocol_is_the_papers_study() -> None:
    protocol = load_uniaxial(PAPER)
    samples = protocol.samples()
    thicknesses_um = sorted({round(s.thickness_m * 1e6, 6) for s in samples})
    assert thicknesses_um == [80.0, 100.0, 120.0]
    assert len(samples) == 9 and len({s.sample_id for s in samples}) == 9
    voltages = protocol.spec.voltage.sequence_v()
    assert voltages[0] == 0.0 and max(voltages) == 3000.0
    assert len(protocol.steps()) == len(samples) * len(voltages)
    assert protocol.max_field_problems(max_output_v=3000.0) == []
    assert declared_kind(PAPER) == "uniaxial"


def test_steps_expand_counts_repeats_and_off_reference(tmp_path: Path) -> None:
    text = MINIMAL.replace('thickness = "100um"', 'thickness = "100um"\nid = "s"\ncount = 2\nrepeats = 2')
    protocol = load_uniaxial(
        _write(tmp_path, text.replace('name = "mini"', 'name = "mini"\noff_reference = "sweep-start"'))
    )
    steps = protocol.steps()
    assert [s.sample.sample_id for s in steps[::3]] == ["s-1", "s-1", "s-2", "s-2"]
    assert [s.repeat for s in steps[:6]] == [0, 0, 0, 1, 1, 1]
    # sweep-start: the off state is measured once per sweep, at its first step.
    assert [s.measure_off for s in steps[:3]] == [True, False, False]
    # A dwell per measured state (the 0 V step has an off and an on one), ramps at the
    # default 500 V/s up, and a ramp down from 2 kV after each sweep.
    # Each strip also settles a dwell before its unloaded frames and after its weight.
    sweep_s = (1 + 1) + (1000 / 500 + 1) + (1000 / 500 + 1) + 2000 / 500
    assert protocol.estimated_duration_s() == pytest.approx(4 * sweep_s + 2 * 2 * 1)


def test_each_bad_field_is_named_with_its_value(tmp_path: Path) -> None:
    text = MINIMAL.replace('thickness = "100um"', 'thickness = "100 parsec"') + '\n[load]\ncolour = "red"\n'
    with pytest.raises(ConfigError) as info:
        load_uniaxial(_write(tmp_path, text))
    problems = info.value.problems
    joined = "\n".join(problems)
    assert "samples.0.thickness = '100 parsec'" in joined
    assert "load.colour: unknown field" in joined
    with pytest.raises(ConfigError, match="load = .*give mass or prestretch, not both"):
        load_uniaxial(_write(tmp_path, MINIMAL + '\n[load]\nmass = "5g"\nprestretch = 1.2\n'))
    assert all(line.startswith(str(tmp_path / "study.toml")) for line in problems)


def test_kind_is_required_and_must_be_uniaxial(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="kind"):
        load_uniaxial(_write(tmp_path, MINIMAL.replace('kind = "uniaxial"', 'kind = "balloon"')))
    assert declared_kind(_write(tmp_path, MINIMAL.replace('kind = "uniaxial"\n', ""))) == "balloon"


def test_duplicate_ids_and_zero_only_voltages_are_refused(tmp_path: Path) -> None:
    text = (
        MINIMAL.replace('thickness = "100um"', 'thickness = "100um"\nid = "a"')
        + '\n[[samples]]\nthickness = "80um"\nid = "a"\n'
    )
    with pytest.raises(ConfigError, match="repeated: a"):
        load_uniaxial(_write(tmp_path, text))
    with pytest.raises(ConfigError, match="above 0 V"):
        load_uniaxial(_write(tmp_path, MINIMAL.replace('["0kV", "1kV", "2kV"]', '["0kV"]')))


def test_field_limit_counts_the_load_thinning(tmp_path: Path) -> None:
    # 2 kV on 100 um is 20 V/um; a 1.44 prestretch thins the strip to 100/1.2 um: 24 V/um.
    text = MINIMAL + '\n[load]\nprestretch = 1.44\n[safety]\nmax_field = "22V/um"\n'
    protocol = load_uniaxial(_write(tmp_path, text))
    problems = protocol.max_field_problems(max_output_v=1500.0)
    assert any("24.0 V/um" in p and "max_field" in p for p in problems)
    assert any("max_output_v" in p for p in problems)
    assert load_uniaxial(_write(tmp_path, MINIMAL + '\n[safety]\nmax_field = "22V/um"\n')).max_field_problems() == []


def test_material_path_is_relative_to_the_protocol(tmp_path: Path) -> None:
    protocol = load_uniaxial(_write(tmp_path, MINIMAL + 'material = "out/pdms.toml"\n'.replace("material", "#")))
    assert protocol.material_path == tmp_path / "material.toml"
    text = MINIMAL.replace('name = "mini"', 'name = "mini"\nmaterial = "out/pdms.toml"')
    assert load_uniaxial(_write(tmp_path, text)).material_path == tmp_path / "out" / "pdms.toml"


def test_each_strip_has_a_thickness_uncertainty_its_own_or_the_studys(tmp_path: Path) -> None:
    text = MINIMAL.replace('name = "mini"', 'name = "mini"\nthickness_tolerance = "3%"') + (
        '\n[[samples]]\nthickness = "80um"\nid = "rel"\nthickness_tolerance = 0.1\n'
        '\n[[samples]]\nthickness = "120um"\nid = "measured"\nthickness_uncertainty = "2.4um"\n'
    )
    samples = {s.sample_id: s for s in load_uniaxial(_write(tmp_path, text)).samples()}
    assert samples["t100um"].thickness_uncertainty_m == pytest.approx(3e-6)  # the study's 3 %
    assert samples["rel"].thickness_uncertainty_m == pytest.approx(8e-6)
    assert samples["measured"].thickness_uncertainty_m == pytest.approx(2.4e-6)
    assert samples["measured"].thickness_tolerance == pytest.approx(0.02)
    # No tolerance anywhere: the default, 5 % of t0.
    default = load_uniaxial(_write(tmp_path, MINIMAL)).samples()[0]
    assert default.thickness_tolerance == pytest.approx(DEFAULT_THICKNESS_TOLERANCE) == 0.05
    record = load_uniaxial(_write(tmp_path, MINIMAL)).specimen_json()["samples"][0]
    assert record["thickness_uncertainty_m"] == pytest.approx(5e-6)


def test_the_paper_study_states_its_thickness_tolerance() -> None:
    protocol = load_uniaxial(PAPER)
    assert "\nthickness_tolerance = " in protocol.text  # stated in the file, not left to the default
    assert all(s.thickness_tolerance == pytest.approx(protocol.spec.thickness_tolerance) for s in protocol.samples())
    assert protocol.spec.thickness_tolerance == pytest.approx(0.05)
    assert "t80um-1: t0 = 80 +- 4 um (5 %, 1 sigma)" in format_plan(protocol)  # what `check` prints


@pytest.mark.parametrize(
    ("insert", "expected"),
    [
        (
            'thickness_tolerance = "5um"',
            "thickness_tolerance = '5um': '5um' is a length; thickness_tolerance is relative",
        ),
        ('thickness_tolerance = "60%"', "thickness_tolerance = '60%': must be at most 0.5"),
        ("thickness_tolerance = -0.01", "thickness_tolerance = -0.01: must be at least 0"),
        ('thickness_uncertainty = "3"', "thickness_uncertainty = '3': a bare number has no unit"),
        ('thickness_uncertainty = "3kV"', "thickness_uncertainty = '3kV': unit 'kV' is not one of"),
        ('thickness_uncertainty = "60um"', "thickness_uncertainty 60 um is more than half the thickness 100 um"),
        ('thickness_uncertainty = "2um"\nthickness_tolerance = 0.02', "not both"),
    ],
)
def test_a_bad_thickness_uncertainty_is_named_with_its_value(tmp_path: Path, insert: str, expected: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_uniaxial(_write(tmp_path, MINIMAL.replace('thickness = "100um"', f'thickness = "100um"\n{insert}')))
    joined = "\n".join(info.value.problems)
    assert joined.startswith(f"{tmp_path / 'study.toml'}: samples.0") and expected in joined, joined
    with pytest.raises(ConfigError, match="thickness_tolerance = '5um': '5um' is a length"):
        load_uniaxial(_write(tmp_path, MINIMAL.replace('name = "mini"', 'name = "mini"\nthickness_tolerance = "5um"')))
