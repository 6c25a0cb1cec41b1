"""Each instrument's identity, read at open and kept for the run's record."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dea_bench.bench.config import load_bench
from dea_bench.bench.identity import describe_instruments, run_record_fields
from dea_bench.bench.open import open_bench
from dea_bench.cli import main
from dea_bench.core.clock import VirtualClock
from dea_bench.model.membrane import Membrane
from dea_bench.run.record import read_run
from dea_bench.simulators.zaber import DeviceIdentity

SPECIMEN = Membrane(radius_m=16e-3, thickness_m=100e-6, youngs_modulus_pa=0.8e6)


@pytest.fixture(scope="module")
def record() -> dict:
    with open_bench(load_bench(None), VirtualClock(), SPECIMEN) as bench:
        identities = bench.identities()
        fields = run_record_fields(bench)
        stage = bench.sim.stage.identity
        generator_idn = bench.sim.generator.scpi.identity
        meter_idn = bench.sim.meter.scpi.identity
    assert fields["instruments"] == identities
    return {"fields": fields, "stage": stage, "generator_idn": generator_idn, "meter_idn": meter_idn}


def test_the_generator_and_meter_identities_are_their_idn_replies(record: dict) -> None:
    instruments = record["fields"]["instruments"]
    for name, idn in (("function_generator", record["generator_idn"]), ("meter", record["meter_idn"])):
        kept = instruments[name]
        assert ",".join([kept["manufacturer"], kept["model"], kept["serial"], kept["firmware"]]) == idn


def test_the_stage_identity_is_its_device_id_firmware_and_serial(record: dict) -> None:
    stage = record["stage"]
    assert record["fields"]["instruments"]["pressure_head"] == {
        "device_id": stage.device_id,
        "firmware": stage.firmware,
        "serial": str(stage.serial),
    }


def test_transducer_and_camera_are_described(record: dict) -> None:
    instruments = record["fields"]["instruments"]
    assert instruments["transducer"]["unit_id"] == "A" and "reading_at_open_pa" in instruments["transducer"]
    assert instruments["camera"]["source"] == "simulated side view"
    assert instruments["camera"]["width_px"] > 0


def test_a_simulated_bench_says_so_with_its_settings(record: dict) -> None:
    fields = record["fields"]
    assert fields["simulated"] is True
    assert fields["simulation"]["seed"] == 0 and "faults" in fields["simulation"]
    json.dumps(fields)  # run.json can hold it as it is


def test_report_lines_name_every_instrument(record: dict) -> None:
    lines = describe_instruments(record["fields"])
    assert lines[0].startswith("bench: simulated")
    for name in ("function_generator", "meter", "pressure_head", "transducer", "camera"):
        assert any(line.strip().startswith(f"{name}:") for line in lines[1:]), name
    assert describe_instruments({})[0].startswith("bench: not recorded")


QUICK = """
name = "quick"
pressure = "1.37kPa"
frames_per_step = 1
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
steps = ["0kV", "0.5kV"]
dwell = "0.5s"
ramp_rate = "1kV/s"
ramp_step = "500V"
[settling]
settle = "0.5s"
"""

SMALL_BENCH = """
allow_no_current_monitor = true  # no monitors at all: the run relies on the camera
[camera]
width = 640
height = 480
[simulation]
seed = 7
[simulation.camera]
metres_per_pixel = "100um"
"""


def test_run_json_records_the_instruments_and_report_prints_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    protocol, bench_file, out = tmp_path / "quick.toml", tmp_path / "bench.toml", tmp_path / "run"
    protocol.write_text(QUICK)
    bench_file.write_text(SMALL_BENCH)
    assert main(["run", str(protocol), "--bench", str(bench_file), "--out", str(out)]) == 0
    run = read_run(out)
    assert run["simulated"] is True and run["simulation"]["seed"] == 7
    assert run["instruments"]["function_generator"]["model"] == "AFG3022C"
    assert run["instruments"]["pressure_head"]["device_id"] == DeviceIdentity().device_id
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "bench: simulated" in printed and "model AFG3022C" in printed
