"""A uniaxial study run end to end: simulated strip, step loop, record, fit, material file, report."""

from __future__ import annotations

import json
import threading
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from dea_bench.core.clock import VirtualClock
from dea_bench.core.errors import InstrumentError, LimitError
from dea_bench.core.units import format_quantity
from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.balloon.row import COLUMNS as BALLOON_COLUMNS
from dea_bench.protocols.uniaxial.loop import COLUMNS, UniaxialRunResult, run_uniaxial
from dea_bench.protocols.uniaxial.material import read_material
from dea_bench.protocols.uniaxial.protocol import load_uniaxial
from dea_bench.protocols.uniaxial.report import make_uniaxial_report
from dea_bench.run.record import Recorder, read_events, read_run, read_steps
from dea_bench.safety.hv_off import HvOffResult, remove_hv
from dea_bench.simulators.uniaxial import SimulatedOperator, SimulatedUniaxialCamera, UniaxialPlant, UniaxialSimConfig

pytestmark = pytest.mark.e2e  # the command line or whole dry runs (conftest.py: MARKERS)

STUDY = """
kind = "uniaxial"
name = "test-study"
material = "pdms.toml"
frames_per_step = 1
[[samples]]
thickness = "80um"
[[samples]]
thickness = "120um"
count = 2
[load]
mass = "5g"
[voltage]
steps = ["0kV", "1kV", "2kV", "2.5kV", "3kV"]
dwell = "1s"
ramp_rate = "1kV/s"
ramp_step = "250V"
"""


class FakeAmplifier:
    """The HVAmplifier's interface, in memory: the strip sees its output when enabled."""

    off_path = "generator"

    def output_reads_off(self) -> bool:
        return not self.generator.output_enabled()

    def __init__(self, max_output_v: float = 3000.0) -> None:
        self.max_output_v = max_output_v
        self.setpoint_v: float | None = 0.0
        self.enabled = False
        self.generator = SimpleNamespace(output_enabled=lambda: self.enabled)
        self.peak_v = 0.0
        self.largest_jump_v = 0.0

    def output_v(self) -> float:
        return float(self.setpoint_v or 0.0) if self.enabled else 0.0

    def set_voltage_v(self, voltage_v: float) -> None:
        if not (0.0 <= voltage_v <= self.max_output_v):
            raise LimitError(f"{voltage_v} V")
        self.largest_jump_v = max(self.largest_jump_v, abs(voltage_v - float(self.setpoint_v or 0.0)))
        self.setpoint_v = voltage_v
        self.peak_v = max(self.peak_v, voltage_v)

    def enable(self) -> None:
        self.enabled = True

    def disable(self) -> None:
        self.enabled = False

    def make_safe(self) -> None:
        self.enabled = False
        self.setpoint_v = 0.0

    def measured_current_a(self) -> None:
        return None

    def measured_voltage_v(self) -> None:
        return None

    def measured_monitors(self) -> tuple[None, None]:
        return None, None


class FakeBench:
    def __init__(self, amplifier: FakeAmplifier, camera: Any, clock: VirtualClock) -> None:
        self.amplifier = amplifier
        self.camera = camera
        self.clock = clock
        self.config = None
        self.made_safe = 0
        self.last_hv_off: HvOffResult | None = None

    def remove_hv(self) -> HvOffResult:
        self.last_hv_off = remove_hv(self.amplifier, None, self.clock, threshold_v=30.0, timeout_s=2.0)
        return self.last_hv_off

    def make_safe(self) -> list[Exception]:
        self.made_safe += 1
        self.remove_hv()
        return []


def _run(
    tmp_path: Path,
    study: str = STUDY,
    *,
    modulus_pa: float = 0.9e6,
    stop: threading.Event | None = None,
    camera_fails_after: int | None = None,
    camera: Any = None,
) -> tuple[UniaxialRunResult, FakeBench, Path]:
    protocol_path = tmp_path / "study.toml"
    protocol_path.write_text(study, encoding="utf-8")
    protocol = load_uniaxial(protocol_path)
    clock = VirtualClock()
    amplifier = FakeAmplifier()
    config = UniaxialSimConfig(
        youngs_modulus_pa=modulus_pa,
        modulus_scatter_rel=0.03,
        size_px=(360, 320),
        metres_per_pixel=45e-6,
        noise_std=3.0,
        lighting="gradient",
        seed=12,
    )
    plant = UniaxialPlant(config, amplifier.output_v)
    grabs = {"n": 0}

    def before_grab() -> None:
        grabs["n"] += 1
        if camera_fails_after is not None and grabs["n"] > camera_fails_after:
            raise InstrumentError("camera unplugged")

    bench = FakeBench(amplifier, camera or SimulatedUniaxialCamera(plant, clock, before_grab), clock)
    run_dir = tmp_path / "run"
    recorder = Recorder(
        run_dir,
        protocol_path=protocol_path,
        protocol_text=protocol.text,
        bench_path=None,
        bench_text=None,
        columns=COLUMNS,
    )
    result = run_uniaxial(
        protocol,
        bench,
        recorder,
        clock,
        stop or threading.Event(),
        operator=SimulatedOperator(plant),
        simulated=True,
        material_paths=[run_dir / "material.toml", protocol.material_path],
    )
    return result, bench, run_dir


def test_study_recovers_e_within_its_uncertainty_and_writes_the_material(tmp_path: Path) -> None:
    outcome, bench, run_dir = _run(tmp_path)
    assert outcome.result.status == "completed" and outcome.result.safe
    fit = outcome.fit
    assert fit is not None
    assert abs(fit.youngs_modulus_pa - 0.9e6) < 3 * fit.uncertainty_pa
    assert fit.statistical_uncertainty_pa < 0.05 * 0.9e6
    # No tolerance in the file: the default 5 % of every strip's t0, twice that on E, in quadrature.
    assert fit.thickness_tolerance == pytest.approx(0.05, rel=1e-12)
    assert fit.uncertainty_pa == pytest.approx(
        ((fit.statistical_uncertainty_pa) ** 2 + (0.10 * fit.youngs_modulus_pa) ** 2) ** 0.5, rel=1e-12
    )
    assert set(fit.per_sample) == {"t80um", "t120um-1", "t120um-2"}
    # The ramp never jumped more than ramp_step, HV ended off at 0 V, the bench was made safe.
    assert bench.amplifier.largest_jump_v <= 250.0 + 1e-9 and bench.amplifier.peak_v == 3000.0
    assert not bench.amplifier.enabled and bench.amplifier.setpoint_v == 0.0 and bench.made_safe >= 1

    rows = read_steps(run_dir)
    assert len(rows) == 15 and list(rows[0]) == list(COLUMNS)
    assert all(row["quality"] == "ok" for row in rows)
    loaded = [float(r["thickness_off_m"]) * 1e6 for r in rows if r["sample"] == "t80um"]
    assert all(70.0 < t < 80.0 for t in loaded)  # the weight thinned the strip, measured by Eq. 2

    material = read_material(tmp_path / "pdms.toml")
    assert material == read_material(run_dir / "material.toml")
    # Written with the digits the uncertainty justifies: back within half the uncertainty's
    # second significant digit (<= 5 % of it), and the uncertainty within that of itself.
    assert material.youngs_modulus_uncertainty is not None
    assert abs(material.youngs_modulus_uncertainty - fit.uncertainty_pa) <= 0.05 * fit.uncertainty_pa
    assert abs(material.youngs_modulus - fit.youngs_modulus_pa) <= 0.05 * fit.uncertainty_pa
    assert material.thickness == pytest.approx([80e-6, 120e-6]) and material.thickness_tolerance == 0.05
    text = (tmp_path / "pdms.toml").read_text()
    assert 'thickness = ["80um", "120um"]' in text and 'thickness_tolerance = "5.0%"' in text
    assert material.study is not None and material.study.simulated and material.study.n_points == 15
    assert "SIMULATED" in material.source and "test-study" in material.source
    info = read_run(run_dir)
    assert info["analysis"]["youngs_modulus_pa"] == fit.youngs_modulus_pa
    assert info["specimen"]["kind"] == "uniaxial"

    # A balloon protocol names the material file instead of a typed modulus.
    balloon = tmp_path / "balloon.toml"
    balloon.write_text(
        'name = "b"\npressure = "1.37kPa"\n[specimen]\nradius = "16mm"\nthickness = "100um"\n'
        'material = "pdms.toml"\n[voltage]\nsteps = ["0kV", "1kV"]\n',
        encoding="utf-8",
    )
    protocol = load_protocol(balloon)
    assert protocol.youngs_modulus_pa == material.youngs_modulus
    assert protocol.youngs_modulus_uncertainty_pa == material.youngs_modulus_uncertainty

    report = make_uniaxial_report(run_dir)
    assert report.plots == [run_dir / "fig2_uniaxial.png"] and report.plots[0].stat().st_size > 10_000
    assert f"E = {format_quantity(fit.youngs_modulus_pa, 'MPa', fit.uncertainty_pa)} +- " in report.summary


@pytest.mark.parametrize(
    ("steps", "peak_before_v"), [('["0kV", "1kV", "2kV", "2.5kV", "3kV"]', 2500.0), ('["3kV"]', 0.0)]
)
def test_field_over_the_limit_on_the_thinned_strip_aborts_before_the_ramp(
    tmp_path: Path, steps: str, peak_before_v: float
) -> None:

    # 3 kV on 80 um is 37.5 V/um nominal: allowed by the plan; the 5 g load thins the strip
    # to ~77 um (38.9 V/um), measured at run time: refused there, with the HV at 0, even
    # when 3 kV is the strip's first step.
    study = STUDY.replace("[voltage]", '[safety]\nmax_field = "38V/um"\n[voltage]')
    study = study.replace('["0kV", "1kV", "2kV", "2.5kV", "3kV"]', steps)
    outcome, bench, run_dir = _run(tmp_path, study)
    assert outcome.result.status == "aborted" and outcome.result.reason == "max_field"
    assert bench.amplifier.peak_v == peak_before_v  # the 3 kV step was never set
    assert not bench.amplifier.enabled and bench.amplifier.setpoint_v == 0.0
    assert outcome.fit is None and not (tmp_path / "pdms.toml").exists()
    assert any(e["kind"] == "abort" and e["reason"] == "max_field" for e in read_events(run_dir))


def test_stop_request_aborts_and_leaves_the_bench_safe(tmp_path: Path) -> None:
    stop = threading.Event()
    stop.set()
    outcome, bench, run_dir = _run(tmp_path, stop=stop)
    assert outcome.result.status == "aborted" and outcome.result.reason == "stop_requested"
    assert outcome.result.safe and bench.made_safe >= 1
    assert not bench.amplifier.enabled and bench.amplifier.setpoint_v == 0.0
    assert json.loads((run_dir / "run.json").read_text())["status"] == "aborted"


def test_camera_loss_aborts_after_the_retries(tmp_path: Path) -> None:
    outcome, bench, run_dir = _run(tmp_path, camera_fails_after=4)
    assert outcome.result.status == "aborted" and outcome.result.reason == "camera_loss"
    assert not bench.amplifier.enabled and bench.amplifier.setpoint_v == 0.0
    assert (run_dir / "frames" / "abort.png").exists()


class BlankCamera:
    """A camera looking at nothing: a flat grey frame (a lens cap, a strip out of view)."""

    def grab(self) -> Any:
        return SimpleNamespace(image=np.full((320, 360), 128, np.uint8))


def test_a_frame_without_a_measurable_electrode_at_0kv_stops_before_any_hv(tmp_path: Path) -> None:
    outcome, bench, run_dir = _run(tmp_path, camera=BlankCamera())
    assert (outcome.result.status, outcome.result.reason) == ("aborted", "vision_blind")
    kinds = [e["kind"] for e in read_events(run_dir)]
    assert "frame_at_0kv" in kinds and "hv_enabled" not in kinds  # never energized
    assert bench.amplifier.setpoint_v == 0.0 and not bench.amplifier.enabled


def test_recorder_without_the_uniaxial_columns_is_refused(tmp_path: Path) -> None:
    protocol_path = tmp_path / "study.toml"
    protocol_path.write_text(STUDY, encoding="utf-8")
    recorder = Recorder(
        tmp_path / "run",
        protocol_path=protocol_path,
        protocol_text="",
        bench_path=None,
        bench_text=None,
        columns=BALLOON_COLUMNS,
    )
    with pytest.raises(ValueError, match="columns"):
        run_uniaxial(
            load_uniaxial(protocol_path),
            None,
            recorder,
            VirtualClock(),
            threading.Event(),
            operator=SimulatedOperator(UniaxialPlant(UniaxialSimConfig(), lambda: 0.0)),
        )


TINY = """
kind = "uniaxial"
name = "tiny"
frames_per_step = 1
[[samples]]
thickness = "100um"
[voltage]
steps = ["0kV", "1.5kV", "3kV"]
dwell = "0.5s"
ramp_rate = "1kV/s"
ramp_step = "500V"
"""


def test_cli_runs_checks_and_reports_on_the_built_in_simulated_bench(tmp_path: Path, capsys: Any) -> None:
    from dea_bench.cli import main

    protocol_path = tmp_path / "tiny.toml"
    protocol_path.write_text(TINY, encoding="utf-8")
    assert main(["check", str(protocol_path)]) == 0
    run_dir = tmp_path / "run"
    assert main(["run", str(protocol_path), "--out", str(run_dir)]) == 0
    out = capsys.readouterr().out
    assert "E = " in out and f"material: {run_dir / 'material.toml'}" in out
    material = read_material(run_dir / "material.toml")
    # The built-in bench's truth is its [simulation] modulus; 2 points give a rough E only.
    from dea_bench.bench.config import simulated_bench_config

    sim = simulated_bench_config().simulation
    assert sim is not None
    assert material.youngs_modulus == pytest.approx(sim.specimen_youngs_modulus_pa * sim.modulus_factor, rel=0.05)
    assert not (tmp_path / "material.toml").exists()  # a dry run never writes the protocol's path
    assert main(["report", str(run_dir)]) == 0
    assert (run_dir / "fig2_uniaxial.png").exists()
    refused = tmp_path / "hot.toml"
    refused.write_text(TINY + '[safety]\nmax_field = "20V/um"\n', encoding="utf-8")
    assert main(["check", str(refused)]) == 2
    assert main(["run", str(refused), "--out", str(tmp_path / "never")]) == 2
    assert not (tmp_path / "never").exists()
