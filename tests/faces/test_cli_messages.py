"""What the command line says, through `main`: a simulated run's routine homing is not a
warning (issue 25, item 8); a typo in a field name gets "did you mean", and no pydantic
wording or whole dictionary reaches a message (item 9)."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from dea_bench.cli import main

QUICK = """
name = "quick"
pressure = "1.37kPa"
frames_per_step = 1
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
steps = ["0kV"]
dwell = "0.5s"
ramp_rate = "1kV/s"
ramp_step = "500V"
[settling]
settle = "0.5s"
"""


def test_a_simulated_run_homes_its_stage_with_an_info_line_not_a_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, capsys: pytest.CaptureFixture[str]
) -> None:
    protocol = tmp_path / "quick.toml"
    protocol.write_text(QUICK)
    with caplog.at_level(logging.INFO, logger="dea_bench"):
        assert main(["run", str(protocol), "--out", str(tmp_path / "run")]) == 0
    (homing,) = [r for r in caplog.records if "not homed (WR)" in r.getMessage()]
    assert homing.levelname == "INFO"
    assert "WARNING" not in capsys.readouterr().err


# Words of pydantic's that must not reach a user: its messages, its links, its type names.
LIBRARY_WORDS = ("Input should", "pydantic", "validation error", "errors.pydantic.dev", "type=", "Field required")

TYPO_PROTOCOL = """
name = "typo"
presure = "1.37kPa"
frames_per_step = "3"
[specimen]
radus = "16mm"
thickness = "-100um"
modulus = "0.8MPa"
[voltage]
steps = "1kV"
dwel = "0.5s"
[setling]
settle = "0.5s"
"""

TYPO_BENCH = """
[amplifer]
max_output_v = "3kV"
[pressure_head]
mode = "manul"
home_if_neded = true
[camera]
height = "480"
[simulation]
[[simulation.faults]]
kind = "breakdown"
at_voltag = "2kV"
"""


def _problems(capsys: pytest.CaptureFixture[str], argv: list[str]) -> list[str]:
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    for line in lines:
        assert not any(word in line for word in LIBRARY_WORDS), line
        assert "{'" not in line and len(line) < 400, line  # no dictionary printed whole, no value whole
    return lines


def test_a_typo_in_a_protocol_field_gets_did_you_mean_and_the_projects_words(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "typo.toml"
    path.write_text(TYPO_PROTOCOL)
    joined = "\n".join(_problems(capsys, ["check", str(path)]))
    for expected in (
        "presure: unknown field (value '1.37kPa'); did you mean 'pressure'?",
        "specimen.radus: unknown field (value '16mm'); did you mean 'radius'?",
        "voltage.dwel: unknown field (value '0.5s'); did you mean 'dwell'?",
        "setling: unknown table [setling]; did you mean [settling]?",
        "frames_per_step = '3': not a whole number",
        "specimen.thickness = -0.0001 m: must be at least 1e-06 m",
        "voltage.steps = '1kV': not a list (write it in brackets: [...])",
    ):
        assert f"{path}: {expected}" in joined, (expected, joined)


def test_a_typo_in_a_bench_field_gets_did_you_mean_down_to_a_list_of_tables(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    protocol, bench = tmp_path / "quick.toml", tmp_path / "bench.toml"
    protocol.write_text(QUICK)
    bench.write_text(TYPO_BENCH)
    joined = "\n".join(_problems(capsys, ["check", str(protocol), "--bench", str(bench)]))
    for expected in (
        "amplifer: unknown table [amplifer]; did you mean [amplifier]?",
        "pressure_head.mode = 'manul': must be one of 'stage' or 'manual'",
        "pressure_head.home_if_neded: unknown field (value true); did you mean 'home_if_needed'?",
        "camera.height = '480': not a whole number",
        "simulation.faults.0.at_voltag: unknown field (value '2kV'); did you mean 'at_voltage'?",
    ):
        assert f"{bench}: {expected}" in joined, (expected, joined)


def test_a_table_where_a_value_belongs_is_shown_as_toml_and_cut_short(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "table.toml"
    big = ", ".join(f"k{i} = {i}" for i in range(2000))
    path.write_text(QUICK.replace('pressure = "1.37kPa"', f"pressure = {{{big}}}"))
    (line,) = _problems(capsys, ["check", str(path)])
    assert line.startswith(f"dea-bench check: error: {path}: pressure = {{k0 = 0, k1 = 1, ")
    assert len(line) < 300 and "...: not a number with a unit" in line


# From the input fuzz of issue 25 (item 11): the field is named, the line bounded.
DEFAULT = Path(__file__).resolve().parents[2] / "protocols" / "default-sweep.toml"


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        ("x = " + "[" * 1000 + "]" * 1000, "not valid TOML: x (line"),
        ("[metadata]\nnotes = " + "[" * 1000 + "1" + "]" * 1000, "not valid TOML: metadata.notes (line"),
        ("k" * 1_000_000 + " = 1", " (1000008 characters): unknown field (value 1)"),
        (".".join(["k"] * 20_000) + " = 1", "more than 32 tables or lists inside one another"),
    ],
    ids=["nested-1000", "nested-in-a-table", "key-1MB", "dotted-20000"],
)
@pytest.mark.slow
def test_deep_nesting_and_huge_keys_are_one_bounded_line_naming_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: str, expected: str
) -> None:
    path = tmp_path / "fuzz.toml"
    text = DEFAULT.read_text(encoding="utf-8")
    path.write_text(extra + "\n" + text if extra.startswith("x =") else text + "\n" + extra + "\n", encoding="utf-8")
    (line,) = _problems(capsys, ["check", str(path)])
    assert expected in line and len(line) < 300, line


def test_a_gain_that_cannot_reach_max_output_names_gain_v_per_v(tmp_path: Path, capsys) -> None:
    bench = tmp_path / "bench.toml"
    bench.write_text('[amplifier]\nmax_output_v = "3kV"\ngain_v_per_v = 1\n[simulation]\n')
    (line,) = _problems(capsys, ["check", str(DEFAULT), "--bench", str(bench)])
    assert f"{bench}: amplifier.max_output_v = '3kV': max_output_v = 3000 V with gain_v_per_v = 1 needs" in line
    assert "check gain_v_per_v" in line
