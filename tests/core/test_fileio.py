import pytest
from pydantic import BaseModel, ConfigDict

from dea_bench.core.errors import ConfigError
from dea_bench.core.fileio import load_model
from dea_bench.core.units import Voltage


class _Example(BaseModel):
    model_config = ConfigDict(extra="forbid")
    max_voltage: Voltage
    name: str


def test_every_problem_is_listed_with_file_field_and_value(tmp_path):
    path = tmp_path / "bench.toml"
    path.write_text('max_voltage = "3 kPa"\ncolour = "red"\n')
    with pytest.raises(ConfigError) as info:
        load_model(path, _Example)
    problems = info.value.problems
    assert len(problems) == 3
    assert any("max_voltage = '3 kPa'" in p and str(path) in p for p in problems)
    assert any("colour" in p and "unknown field" in p for p in problems)
    assert any("name" in p and "missing" in p for p in problems)


def test_bad_toml_names_the_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("max_voltage = \n")
    with pytest.raises(ConfigError, match="broken.toml"):
        load_model(path, _Example)
