"""`dea-bench fit-modulus`: unit-suffixed columns, both strain sources, bad files."""

import json

import numpy as np
import pytest

from dea_bench.cli import main
from dea_bench.core.constants import VACUUM_PERMITTIVITY_F_PER_M

EPS = 2.72 * VACUUM_PERMITTIVITY_F_PER_M
TRUE_E_PA = 1.1e6


def _points():
    rng = np.random.default_rng(11)
    voltage_v = np.tile(np.linspace(500.0, 3000.0, 6), 2)
    thickness_m = np.repeat([80e-6, 120e-6], 6)
    strain = EPS / TRUE_E_PA * (voltage_v / thickness_m) ** 2
    return voltage_v, thickness_m, strain * (1 + rng.normal(0, 0.03, strain.shape))


def _run(capsys, argv):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_fit_from_strain_column_with_unit_suffixes(tmp_path, capsys):
    voltage_v, thickness_m, strain = _points()
    path = tmp_path / "uniaxial.csv"
    lines = ["# sample A", "sample,voltage_kv,thickness_um,thickness_strain"]
    lines += [f"A,{v / 1e3},{t * 1e6},{s}" for v, t, s in zip(voltage_v, thickness_m, strain)]
    path.write_text("\n".join(lines) + "\n")
    code, out, err = _run(capsys, ["fit-modulus", str(path), "--json"])
    assert code == 0 and err == ""
    data = json.loads(out)
    assert data["n_points"] == len(voltage_v)
    assert abs(data["youngs_modulus_pa"] - TRUE_E_PA) < 4 * data["standard_error_pa"]
    assert 0 < data["standard_error_pa"] < 0.1 * TRUE_E_PA


def test_fit_from_electrode_widths_matches_the_strain_fit(tmp_path, capsys):
    voltage_v, thickness_m, strain = _points()
    by_strain = tmp_path / "strain.csv"
    by_strain.write_text(
        "voltage_v,thickness_m,thickness_strain\n"
        + "".join(f"{v},{t},{s}\n" for v, t, s in zip(voltage_v, thickness_m, strain))
    )
    by_widths = tmp_path / "widths.csv"
    area_stretch = 1 / (1 - strain)  # volume conserved: l1 l2 grows as t shrinks
    rows = [
        f"{v},{t * 1e3},20,30,{20 * a**0.3},{30 * a**0.7}\n" for v, t, a in zip(voltage_v, thickness_m, area_stretch)
    ]
    by_widths.write_text("voltage_v,thickness_mm,l1_off_mm,l2_off_mm,l1_on_mm,l2_on_mm\n" + "".join(rows))
    _, out_strain, _ = _run(capsys, ["fit-modulus", str(by_strain), "--json"])
    code, out_widths, _ = _run(capsys, ["fit-modulus", str(by_widths), "--json"])
    assert code == 0
    a, b = json.loads(out_strain), json.loads(out_widths)
    assert b["youngs_modulus_pa"] == pytest.approx(a["youngs_modulus_pa"], rel=1e-9)
    assert "Eq. 2" in b["strain_from"]


def test_human_output(tmp_path, capsys):
    path = tmp_path / "u.csv"
    path.write_text("voltage_v,thickness_um,thickness_strain\n1000,100,0.0028\n2000,100,0.0115\n3000,100,0.0262\n")
    code, out, _ = _run(capsys, ["fit-modulus", str(path)])
    assert code == 0 and "Young's modulus" in out and "MPa" in out


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        ("voltage_v,thickness_um,thickness_strain\n1000,100,0.01\n2000,abc,0.04\n", ["row 3", "thickness_um", "'abc'"]),
        ("voltage_v,thickness_um,thickness_strain\n1000,100,0.01\n-2000,100,0.04\n", ["row 3", "voltage_v", "'-2000'"]),
        ("voltage_v,thickness_um,thickness_strain\n1000,100,0.01\n2000,100\n", ["row 3", "2 cells"]),
        ("voltage_v,thickness_strain\n1000,0.01\n2000,0.04\n", ["row 1", "no thickness column"]),
        ("voltage_v,thickness_um,l1_off_mm\n1000,100,20\n2000,100,20\n", ["row 1", "l2_off_mm"]),
        ("voltage_v,thickness_um,thickness_strain\n1000,100,0.01\n", ["at least two data rows"]),
    ],
)
def test_bad_files_exit_2_naming_file_row_and_column(tmp_path, capsys, content, expected):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    code, out, err = _run(capsys, ["fit-modulus", str(path)])
    assert code == 2 and out == ""
    assert str(path) in err
    for text in expected:
        assert text in err


def test_missing_file_exits_2(tmp_path, capsys):
    # Checked while the command line is parsed (argparse exits 2 with one line).
    with pytest.raises(SystemExit) as stop:
        main(["fit-modulus", str(tmp_path / "none.csv")])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and "does not exist" in err and err.count("\n") == 1
