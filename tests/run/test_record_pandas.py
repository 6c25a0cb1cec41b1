"""steps.csv of a real dry run is readable by `pandas.read_csv` as it is, units in the names."""

from __future__ import annotations

from pathlib import Path

import pytest

from dea_bench.cli import main
from sim_helpers import quick_protocol

pandas = pytest.importorskip("pandas")


def test_steps_csv_reads_with_pandas_as_written(tmp_path: Path) -> None:
    protocol = tmp_path / "quick.toml"
    protocol.write_text(quick_protocol("quick", '"0kV", "1kV"'), encoding="utf-8")  # a short dry run
    out = tmp_path / "run"
    assert main(["run", str(protocol), "--out", str(out)]) == 0

    steps = pandas.read_csv(out / "steps.csv")

    assert len(steps) == 2
    for column in (
        "time_s",
        "voltage_set_v",
        "voltage_monitor_v",
        "current_a",
        "pressure_set_pa",
        "apex_predicted_m",
        "apex_measured_m",
        "apex_uncertainty_m",
        "error_m",
        "model",
        "step_status",
    ):
        assert column in steps.columns
    # Numbers come back as numbers (no unit text in the cells), in the order of the steps.
    assert steps["voltage_set_v"].tolist() == [0.0, 1000.0]
    assert steps["apex_measured_m"].dtype.kind == "f"
    assert (steps["apex_measured_m"] - steps["apex_predicted_m"]).abs().max() < 0.1e-3
    assert (steps["step_status"] == "ok").all()
