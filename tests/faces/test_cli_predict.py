"""`dea-bench predict`: JSON keys, the table, exit codes and one-line errors."""

import json

import pytest

from dea_bench.cli import main
from dea_bench.model import DEFAULT_MODEL, Membrane, predict

WORKED_ARGS = ["predict", "--radius", "16mm", "--thickness", "100um", "--modulus", "0.8MPa", "--pressure", "1.37kPa"]


def _run(capsys, argv):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_json_has_the_documented_keys_and_the_library_numbers(capsys):
    code, out, err = _run(capsys, [*WORKED_ARGS, "--voltage", "3kV", "--model", "ritz-maxwell", "--json"])
    assert code == 0 and err == ""
    data = json.loads(out)
    for key in ("model", "apex_deflection_m", "pole_thickness_strain", "status", "warnings"):
        assert key in data
    assert "radius_m" not in data
    expected = predict(Membrane(0.016, 100e-6, 0.8e6), 1370.0, 3000.0, model="ritz-maxwell")
    assert data["model"] == "ritz-maxwell"
    assert data["apex_deflection_m"] == pytest.approx(expected.apex_deflection_m, rel=1e-15)
    assert data["field_true_v_per_m"] == pytest.approx(expected.field_true_v_per_m, rel=1e-15)
    assert data["status"] == expected.status and isinstance(data["warnings"], list)


def test_json_profile_arrays_and_si_numbers_with_units(capsys):
    argv = [
        "predict",
        "--radius",
        "0.016m",
        "--thickness",
        "1e-4m",
        "--modulus",
        "8e5Pa",
        "--pressure",
        "1370Pa",
        "--profile",
        "7",
        "--json",
        "--model",
        "paper",
    ]
    code, out, _ = _run(capsys, argv)
    data = json.loads(out)
    assert code == 0
    assert len(data["radius_m"]) == len(data["deflection_m"]) == 7
    assert data["deflection_m"][0] == data["apex_deflection_m"] and data["deflection_m"][-1] == 0.0
    assert data["apex_deflection_eq21_m"] < data["apex_deflection_m"]  # bending stiffens a little


def test_default_model_is_the_registry_default(capsys):
    code, out, _ = _run(capsys, [*WORKED_ARGS, "--json"])
    assert code == 0 and json.loads(out)["model"] == DEFAULT_MODEL


def test_human_table_shows_status_deflection_and_warnings(capsys):
    code, out, _ = _run(capsys, [*WORKED_ARGS, "--voltage", "3kV", "--model", "paper"])
    assert code == 0  # a prediction was made; the status says it is not usable
    assert "outside_validity" in out and "apex deflection" in out and "mm" in out
    assert "warning:" in out and "Eqs. 24-28" in out


@pytest.mark.parametrize(
    ("change", "flag", "value"),
    [
        (["--radius", "16kPa"], "--radius", "16kPa"),
        (["--pressure", "-1kPa"], "--pressure", "-1kPa"),
        (["--model", "nope"], "--model", "nope"),
        (["--thickness", "0um"], "--thickness", "0um"),
        (["--voltage", "3 parsecs"], "--voltage", "3 parsecs"),
        (["--poisson", "0.7"], "--poisson", "0.7"),
        (["--tolerance", "200%"], "--tolerance", "200%"),
        (["--profile", "1"], "--profile", "1"),
        (["--profile", "ten"], "--profile", "ten"),
    ],
)
def test_bad_values_exit_2_with_one_line_naming_flag_and_value(capsys, change, flag, value):
    argv = list(WORKED_ARGS)
    if change[0] in argv:
        argv[argv.index(change[0]) + 1] = change[1]
    else:
        argv += change
    code, out, err = _run(capsys, argv)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert flag in lines[0] and value in lines[0]


def test_missing_required_flag_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["predict", "--radius", "16mm"])
    assert stop.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_an_absurd_pressure_is_a_usage_error_naming_the_flag(capsys):
    # No bench makes 1e300 Pa (the Ritz closed forms would overflow): refused by name.
    argv = list(WORKED_ARGS) + ["--model", "ritz-maxwell"]
    argv[argv.index("--pressure") + 1] = "1e300Pa"
    code, out, err = _run(capsys, argv)
    assert code == 2 and out == "" and "--pressure" in err and "1e300Pa" in err


def test_a_pressure_beyond_the_limit_pressure_is_a_status_for_the_default_model(capsys):
    # The large-strain model knows no equilibrium exists there: a prediction with a status.
    argv = list(WORKED_ARGS) + ["--json"]
    argv[argv.index("--pressure") + 1] = "50kPa"
    code, out, _ = _run(capsys, argv)
    result = json.loads(out)
    assert code == 0
    assert result["status"] == "beyond_limit_pressure" and result["apex_deflection_m"] is None
    assert 0 < result["limit_pressure_pa"] < 50e3


def test_poisson_with_the_incompressible_model_warns_which_value_is_used(capsys):
    code, out, _ = _run(capsys, [*WORKED_ARGS, "--poisson", "0.3"])
    assert code == 0
    assert "warning: the neo-Hookean model is incompressible: it uses nu = 0.5" in out
    code, out, _ = _run(capsys, [*WORKED_ARGS, "--poisson", "0.3", "--model", "hencky"])
    assert code == 0 and "incompressible" not in out  # the linear model uses nu = 0.3


def test_calibrate_fits_the_modulus_and_predicts_with_it(capsys):
    from dea_bench.model import calibrate_modulus

    code, out, err = _run(capsys, [*WORKED_ARGS, "--calibrate", "0kV=7.84mm+-0.02mm", "--voltage", "3kV", "--json"])
    assert code == 0 and err == ""
    data = json.loads(out)
    fit = calibrate_modulus(Membrane(0.016, 100e-6, 0.8e6), 1370.0, 0.0, 7.84e-3, apex_sigma_m=0.02e-3)
    assert data["calibrated_modulus_pa"] == pytest.approx(fit.modulus_pa, rel=1e-12)
    assert data["calibrated_modulus_sigma_pa"] == pytest.approx(fit.modulus_sigma_pa, rel=1e-12)
    assert data["apex_deflection_m"] == pytest.approx(fit.predict(1370.0, 3000.0).apex_deflection_m, rel=1e-12)
    code, out, _ = _run(capsys, [*WORKED_ARGS, "--calibrate", "0kV=7.84mm", "--voltage", "3kV"])
    assert code == 0 and out.startswith("calibrated modulus") and "nominal 0.8 MPa" in out


@pytest.mark.parametrize(
    ("value", "fragment"),
    [("7.84mm", "VOLTAGE=APEX"), ("0kV=30mm", "beyond what any modulus gives"), ("0kV=abc", "--calibrate")],
)
def test_bad_calibration_points_are_one_line_errors(capsys, value, fragment):
    code, out, err = _run(capsys, [*WORKED_ARGS, "--calibrate", value])
    assert code == 2 and out == "" and fragment in err and len(err.strip().splitlines()) == 1


def test_water_column_flag_lowers_the_apex_and_linear_models_refuse_it(capsys):
    code, out, _ = _run(capsys, [*WORKED_ARGS, "--water-column", "--json"])
    assert code == 0
    wet = predict(Membrane(0.016, 100e-6, 0.8e6), 1370.0, water_column=True)
    assert json.loads(out)["apex_deflection_m"] == pytest.approx(wet.apex_deflection_m, rel=1e-12)
    code, out, err = _run(capsys, [*WORKED_ARGS, "--water-column", "--model", "paper"])
    assert code == 2 and "--water-column" in err and len(err.strip().splitlines()) == 1
