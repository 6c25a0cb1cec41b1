import math

import pytest
from pydantic import BaseModel, ValidationError

from dea_bench.core.units import Length, Pressure, parse_quantity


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
