"""The uniaxial study file: the shipped paper protocol, expansion into steps, every error named."""

from __future__ import annotations

from pathlib import Path

import pytest

from dea_bench.core.errors import ConfigError
from dea_bench.protocols.registry import declared_kind
from dea_bench.protocols.uniaxial.protocol import load_uniaxial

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
