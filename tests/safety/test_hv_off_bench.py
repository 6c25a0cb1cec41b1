"""HV off on the real simulated bench: every instrument fault, with the interlock present and absent.

The invariant, for every ending: the record says `hv_off` only when the simulated HV
output really is off, and a run whose HV could not be verified off exits 1 with reason
`hv_off_unverified`. Where a path exists that can remove the HV (the generator answers,
or the interlock does), the HV must really be off at the end. Faults on the pressure
head and on the camera end the run before the sweep goes on energizing.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
import pyvisa

from dea_bench import cli
from dea_bench.bench.config import load_bench
from dea_bench.bench.open import Bench, open_bench
from dea_bench.core.clock import VirtualClock
from dea_bench.drivers.transport import SAFETY_POOL, resource_manager
from dea_bench.protocols.balloon.loop import run_protocol
from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.balloon.row import COLUMNS
from dea_bench.protocols.preflight import ModelApi
from dea_bench.run.record import Recorder, read_events, read_run, read_steps
from dea_bench.safety.hv_off import OPERATOR_ACTION

pytestmark = pytest.mark.e2e  # the command line or whole dry runs (conftest.py: MARKERS)

PROTOCOL = """
name = "hv-off"
pressure = "1.37kPa"
frames_per_step = 1
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
steps = ["0.5kV", "1kV", "1.5kV"]
dwell = "1s"
ramp_rate = "1kV/s"
ramp_step = "250V"
[settling]
settle = "0.5s"
"""

# Short instrument timeouts keep the timeouts' retries short in wall time; a small
# frame (640 x 480 at 100 um/px still holds the 32 mm pipe) keeps the runs fast.
BENCH = """
[function_generator]
timeout_s = "0.2s"
[amplifier.voltage_monitor]
[amplifier.current_monitor]
[meter]
timeout_s = "0.2s"
{interlock}
[pressure_head]
timeout_s = "0.2s"
[transducer]
timeout_s = "0.2s"
[camera]
width = 640
height = 480
[simulation]
seed = 5
[simulation.camera]
metres_per_pixel = "100um"
{faults}
"""
INTERLOCK = '[interlock]\ntimeout_s = "0.2s"\n'
THRESHOLD_V = 30.0  # the bench default hv_off_threshold_v


def fault(kind: str, instrument: str | None = None, extra: str = "") -> str:
    target = f'instrument = "{instrument}"\n' if instrument else ""
    return f'[[simulation.faults]]\nkind = "{kind}"\nat_voltage = "0.9kV"\n{target}{extra}'


FAULTS = [
    *[("timeout", name) for name in ("function_generator", "meter", "interlock", "pressure_head", "transducer")],
    *[("garbled", name) for name in ("function_generator", "meter", "interlock", "pressure_head", "transducer")],
    ("serial_disconnect", "pressure_head"),
    ("serial_disconnect", "transducer"),
    ("camera_loss", None),
    ("breakdown", None),
]
CASES = [
    pytest.param(kind, name, interlock, id=f"{kind}-{name or 'plant'}-{'interlock' if interlock else 'no_interlock'}")
    for kind, name in FAULTS
    for interlock in (True, False)
    if not (name == "interlock" and not interlock)
]


@pytest.fixture(scope="module")
def api() -> ModelApi:
    return ModelApi.default()


def run_on_simulated_bench(
    tmp_path: Path,
    api: ModelApi,
    bench_text: str,
    protocol_text: str = PROTOCOL,
    measure: Any = None,
    at_fault: Callable[[], None] | None = None,
) -> Any:
    """Run the protocol; return (result, plant state at the end, run folder). With `at_fault`,
    call it once, within 10 ms of bench time after the simulated fault fired."""
    (tmp_path / "p.toml").write_text(protocol_text)
    (tmp_path / "bench.toml").write_text(bench_text)
    protocol = load_protocol(tmp_path / "p.toml")
    clock = VirtualClock()
    bench = open_bench(load_bench(tmp_path / "bench.toml"), clock, protocol.membrane(0.016))
    done: list[bool] = []
    if at_fault is not None:
        plant = bench.plant

        def break_after_the_fault(_t_s: float) -> None:
            # A clock tick runs outside the plant's lock, so closing sessions here is what any
            # other code in the process could do at that moment.
            if not done and any(text.startswith("fault ") for _, text in plant.events):
                done.append(True)
                at_fault()

        clock.every(0.01, break_after_the_fault)
    run_dir = tmp_path / "run"
    recorder = Recorder(
        run_dir,
        protocol_path=tmp_path / "p.toml",
        protocol_text=protocol.text,
        bench_path=None,
        bench_text=None,
        columns=COLUMNS,
    )
    try:
        result = run_protocol(protocol, bench, recorder, clock, threading.Event(), api=api, measure=measure)
        clock.sleep(0.5)  # let a live output show itself: 1.5 kV slews down in 0.15 s
        plant = bench.plant
        end = {
            "hv_v": plant.hv_output_v,
            "generator_on": plant.hv_output_enabled,
            "interlock": plant.interlock_closed,
            "broken": at_fault is not None and bool(done),
        }
    finally:
        bench.close()
    return result, end, run_dir


@pytest.mark.parametrize("kind, instrument, interlock", CASES)
def test_the_record_says_hv_off_only_when_it_is(
    tmp_path: Path, api: ModelApi, kind: str, instrument: str | None, interlock: bool
) -> None:
    extra = "garbled_replies = 10\n" if kind == "garbled" else ""
    bench_text = BENCH.format(interlock=INTERLOCK if interlock else "", faults=fault(kind, instrument, extra))
    result, end, run_dir = run_on_simulated_bench(tmp_path, api, bench_text)
    info = read_run(run_dir)
    events = read_events(run_dir)
    verified = info["hv_off"]["verified"]
    assert result.hv_off_verified is verified
    if verified:  # the record says off: it is off
        assert end["hv_v"] <= THRESHOLD_V, (end, info["hv_off"])
        assert result.status in ("aborted", "failed") and result.reason != "hv_off_unverified"
    else:  # the record says so, and the exit code says failed
        assert (info["status"], info["reason"], result.exit_code) == ("failed", "hv_off_unverified", 1)
        assert any(e["kind"] == "hv_off_unverified" for e in events)
    if kind == "timeout" and instrument in ("function_generator", "meter"):
        # The generator ignores output off; the meter cannot show the HV: nothing can verify,
        # except the interlock for a dead generator.
        expected = interlock and instrument == "function_generator"
        assert verified is expected
        if not interlock and instrument == "function_generator":
            assert end["hv_v"] > THRESHOLD_V  # it really is still on: the record was right not to say off
    elif kind != "garbled":
        assert verified  # a path was there: HV must be off, and verified
    if verified and interlock and end["generator_on"]:
        assert info["hv_off"]["path"] == "interlock" and not end["interlock"]
    # The sweep did not go on energizing after the fault (at 0.9 kV, on the way to 1 kV).
    assert max((float(r["voltage_set_v"]) for r in read_steps(run_dir)), default=0.0) <= 1000.0


def close_shared_manager() -> None:
    """What any code in the process can do: close pyvisa's shared pyvisa-py ResourceManager
    (the step loop's generator and meter sessions)."""
    pyvisa.ResourceManager("@py").close()


def close_safety_pool() -> None:
    """Close the safety pool (the relay, its meter session, the watchdog's sessions)."""
    resource_manager("@py", SAFETY_POOL).close()


BROKEN = {"shared_manager": close_shared_manager, "safety_pool": close_safety_pool}
# Each fault whose HV-off a second path must still verify, with the interlock fitted.
MATRIX = [
    pytest.param(kind, name, broken, id=f"{kind}-{name or 'plant'}-{broken}")
    for kind, name in FAULTS
    for broken in BROKEN
]


@pytest.mark.parametrize("kind, instrument, broken", MATRIX)
def test_the_matrix_holds_with_each_shared_session_pool_broken_at_the_fault(
    tmp_path: Path, api: ModelApi, kind: str, instrument: str | None, broken: str
) -> None:
    """The fault matrix again, with one of the two session pools closed just after the fault:
    the record still says hv_off only when it is; with the shared manager gone the relay
    must remove the HV (verified by its own meter session) unless the fault is on the relay
    or on the meter itself, and with the safety pool gone the generator path must, unless
    the fault is on the generator or the meter."""
    extra = "garbled_replies = 10\n" if kind == "garbled" else ""
    bench_text = BENCH.format(interlock=INTERLOCK, faults=fault(kind, instrument, extra))
    result, end, run_dir = run_on_simulated_bench(tmp_path, api, bench_text, at_fault=BROKEN[broken])
    assert end["broken"]  # the pool was closed, after the fault
    info = read_run(run_dir)
    verified = info["hv_off"]["verified"]
    assert result.hv_off_verified is verified
    if verified:
        assert end["hv_v"] <= THRESHOLD_V, (end, info["hv_off"])
    else:
        assert (info["status"], info["reason"], result.exit_code) == ("failed", "hv_off_unverified", 1)
    # The faults that leave the surviving path whole: that path removes the HV, verified.
    survivor = ("interlock", "meter") if broken == "shared_manager" else ("function_generator", "meter")
    survivor_hit = instrument in survivor
    if kind != "garbled" and not survivor_hit:
        assert verified and end["hv_v"] <= THRESHOLD_V, (end, info["hv_off"], result.reason)
    assert info["status"] not in ("running", "claimed")


@pytest.mark.parametrize("kind", ["timeout", "garbled", "serial_disconnect"])
def test_a_pressure_head_that_stops_answering_mid_run_aborts(tmp_path: Path, api: ModelApi, kind: str) -> None:
    extra = "garbled_replies = 10\n" if kind == "garbled" else ""
    bench_text = BENCH.format(interlock=INTERLOCK, faults=fault(kind, "pressure_head", extra))
    result, end, run_dir = run_on_simulated_bench(tmp_path, api, bench_text)
    assert result.reason in ("pressure_head_lost", "make_safe_failed")
    abort = [e for e in read_events(run_dir) if e["kind"] == "abort"]
    assert abort and abort[0]["reason"] == "pressure_head_lost"
    assert end["hv_v"] <= THRESHOLD_V and read_run(run_dir)["hv_off"]["verified"]


def test_a_camera_that_stops_measuring_aborts_after_three_energized_steps(tmp_path: Path, api: ModelApi) -> None:
    """The 0 kV look before the HV is measurable (a 1x1 camera is refused there: see
    tests/protocols/test_no_blind_energizing.py); every frame after it is not."""
    protocol = PROTOCOL.replace(
        'steps = ["0.5kV", "1kV", "1.5kV"]', 'steps = ["0kV", "0.25kV", "0.5kV", "0.75kV", "1kV"]'
    )
    calls: list[int] = []

    def measure(images: list[Any], *, pipe_radius_m: float) -> Any:
        calls.append(len(images))
        quality = "ok" if len(calls) == 1 else "dark"
        return SimpleNamespace(
            quality=quality, detail="", apex_deflection_m=1e-3, apex_uncertainty_m=1e-5, metres_per_pixel=1e-4
        )

    bench_text = BENCH.format(interlock=INTERLOCK, faults="")
    result, end, run_dir = run_on_simulated_bench(tmp_path, api, bench_text, protocol, measure)
    assert (result.status, result.reason, result.exit_code) == ("aborted", "vision_lost", 3)
    rows = read_steps(run_dir)
    assert [float(r["voltage_set_v"]) for r in rows] == [0.0, 250.0, 500.0, 750.0]  # 0 V is not counted
    assert rows[-1]["step_status"] == "abort:vision_lost"
    assert end["hv_v"] <= THRESHOLD_V


def _simulated_bench_file(tmp_path: Path, faults: str, interlock: bool) -> Path:
    """benches/simulated.toml with short timeouts, its interlock or none, and `faults`."""
    text = (Path(__file__).parents[2] / "benches" / "simulated.toml").read_text()
    assert "[interlock]\nchannel = 201\n" in text
    if not interlock:
        text = text.replace("[interlock]\nchannel = 201\n", "")
    text = text.replace("[meter]\n", '[function_generator]\ntimeout_s = "0.2s"\n\n[meter]\ntimeout_s = "0.2s"\n')
    path = tmp_path / "bench.toml"
    path.write_text(text + "\n" + faults)
    return path


@pytest.mark.parametrize("interlock", [False, True])
def test_the_fig7_run_with_a_silent_generator_through_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, interlock: bool
) -> None:
    """The defect as found: fig7, a generator timeout at 1.5 kV, on benches/simulated.toml."""
    faults = '[[simulation.faults]]\nkind = "timeout"\ninstrument = "function_generator"\nat_voltage = "1.5kV"\n'
    bench_file = _simulated_bench_file(tmp_path, faults, interlock)
    seen: dict[str, Any] = {}
    original_close = Bench.close

    def close(self: Bench) -> None:  # the simulated truth, just before the simulators stop
        if self.plant is not None and not seen:
            self.clock.sleep(0.5)
            seen.update(hv_v=self.plant.hv_output_v)
        original_close(self)

    monkeypatch.setattr(Bench, "close", close)
    protocol = Path(__file__).parents[2] / "protocols" / "paper-fig7-voltage-sweep.toml"
    code = cli.main(["run", str(protocol), "--bench", str(bench_file), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    info = read_run(tmp_path / "run")
    kinds = [e["kind"] for e in read_events(tmp_path / "run")]
    assert code == 1
    if interlock:
        assert info["hv_off"]["verified"] and info["hv_off"]["path"] == "interlock"
        assert seen["hv_v"] <= THRESHOLD_V
        assert OPERATOR_ACTION not in err
    else:
        assert info["reason"] == "hv_off_unverified" and not info["hv_off"]["verified"]
        assert "hv_off" not in kinds and "hv_off_unverified" in kinds
        assert seen["hv_v"] > 1000.0  # the simulated output is indeed still on
        assert f"DANGER: {OPERATOR_ACTION}" in err  # one unmistakable line for the operator
        assert "Traceback" not in err
