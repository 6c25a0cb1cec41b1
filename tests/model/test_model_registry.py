"""predict(): validation once, dispatch by name, scalars for scalars, lazy imports."""

import math
import subprocess
import sys

import numpy as np
import pytest

from dea_bench.core.errors import ModelInputError
from dea_bench.model import DEFAULT_MODEL, MODEL_NAMES, Membrane, predict, registry

WORKED = Membrane(radius_m=0.016, thickness_m=100e-6, youngs_modulus_pa=0.80e6)


def test_model_names_and_default():
    assert MODEL_NAMES == ("paper", "ritz-maxwell", "hencky", "neo-hookean", "neo-hookean-full", "auto")
    assert DEFAULT_MODEL in MODEL_NAMES


def test_scalars_in_give_python_scalars_out():
    result = predict(WORKED, 1370.0, 3000.0, model="ritz-maxwell")
    for key in (
        "apex_deflection_m",
        "pole_thickness_strain",
        "field_nominal_v_per_m",
        "field_true_v_per_m",
        "pole_stretch",
    ):
        assert type(getattr(result, key)) is float
    assert type(result.status) is str
    assert result.to_json()["status"] == result.status


@pytest.mark.parametrize("model", ["paper", "ritz-maxwell"])
def test_arrays_broadcast_and_keep_their_shape(model):
    pressures = np.linspace(100.0, 2000.0, 5)
    voltages = np.array([[0.0], [1500.0], [3000.0]])
    result = predict(WORKED, pressures, voltages, model=model)
    assert result.apex_deflection_m.shape == (3, 5)
    assert result.status.shape == (3, 5)
    assert result.apex_deflection_m[2, 4] == pytest.approx(
        predict(WORKED, 2000.0, 3000.0, model=model).apex_deflection_m, rel=1e-14
    )
    one = predict(WORKED, [1370.0], 0.0, model=model)
    assert one.apex_deflection_m.shape == (1,) and one.status.shape == (1,)
    if model == "paper":
        assert np.shape(one.extra["apex_deflection_eq21_m"]) == (1,)


def test_zero_pressure_and_zero_voltage_are_legal():
    result = predict(WORKED, 0.0, 0.0, model="ritz-maxwell")
    assert result.apex_deflection_m == 0.0


@pytest.mark.parametrize(
    ("pressure", "voltage", "match"),
    [
        (-1.0, 0.0, r"pressure_pa must be finite and >= 0, got -1\.0"),
        (math.nan, 0.0, "pressure_pa .* nan"),
        (1370.0, math.inf, "voltage_v .* inf"),
        (1370.0, -3000.0, "voltage_v .* -3000"),
        ([100.0, -5.0, 200.0], 0.0, r"pressure_pa\[1\] = -5\.0"),
        (np.array([100.0, 200.0]), np.array([0.0, np.nan]), r"voltage_v\[1\] = nan"),
        ("1.37kPa", 0.0, "pressure_pa must be real numbers"),
        (True, 0.0, "pressure_pa"),
        ([1.0, 2.0], [1.0, 2.0, 3.0], "do not broadcast"),
        ([], 0.0, "empty"),
    ],
)
def test_bad_loads_name_the_argument_and_value(pressure, voltage, match):
    with pytest.raises(ModelInputError, match=match):
        predict(WORKED, pressure, voltage, model="paper")


@pytest.mark.parametrize(
    ("field", "value"),
    [("radius_m", 0.0), ("thickness_m", -1e-4), ("youngs_modulus_pa", math.nan), ("radius_m", math.inf)],
)
def test_bad_membranes_name_the_field(field, value):
    kwargs = {"radius_m": 0.016, "thickness_m": 1e-4, "youngs_modulus_pa": 0.8e6, field: value}
    with pytest.raises(ModelInputError, match=field):
        Membrane(**kwargs)


def test_membrane_must_be_a_membrane():
    with pytest.raises(ModelInputError, match="membrane"):
        predict({"radius_m": 0.016}, 1370.0)


def test_unknown_model_lists_the_names():
    with pytest.raises(ModelInputError, match="model must be one of paper, ritz-maxwell.*'nope'"):
        predict(WORKED, 1370.0, model="nope")


def test_a_model_whose_module_does_not_exist_gives_a_clear_error(monkeypatch):
    monkeypatch.setitem(registry._MODELS, "future", "dea_bench.model.not_written_yet:predict_future")
    with pytest.raises(ModelInputError, match="'future' is not available yet"):
        predict(WORKED, 1370.0, model="future")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"profile_points": 1}, "at least 2"),
        ({"profile_points": -3}, "profile_points"),
        ({"profile_points": 2.5}, "profile_points"),
        ({"tolerance": 0.0}, "tolerance"),
        ({"tolerance": math.nan}, "tolerance"),
        ({"tolerance": 1.5}, "tolerance"),
    ],
)
def test_bad_options_are_refused(kwargs, match):
    with pytest.raises(ModelInputError, match=match):
        predict(WORKED, 1370.0, model="paper", **kwargs)


def test_profiles_need_scalar_loads():
    with pytest.raises(ModelInputError, match="scalar"):
        predict(WORKED, [1000.0, 1370.0], model="paper", profile_points=10)
    result = predict(WORKED, 1370.0, model="paper", profile_points=10)
    assert result.radius_m.shape == result.deflection_m.shape == (10,)


def test_asking_for_paper_imports_no_other_model_module_and_no_scipy():
    code = (
        "import sys\n"
        "from dea_bench.model import Membrane, predict\n"
        "predict(Membrane(0.016, 1e-4, 8e5), 1370.0, model='paper')\n"
        "print(sorted(m for m in sys.modules if m.startswith('dea_bench.model.') or m == 'scipy'))\n"
    )
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    for absent in ("hencky", "fast", "neo_hookean", "select", "stability", "'scipy'"):
        assert absent not in loaded
    assert "dea_bench.model.ritz" in loaded


def _calls_in(fn) -> int:
    """Count the Python and C function calls one call of `fn` makes (a profile hook, no clock)."""
    calls = 0

    def hook(frame, event, arg):
        nonlocal calls
        calls += event in ("call", "c_call")

    sys.setprofile(hook)
    try:
        fn()
    finally:
        sys.setprofile(None)
    return calls


@pytest.mark.parametrize("model", ["paper", "ritz-maxwell", "neo-hookean"])
def test_a_scalar_prediction_is_a_closed_form_not_a_solve(model):
    """A scalar prediction costs microseconds because it is a closed form or a table look-up:
    ~100 calls today, where a root search, an ODE solve or a spline build is thousands.
    Counted, not timed, so a loaded machine cannot fail it."""
    predict(WORKED, 1370.0, 3000.0, model=model)  # warm the caches (the table loads once)
    assert _calls_in(lambda: predict(WORKED, 1370.0, 3000.0, model=model)) < 400


def test_the_call_counter_sees_a_solve():
    """The bound above can fail: the full shooting solve counts far beyond it."""
    assert _calls_in(lambda: predict(WORKED, 1370.0, 3000.0, model="neo-hookean-full")) > 4000
