import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydantic import BaseModel, ValidationError

from dea_bench.core.units import (
    Length,
    Pressure,
    engineering_unit,
    format_quantity,
    format_uncertainty,
    parse_quantity,
)


@pytest.mark.parametrize(
    ("text", "unit", "expected"),
    [
        ("16mm", "m", 0.016),
        ("100um", "m", 100e-6),
        ("100 µm", "m", 100e-6),
        ("0.8MPa", "Pa", 0.8e6),
        ("1.37kPa", "Pa", 1370.0),
        ("3kV", "V", 3000.0),
        ("2.5e-3m", "m", 2.5e-3),
        ("140mmH2O", "Pa", 140 * 9.80665),
        ("14cmH2O", "Pa", 14 * 98.0665),
        ("10%", "1", 0.1),
        (0, "V", 0.0),
        ("0", "m", 0.0),
        ("500 V/s", "V/s", 500.0),
        ("80 V/um", "V/m", 80e6),
        ("250ms", "s", 0.25),
    ],
)
def test_parse_quantity_converts_to_si(text, unit, expected):
    assert parse_quantity(text, unit) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("text", ["16 kPa", "abc", "3kV/s", "", "1.2.3mm", "nan", "inf mm"])
def test_parse_quantity_rejects_wrong_text_and_names_it(text):
    with pytest.raises(ValueError, match="--radius"):
        parse_quantity(text, "m", name="--radius")


@pytest.mark.parametrize("value", [math.nan, math.inf, True])
def test_parse_quantity_rejects_non_finite_and_bool(value):
    with pytest.raises(ValueError):
        parse_quantity(value, "V")


def test_pydantic_field_types_parse_units_and_report_the_value():
    class Spec(BaseModel):
        radius: Length
        pressure: Pressure

    assert Spec(radius="9mm", pressure="1.17kPa").pressure == pytest.approx(1170.0)
    with pytest.raises(ValidationError, match="12 kV"):
        Spec(radius="12 kV", pressure=1.0)


# ---- writing quantities back (material files): digits that match their uncertainty ----


@pytest.mark.parametrize(
    ("value", "unit", "uncertainty", "expected"),
    [
        (790341.3960142173, "MPa", 79034.1, "0.790MPa"),  # the value down to the uncertainty's 2nd digit
        (790341.3960142173, "MPa", 102.557, "0.79034MPa"),
        (790341.3960142173, "MPa", None, "0.790341MPa"),  # no uncertainty: six significant digits
        (7.999999999999999e-05, "um", None, "80um"),
        (0.00011999999999999998, "um", None, "120um"),
        (97.3e-6, "um", 4.865e-6, "97.3um"),
        (0.05, "%", None, "5%"),
        (1.234e6, "MPa", 0.6e6, "1.23MPa"),  # 0.60 MPa: two digits, to 0.01 MPa
        (1234.0, "kPa", 160.0, "1.23kPa"),
        (1234.0, "Pa", 1600.0, "1200Pa"),  # the uncertainty's place is 100 Pa: no decimals, rounded to it
        (0.0, "MPa", None, "0MPa"),
        (-1e-7, "um", 1e-6, "-0.1um"),
    ],
)
def test_format_quantity_keeps_the_digits_its_uncertainty_justifies(value, unit, uncertainty, expected):
    assert format_quantity(value, unit, uncertainty) == expected


@pytest.mark.parametrize(
    ("uncertainty", "si_unit", "expected"),
    [
        (79034.1, "Pa", "79kPa"),
        (102.55729329792983, "Pa", "100Pa"),
        (67.72599245419043, "Pa", "68Pa"),
        (4e-6, "m", "4.0um"),
        (0.0995, "Pa", "0.10Pa"),  # rounds up a digit: still two significant ones
        (999.6, "Pa", "1.0kPa"),
        (0.0, "Pa", "0Pa"),
    ],
)
def test_format_uncertainty_has_two_significant_digits_and_a_prefix(uncertainty, si_unit, expected):
    assert format_uncertainty(uncertainty, si_unit) == expected


def test_engineering_unit_steps_by_1000_in_ascii():
    assert [engineering_unit(v, "m") for v in (2.0, 2e-3, 80e-6, 3e-9, 1e-12)] == ["m", "mm", "um", "nm", "nm"]
    assert [engineering_unit(v, "Pa") for v in (0.5, 999.0, 1000.0, 0.79e6, 2e9)] == ["Pa", "Pa", "kPa", "kPa", "GPa"]


def test_formatting_refuses_non_finite_values():
    with pytest.raises(ValueError, match="non-finite"):
        format_quantity(math.nan, "MPa")
    with pytest.raises(ValueError, match="uncertainty"):
        format_uncertainty(-1.0, "Pa")


@given(
    value=st.floats(min_value=1e3, max_value=1e8),
    relative=st.floats(min_value=1e-7, max_value=0.9),
    unit=st.sampled_from(["Pa", "kPa", "MPa"]),
)
def test_written_quantities_read_back_within_their_stated_digits(value, relative, unit):
    uncertainty = value * relative
    text = format_quantity(value, unit, uncertainty)
    u_text = format_uncertainty(uncertainty, "Pa")
    read = parse_quantity(text, "Pa")
    u_read = parse_quantity(u_text, "Pa")
    # Two significant digits: the uncertainty within half its last digit (<= 5 % of itself) ...
    assert abs(u_read - uncertainty) <= 0.05 * uncertainty * (1 + 1e-9)
    # ... and the value within half of that same digit, which is <= 5 % of the uncertainty.
    assert abs(read - value) <= 0.05 * uncertainty * (1 + 1e-9) + 1e-12 * value


@given(value=st.floats(min_value=1e-9, max_value=1.0), unit=st.sampled_from(["m", "mm", "um", "nm"]))
def test_a_quantity_without_uncertainty_reads_back_to_six_digits(value, unit):
    read = parse_quantity(format_quantity(value, unit), "m")
    assert read == pytest.approx(value, rel=5e-6)  # six significant digits, whatever the unit
