"""The two routes to E (a material file from a uniaxial study against the balloon's live
calibration) and a prediction band from an implausibly small uncertainty, through the
command line on short dry runs.

The material files are written by hand with a known E and uncertainty; the simulated
bench's true membrane is the protocol's times `modulus_factor`, so the live fit finds that
and the expected difference in sigmas is computed here from the recorded fit.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import pytest

from dea_bench.cli import main
from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.balloon.report_calibration import routes_lines
from dea_bench.protocols.balloon.rundata import load_run
from dea_bench.protocols.common import UNMEASURED_THICKNESS_TOLERANCE
from dea_bench.protocols.specimen import IMPLAUSIBLE_MODULUS_SHARE, implausible_band_note
from sim_helpers import SMALL_BENCH, quick_protocol

pytestmark = pytest.mark.e2e  # the command line on dry runs (conftest.py: MARKERS)

MATERIAL = """[material]
name = "PDMS by hand"
youngs_modulus = "{modulus}"
youngs_modulus_uncertainty = "{sigma}"
{extra}
source = "uniaxial study t-1 (written by hand for the test)"
"""


def _write(folder: Path, *, modulus: str, sigma: str, extra: str, factor: float, specimen: str = "") -> Path:
    """A material file, a two-step balloon protocol naming it and a bench whose membrane is
    `factor` x as stiff; return the protocol's path."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "m.toml").write_text(MATERIAL.format(modulus=modulus, sigma=sigma, extra=extra), encoding="utf-8")
    text = quick_protocol("routes", '"0kV", "1kV"').replace('modulus = "0.8MPa"', f'material = "m.toml"\n{specimen}')
    (folder / "p.toml").write_text(text, encoding="utf-8")
    (folder / "bench.toml").write_text(
        SMALL_BENCH.replace("seed = 5\n", f"seed = 5\nmodulus_factor = {factor}\n", 1), encoding="utf-8"
    )
    return folder / "p.toml"


def _run_and_report(protocol: Path, capsys: Any) -> tuple[str, dict[str, Any]]:
    run_dir = protocol.parent / "run"
    assert main(["run", str(protocol), "--bench", str(protocol.parent / "bench.toml"), "--out", str(run_dir)]) in (0, 3)
    capsys.readouterr()
    assert main(["report", str(run_dir), "--profiles", "0"]) == 0
    info = json.loads((run_dir / "run.json").read_text(encoding="utf-8"))
    return capsys.readouterr().out, info


def _route(out: str) -> str:
    return next(line for line in out.splitlines() if line.startswith("two routes to E"))


@pytest.mark.parametrize(("factor", "verdict"), [(1.2, "they disagree (beyond 2 sigma)"), (1.0, "they agree")])
def test_the_report_compares_the_live_fit_with_the_material_in_combined_sigmas(
    tmp_path: Path, capsys: Any, factor: float, verdict: str
) -> None:
    protocol = _write(
        tmp_path,
        modulus="0.800MPa",
        sigma="20kPa",
        extra='thickness = "100um"\nthickness_tolerance = "1.0%"',
        factor=factor,
    )
    out, info = _run_and_report(protocol, capsys)
    line = _route(out)
    fit = info["specimen_fit"][0]
    assert fit["modulus_pa"] == pytest.approx(0.8e6 * factor, rel=0.01)  # the premise: the fit finds the truth
    combined_pa = math.hypot(fit["modulus_sigma_pa"], 20e3)
    z = (fit["modulus_pa"] - 0.8e6) / combined_pa
    assert f"{fit['modulus_pa'] / 1e6:.4g} MPa ± {fit['modulus_sigma_pa'] / 1e3:.2g} kPa" in line
    assert "against the material file's 0.8 MPa ± 20 kPa" in line
    assert f"{z:+.2f} x the combined sigma {combined_pa / 1e3:.2g} kPa: {verdict}" in line
    assert (abs(z) > 2.0) == (factor != 1.0)  # 1.2: ~8 sigma apart; 1.0: within noise
    # One film, one thickness: what the ratio of the two routes says of it (fit at 0 V).
    assert "both assumed t = 100 um" in line
    assert f"the ratio strip / balloon {0.8e6 / fit['modulus_pa']:.3f} is 1 + d" in line


def test_routes_of_two_films_say_which_thickness_each_assumed(tmp_path: Path, capsys: Any) -> None:
    protocol = _write(
        tmp_path,
        modulus="0.790MPa",
        sigma="79kPa",
        extra='thickness = ["80um", "120um"]\nthickness_tolerance = "5.0%"',
        factor=1.0,
    )
    out, _ = _run_and_report(protocol, capsys)
    line = _route(out)
    assert "the live fit assumed this membrane's 100 um, the material its strips' 80/120 um: two films" in line
    assert "ratio strip / balloon" not in line  # two films: their ratio says nothing of one thickness
    # A run on a typed modulus has one route only.
    data = load_run(tmp_path / "run")
    data.info["specimen"] = {**data.info["specimen"], "modulus_source": "protocol file"}
    assert routes_lines(data) == []


def _note(tmp_path: Path, capsys: Any, **fields: str) -> str | None:
    protocol = _write(tmp_path, factor=1.0, **fields)  # type: ignore[arg-type]
    assert main(["check", str(protocol), "--bench", str(tmp_path / "bench.toml")]) == 0  # a note, not a refusal
    lines = [line for line in capsys.readouterr().out.splitlines() if "implausibly narrow" in line]
    assert len(lines) <= 1
    return lines[0] if lines else None


def test_check_notes_a_band_from_a_modulus_known_better_than_its_thickness(tmp_path: Path, capsys: Any) -> None:
    # Issue 24's material: E to 0.013 % from strips never measured for thickness (the file states none).
    note = _note(tmp_path / "a", capsys, modulus="0.7903MPa", sigma="0.1kPa", extra="")
    assert note is not None and "a modulus known to 0.013 %" in note and "the 5 % uncertainty" in note
    assert "states no thickness tolerance" in note
    # The same E with the thickness carried (2 x 5 %): plausible.
    assert _note(tmp_path / "b", capsys, modulus="0.790MPa", sigma="79kPa", extra='thickness_tolerance = "5%"') is None
    # Strips measured to 0.1 %: a 0.05 % modulus is possible, 0.04 % is not.
    measured = 'thickness_tolerance = "0.1%"'
    assert _note(tmp_path / "c", capsys, modulus="0.8000MPa", sigma="0.4kPa", extra=measured) is None
    assert _note(tmp_path / "d", capsys, modulus="0.8000MPa", sigma="0.32kPa", extra=measured) is not None


def test_the_threshold_is_half_the_thickness_tolerance_e_rests_on() -> None:
    share = IMPLAUSIBLE_MODULUS_SHARE
    assert share == 0.5
    # A typed modulus rests on this membrane's thickness, or an unmeasured film's 5 %.
    assert implausible_band_note(0.5 * 0.02, 0.02, False) is None
    assert implausible_band_note(0.49 * 0.02, 0.02, False) is not None
    assert implausible_band_note(0.49 * UNMEASURED_THICKNESS_TOLERANCE, 0.0, False) is not None
    assert implausible_band_note(0.5 * UNMEASURED_THICKNESS_TOLERANCE, 0.0, False) is None
    # A band from the thickness alone takes E as exact.
    exact = implausible_band_note(0.0, 0.05, False)
    assert exact is not None and "the modulus as exact" in exact
    # A material's E rests on its strips' thickness, not on this membrane's.
    assert implausible_band_note(0.02, 0.001, True, 0.05) is not None
    assert implausible_band_note(0.02, 0.5, True, 0.01) is None
    assert implausible_band_note(0.0, 0.0, True, 0.05) is None  # no band, nothing to judge


def test_the_report_says_the_band_is_implausibly_narrow(tmp_path: Path, capsys: Any) -> None:
    # The material says 0.013 %; the true membrane is 5 % stiffer: every step leaves the band.
    protocol = _write(tmp_path, modulus="0.7903MPa", sigma="0.1kPa", extra="", factor=1.05)
    out, info = _run_and_report(protocol, capsys)
    assert any("implausibly narrow" in n for n in info["specimen"]["notes"])  # run.json keeps the check's note
    line = next(line for line in out.splitlines() if line.startswith("the prediction band is implausibly narrow"))
    outside = re.search(r"\((\d+) of (\d+) measured steps warned outside_band\)", line)
    assert outside is not None and outside.groups() == ("2", "2")
    assert load_protocol(protocol).notes() == info["specimen"]["notes"]
