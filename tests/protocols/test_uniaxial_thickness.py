"""The thickness in the uniaxial chain, on the shipped simulated bench: E's interval, the
material file that carries it, and the balloon run that uses that file.

benches/simulated.toml's truth is E = 0.8 MPa x 1.05 = 0.84 MPa on strips 0.97 x as thick
as stated. The camera cannot see the thickness, so the fit reads E x 0.97^2 = 0.790 MPa
with a fit error of ~0.01 %: hundreds of sigmas off unless the stated thickness
uncertainty is in the interval. Every run here is a dry run on the virtual clock.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any

import pytest

from dea_bench.bench.config import load_bench
from dea_bench.core.units import parse_quantity
from dea_bench.protocols.balloon.calibration import BAND_SIGMAS
from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.uniaxial.material import read_material
from dea_bench.run.record import read_steps
from dea_bench.session import RunOutcome, check_protocol, execute_run

pytestmark = pytest.mark.e2e  # whole dry runs (conftest.py: MARKERS)

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "protocols" / "paper-fig2-uniaxial.toml"
BENCH = ROOT / "benches" / "simulated.toml"


def _true_modulus_pa() -> float:
    sim = load_bench(BENCH).simulation
    assert sim is not None
    return sim.specimen_youngs_modulus_pa * sim.modulus_factor


def _run(protocol: Path, out: Path, bench: Path = BENCH) -> RunOutcome:
    outcome = execute_run(protocol, bench, out, table=False)
    assert isinstance(outcome, RunOutcome), outcome
    assert outcome.status == "completed", outcome.result
    return outcome


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> tuple[RunOutcome, Path]:
    """The shipped paper study, one strip per thickness and 0.5 kV steps (for time), on the shipped bench."""
    folder = tmp_path_factory.mktemp("study")
    text = (
        PAPER.read_text(encoding="utf-8").replace("count = 3", "count = 1").replace('step = "0.25kV"', 'step = "0.5kV"')
    )
    assert text.count("count = 1") == 3 and '"5%"' in text  # the shipped file's own tolerance is kept
    protocol = folder / "paper-fig2-short.toml"
    protocol.write_text(text.replace('material = "../materials/', 'material = "'), encoding="utf-8")
    return _run(protocol, folder / "run"), folder


def test_the_interval_of_e_holds_the_true_modulus_because_of_the_thickness(study: tuple[RunOutcome, Path]) -> None:
    outcome, _ = study
    fit = outcome.fit
    assert fit is not None
    true_pa = _true_modulus_pa()
    assert true_pa == pytest.approx(0.84e6)
    # The fit alone reads 0.84 x 0.97^2 and is far from the truth in its own terms ...
    assert fit.youngs_modulus_pa == pytest.approx(true_pa * 0.97**2, rel=3e-3)
    assert abs(fit.youngs_modulus_pa - true_pa) > 50 * fit.statistical_uncertainty_pa
    # ... the stated 5 % thickness (10 % on E) is what the interval needs, and it holds the truth.
    assert fit.thickness_uncertainty_pa == pytest.approx(0.10 * fit.youngs_modulus_pa, rel=1e-9)
    assert abs(fit.youngs_modulus_pa - true_pa) < fit.uncertainty_pa
    summary = outcome.report().summary
    low, high = (fit.youngs_modulus_pa - fit.uncertainty_pa) / 1e6, (fit.youngs_modulus_pa + fit.uncertainty_pa) / 1e6
    # Written to the uncertainty's second significant digit (79 kPa: to 1 kPa), read back.
    shown = re.search(r"E = ([0-9.]+)MPa \+- ([0-9.]+)kPa \(([0-9.]+)MPa \.\. ([0-9.]+)MPa", summary)
    assert shown is not None, summary
    e_mpa, sigma_kpa, low_mpa, high_mpa = (float(group) for group in shown.groups())
    assert (e_mpa, low_mpa, high_mpa) == pytest.approx((fit.youngs_modulus_pa / 1e6, low, high), abs=5e-4)
    assert sigma_kpa == pytest.approx(fit.uncertainty_pa / 1e3, abs=0.5) and len(shown.group(2)) == 2
    assert "statistical" in summary and "2 x the strips' 5 % thickness uncertainty" in summary


def test_the_material_file_carries_e_its_uncertainty_and_the_thickness_it_assumed(
    study: tuple[RunOutcome, Path],
) -> None:
    outcome, _ = study
    fit = outcome.fit
    assert fit is not None
    path = outcome.run_dir / "material.toml"
    raw = tomllib.loads(path.read_text(encoding="utf-8"))["material"]
    # Read by a person: the modulus to the uncertainty's digits, the uncertainty to two.
    assert raw["youngs_modulus"] == f"{fit.youngs_modulus_pa / 1e6:.3f}MPa"  # e.g. "0.790MPa"
    assert raw["youngs_modulus_uncertainty"] == f"{fit.uncertainty_pa / 1e3:.0f}kPa"  # e.g. "79kPa"
    assert raw["thickness"] == ["80um", "100um", "120um"] and raw["thickness_tolerance"] == "5.0%"
    # Read back by the unit parser, to the stated digits.
    material = read_material(path)
    assert abs(material.youngs_modulus - fit.youngs_modulus_pa) <= 0.5e3  # "0.790MPa": +-0.0005 MPa
    assert material.youngs_modulus_uncertainty is not None
    assert abs(material.youngs_modulus_uncertainty - fit.uncertainty_pa) <= 0.5e3  # "79kPa": +-0.5 kPa
    assert material.thickness == pytest.approx([80e-6, 100e-6, 120e-6]) and material.thickness_tolerance == 0.05
    assert parse_quantity(raw["youngs_modulus"], "Pa") == material.youngs_modulus


BALLOON = """
name = "balloon-from-the-study"
pressure = "1.37kPa"
frames_per_step = 3
[specimen]
radius = "16mm"
thickness = "{thickness}"
material = "{material}"
[voltage]
start = "0kV"
stop = "3kV"
step = "0.5kV"
dwell = "1s"
ramp_rate = "500V/s"
"""


def _balloon(folder: Path, material: Path, thickness: str = "100um", name: str = "balloon.toml") -> Path:
    path = folder / name
    path.write_text(BALLOON.format(thickness=thickness, material=material), encoding="utf-8")
    return path


def test_a_membrane_of_another_thickness_than_the_study_says_so_at_check(
    study: tuple[RunOutcome, Path], capsys: Any
) -> None:
    from dea_bench.cli import main

    outcome, folder = study
    material = outcome.run_dir / "material.toml"
    same = check_protocol(_balloon(folder, material, "100um", "same.toml"), BENCH)
    assert not any("thickness" in note for note in same.notes)
    other = _balloon(folder, material, "90um", "other.toml")
    assert main(["check", str(other), "--bench", str(BENCH)]) == 0  # a note, not a refusal
    out = capsys.readouterr().out
    note = next(line for line in out.splitlines() if line.startswith("note: specimen.material"))
    assert "80/100/120 um thick strips, stated to 5 %" in note and "thickness is 90 um" in note
    assert load_protocol(other).specimen_json()["notes"] == [note]


def _outside(row: dict[str, Any]) -> bool:
    """Whether the measured apex lies outside the recorded band widened by BAND_SIGMAS of its sigma."""
    measured, sigma = float(row["apex_measured_m"]), float(row["apex_uncertainty_m"] or 0.0)
    low, high = float(row["apex_predicted_low_m"]), float(row["apex_predicted_high_m"])
    return not (low - BAND_SIGMAS * sigma <= measured <= high + BAND_SIGMAS * sigma)


def test_a_balloon_run_on_the_studys_material_warns_only_where_the_apex_leaves_the_band(
    study: tuple[RunOutcome, Path],
) -> None:
    outcome, folder = study
    fit = outcome.fit
    assert fit is not None
    material = outcome.run_dir / "material.toml"
    # The band is the material's uncertainty (the balloon states no modulus_tolerance of its own):
    # 10 % now, not the fit's 0.01 % that made every step warn.
    run = _run(_balloon(folder, material), folder / "balloon-run")
    rows = read_steps(run.run_dir)
    assert len(rows) == 7 and all(row["apex_measured_m"] for row in rows)
    for row in rows:
        low, high = float(row["apex_predicted_low_m"]), float(row["apex_predicted_high_m"])
        assert (high - low) / float(row["apex_predicted_m"]) > 0.05  # E +-10 %: apex ~ E^(-1/3), +-3 %
        assert (row["step_status"] == "warn:outside_band") == _outside(row), row
    # The simulated truth, E x 1.05 on a 0.97 x thinner membrane, stays inside its band.
    assert not any(row["step_status"] == "warn:outside_band" for row in rows)

    # A truth really outside the band warns: the same run on a membrane 60 % stiffer than the file says.
    stiff_bench = folder / "stiff.toml"
    stiff_bench.write_text(
        BENCH.read_text(encoding="utf-8").replace("modulus_factor = 1.05", "modulus_factor = 1.6"), encoding="utf-8"
    )
    stiff = _run(_balloon(folder, material, name="balloon-stiff.toml"), folder / "stiff-run", stiff_bench)
    stiff_rows = read_steps(stiff.run_dir)
    assert all((row["step_status"] == "warn:outside_band") == _outside(row) for row in stiff_rows)
    assert sum(row["step_status"] == "warn:outside_band" for row in stiff_rows) == len(stiff_rows)
    assert math.isfinite(float(stiff_rows[0]["apex_measured_m"]))


@pytest.mark.slow
def test_the_shipped_paper_study_on_the_shipped_bench_holds_the_true_modulus(tmp_path: Path) -> None:
    """The whole paper-fig2-uniaxial.toml (9 strips, 117 steps), as `dea-bench run` runs it."""
    text = PAPER.read_text(encoding="utf-8").replace('material = "../materials/', 'material = "')
    protocol = tmp_path / PAPER.name
    protocol.write_text(text, encoding="utf-8")
    fit = _run(protocol, tmp_path / "run").fit
    assert fit is not None
    assert abs(fit.youngs_modulus_pa - _true_modulus_pa()) < fit.uncertainty_pa
    assert abs(fit.youngs_modulus_pa - _true_modulus_pa()) > 50 * fit.statistical_uncertainty_pa
