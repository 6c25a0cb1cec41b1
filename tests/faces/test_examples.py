"""examples/scripted_sweep.py, the sweep written in Python, on the simulated bench."""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

import dea_bench as db

pytestmark = pytest.mark.e2e  # the command line or whole dry runs (conftest.py: MARKERS)


EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "scripted_sweep.py"


def _example() -> ModuleType:
    spec = importlib.util.spec_from_file_location("scripted_sweep", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_scripted_sweep_logs_prediction_and_measurement(tmp_path: Path, monkeypatch, capsys) -> None:
    example = _example()
    monkeypatch.setattr(example, "VOLTAGES_V", [0.0, 1000.0, 2000.0])
    out = tmp_path / "sweep.csv"
    assert example.main(["--out", str(out)]) == 0
    with open(out, newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [float(r["voltage_set_v"]) for r in rows] == [0.0, 1000.0, 2000.0]
    measured = [float(r["apex_measured_m"]) for r in rows]
    assert measured == sorted(measured) and measured[-1] > measured[0] + 0.2e-3  # the dome rises with V
    membrane = db.Membrane(radius_m=16e-3, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
    for row in rows:
        # The built-in bench's membrane is the model (water-filled): what is left is the vision's error.
        truth = db.predict(membrane, 1370.0, float(row["voltage_set_v"]), water_column=True).apex_deflection_m
        assert float(row["apex_measured_m"]) == pytest.approx(truth, abs=0.03e-3)
        assert float(row["voltage_monitor_v"]) == pytest.approx(float(row["voltage_set_v"]), abs=20.0)
    assert "wrote 3 rows" in capsys.readouterr().out


def test_the_scripted_sweep_refuses_a_step_near_snap_through_and_ends_safe() -> None:
    example = _example()
    membrane = db.Membrane(radius_m=16e-3, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
    clock = db.VirtualClock()
    with db.open_bench(None, clock, membrane) as bench:
        with pytest.raises(RuntimeError, match="4500 V refused"):
            example.sweep(bench, clock, membrane, 1370.0, [0.0, 4500.0])
        clock.sleep(1.0)
        assert bench.plant.hv_output_v == pytest.approx(0.0, abs=1e-6)
        assert not bench.generator.output_enabled()
