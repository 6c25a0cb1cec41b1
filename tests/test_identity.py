"""Each instrument's identity, read at open and kept for the run's record."""

from __future__ import annotations

import json

import pytest

from dea_bench.bench import load_bench, open_bench
from dea_bench.clock import VirtualClock
from dea_bench.identity import describe_instruments, run_record_fields
from dea_bench.model.membrane import Membrane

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
