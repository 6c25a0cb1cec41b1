"""The defects of the fault-injection and fuzz campaign, each reproduced through the real CLI.

Bad input ends in exit 2 with one line naming the file, field and value, before any
instrument is opened; the record's folder is this run's alone; the abort path cannot
block; a fuzzed protocol or bench file gives exit 0 or 2, never a traceback.
"""

from __future__ import annotations

import io
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dea_bench import cli
from dea_bench.bench.config import load_bench
from dea_bench.bench.open import open_bench
from dea_bench.core.clock import VirtualClock
from dea_bench.core.errors import UsageError
from dea_bench.protocols.balloon.loop import run_protocol
from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.balloon.row import COLUMNS
from dea_bench.protocols.preflight import ModelApi
from dea_bench.protocols.specimen import FramePolicy
from dea_bench.run.record import Recorder, claim_run_dir, read_run, read_steps
from dea_bench.simulators.plant import Plant, PlantSettings

pytestmark = pytest.mark.e2e  # the command line or whole dry runs (conftest.py: MARKERS)

ROOT = Path(__file__).parents[2]
PROTOCOL = """
name = "hardening"
pressure = "1.37kPa"
frames_per_step = 1
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
steps = ["0kV", "0.5kV", "1kV", "1.5kV"]
dwell = "0.5s"
ramp_rate = "1kV/s"
ramp_step = "250V"
[settling]
settle = "0.5s"
"""
BENCH = """
[amplifier.voltage_monitor]
[amplifier.current_monitor]
[meter]
[interlock]
[transducer]
[camera]
width = 640
height = 480
[simulation]
seed = 2
[simulation.camera]
metres_per_pixel = "100um"
"""


def cli_run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    try:
        code = cli.main(list(argv))
    except SystemExit as exc:  # the argument parser refuses a path that is not a file
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def assert_one_line_refusal(code: int, err: str, *needles: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, err


# ---- bounded inputs ------------------------------------------------------------------


@pytest.mark.parametrize(
    "replace, field",
    [
        (('ramp_rate = "1kV/s"', 'ramp_rate = "1e-300V/s"'), "voltage.ramp_rate"),
        (('steps = ["0kV", "0.5kV", "1kV", "1.5kV"]', 'start = "0kV"\nstop = "2kV"\nstep = "1mV"'), "voltage"),
        (('steps = ["0kV", "0.5kV", "1kV", "1.5kV"]', 'start = "0kV"\nstop = "2kV"\nstep = "1e-300V"'), "voltage"),
        (('thickness = "100um"', 'thickness = "1e-300m"'), "specimen.thickness"),
        (('thickness = "100um"', 'thickness = "1e300m"'), "specimen.thickness"),
        (('modulus = "0.8MPa"', 'modulus = "1e300Pa"'), "specimen.modulus"),
        (('radius = "16mm"', 'radius = "1e-300m"'), "specimen.radius"),
        (('dwell = "0.5s"', 'dwell = "2d"'), "voltage.dwell"),
        (('dwell = "0.5s"', 'dwell = "1e9s"'), "voltage.dwell"),
        (("frames_per_step = 1", "frames_per_step = true"), "frames_per_step"),
        (("[settling]", '[safety]\npoll_interval = "1us"\n[settling]'), "safety.poll_interval"),
        (("[settling]", "[voltage.extra]\n[settling]"), "voltage.extra"),
    ],
)
def test_out_of_range_protocol_values_are_refused_at_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], replace: tuple[str, str], field: str
) -> None:
    protocol = write(tmp_path, "p.toml", PROTOCOL.replace(*replace))
    start = time.monotonic()
    code, _, err = cli_run(capsys, "check", str(protocol))
    assert time.monotonic() - start < 10.0  # refused, not built: 2e15 steps would never end
    assert_one_line_refusal(code, err, str(protocol), field)


@pytest.mark.parametrize(
    "replace, field",
    [
        (('metres_per_pixel = "100um"', 'metres_per_pixel = "1e-300m"'), "simulation.camera.metres_per_pixel"),
        (("seed = 2", "seed = -1"), "simulation.seed"),
        (("seed = 2", "seed = true"), "simulation.seed"),
        (
            ("[amplifier.voltage_monitor]", "[amplifier]\ngain_v_per_v = true\n[amplifier.voltage_monitor]"),
            "amplifier.gain_v_per_v",
        ),
        (
            ("[meter]", '[function_generator]\nvisa_library = "@nonexistent"\n[meter]'),
            "function_generator.visa_library",
        ),
    ],
)
def test_out_of_range_bench_values_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], replace: tuple[str, str], field: str
) -> None:
    protocol = write(tmp_path, "p.toml", PROTOCOL)
    assert replace[0] in BENCH
    bench = write(tmp_path, "bench.toml", BENCH.replace(*replace))
    code, _, err = cli_run(capsys, "check", str(protocol), "--bench", str(bench))
    assert_one_line_refusal(code, err, str(bench), field)


def test_the_pre_flight_checks_the_protocol_against_the_pressure_head(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    protocol = write(tmp_path, "p.toml", PROTOCOL.replace('pressure = "1.37kPa"', 'pressure = "3.5kPa"'))
    code, _, err = cli_run(capsys, "check", str(protocol))
    assert_one_line_refusal(code, err, "outside the bench's pressure_head range")
    bench = write(tmp_path, "bench.toml", BENCH + "[pressure_head]\nmax_position_steps = 100000\n")
    code, _, err = cli_run(capsys, "check", str(write(tmp_path, "q.toml", PROTOCOL)), "--bench", str(bench))
    assert_one_line_refusal(code, err, "outside its travel")


@pytest.mark.parametrize("kind", ["binary", "latin-1", "folder", "nul", "deep"])
def test_unreadable_files_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str) -> None:
    path: Any = tmp_path / "p.toml"
    if kind == "binary":
        path.write_bytes(bytes(range(256)) * 4)
    elif kind == "latin-1":
        path.write_bytes(PROTOCOL.replace("hardening", "h\xe4rtung").encode("latin-1"))
    elif kind == "folder":
        path.mkdir()
    elif kind == "nul":
        path = str(path) + "\x00.toml"
    else:
        path.write_text("name = " + "[" * 2000 + "]" * 2000)
    code, _, err = cli_run(capsys, "check", str(path))
    assert code == 2 and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err


def test_a_huge_bench_time_does_not_make_the_plant_spin() -> None:
    """t + 0.02 == t at 5e301 s: the slewing amplifier must still integrate in finite steps."""
    clock = VirtualClock()
    plant = Plant(PlantSettings.from_bench(load_bench(None)), clock)
    plant.set_interlock(True)
    clock.sleep(5e301)  # what a 1e-300 V/s ramp asked for, before validation refused it
    plant.set_generator(1.0, True, float("inf"))  # the next ramp point: the output slews
    worker = threading.Thread(target=lambda: clock.sleep(1e286), daemon=True)  # the least step t can take
    worker.start()
    worker.join(5.0)
    assert not worker.is_alive()
    assert plant.hv_output_v == pytest.approx(500.0)


# ---- the run folder ------------------------------------------------------------------


def test_two_runs_claiming_one_folder_at_the_same_moment(tmp_path: Path) -> None:
    target = tmp_path / "same"
    barrier = threading.Barrier(8)
    outcomes: list[str] = []

    def claim() -> None:
        barrier.wait()
        try:
            claim_run_dir(target)
            outcomes.append("claimed")
        except UsageError as exc:
            outcomes.append(str(exc))

    threads = [threading.Thread(target=claim) for _ in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert outcomes.count("claimed") == 1
    assert all("already holds a run" in o for o in outcomes if o != "claimed")


@pytest.mark.parametrize("kind", ["old_events", "a_file", "in_proc"])
def test_an_unusable_out_folder_is_refused_before_the_bench_opens(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, kind: str
) -> None:
    opened = []
    monkeypatch.setattr("dea_bench.bench.specimen_change.BenchSession", lambda *a: opened.append(a))
    out: Path | str = tmp_path / "out"
    if kind == "old_events":
        out.mkdir()  # type: ignore[union-attr]
        (out / "events.jsonl").write_text('{"kind": "old"}\n')  # type: ignore[operator]
    elif kind == "a_file":
        out.write_text("not a folder")  # type: ignore[union-attr]
    else:
        out = "/proc/dea-bench-test/run"
    protocol = write(tmp_path, "p.toml", PROTOCOL)
    code, _, err = cli_run(capsys, "run", str(protocol), "--out", str(out))
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not opened
    if kind == "old_events":
        assert sorted(p.name for p in out.iterdir()) == ["events.jsonl"]  # type: ignore[union-attr]


def test_a_run_that_would_not_fit_on_the_disk_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    class Usage:
        free = 1_000_000  # 1 MB: less than the frames of four 640 x 480 steps, twice

    monkeypatch.setattr("dea_bench.run.record.shutil.disk_usage", lambda path: Usage())
    protocol = write(tmp_path, "p.toml", PROTOCOL)
    bench = write(tmp_path, "bench.toml", BENCH)
    code, _, err = cli_run(capsys, "run", str(protocol), "--bench", str(bench), "--out", str(tmp_path / "run"))
    assert_one_line_refusal(code, err, "only 1 MB are free", "frames =")
    assert not (tmp_path / "run").exists()


def test_frame_policies() -> None:
    every = FramePolicy.parse("every 3", 10)
    assert [i for i in range(10) if every.keep(i, "ok")] == [0, 3, 6, 9]
    assert every.keep(4, "warn:deviation")
    assert not FramePolicy.parse("none", 10).keep(0, "warn:deviation")
    assert FramePolicy.parse("on_warning", 10).planned_frames(10) == 0
    auto = FramePolicy.parse("auto", 10_000)
    assert auto.planned_frames(10_000) == 1000 and FramePolicy.parse("auto", 31).planned_frames(31) == 31


@pytest.fixture(scope="module")
def api() -> ModelApi:
    return ModelApi.default()


def _library_run(tmp_path: Path, api: ModelApi, protocol_text: str, during: Any = None) -> tuple[Any, Path]:
    protocol_path = write(tmp_path, "p.toml", protocol_text)
    write(tmp_path, "bench.toml", BENCH)
    protocol = load_protocol(protocol_path)
    clock = VirtualClock()
    bench = open_bench(load_bench(tmp_path / "bench.toml"), clock, protocol.membrane(0.016))
    run_dir = claim_run_dir(tmp_path / "run")
    recorder = Recorder(
        run_dir,
        protocol_path=protocol_path,
        protocol_text=protocol.text,
        bench_path=None,
        bench_text=None,
        columns=COLUMNS,
    )
    if during is not None:
        fired: list[bool] = []

        def listener(t_from: float, t_to: float) -> None:
            if not fired and bench.plant.hv_output_v > 900.0:
                fired.append(True)
                during(run_dir)

        clock.add_listener(listener)
    try:
        result = run_protocol(protocol, bench, recorder, clock, threading.Event(), api=api)
        clock.sleep(0.5)
        assert bench.plant.hv_output_v <= 30.0
    finally:
        bench.close()
    return result, run_dir


@pytest.mark.parametrize("how", ["deleted", "replaced"])
def test_a_record_file_deleted_or_replaced_mid_run_is_restored_and_stops_the_run(
    tmp_path: Path, api: ModelApi, how: str
) -> None:
    def damage(run_dir: Path) -> None:
        (run_dir / "steps.csv").unlink()
        if how == "replaced":
            (run_dir / "steps.csv").write_text("someone else's file\n")

    result, run_dir = _library_run(tmp_path, api, PROTOCOL, damage)
    assert (result.status, result.reason, result.exit_code) == ("failed", "record_lost", 1)
    rows = read_steps(run_dir)
    assert [float(r["voltage_set_v"]) for r in rows] == [0.0, 500.0, 1000.0]  # nothing lost, the file rebuilt
    info = read_run(run_dir)
    assert info["steps_recorded"] == 3 and f"steps.csv was {how}" in info["record_damage"][0]


def test_frames_every_two_keeps_half_the_frames(tmp_path: Path, api: ModelApi) -> None:
    result, run_dir = _library_run(
        tmp_path, api, PROTOCOL.replace("frames_per_step = 1", 'frames_per_step = 1\nframes = "every 2"')
    )
    assert result.exit_code == 0
    rows = read_steps(run_dir)
    assert [r["frame"] for r in rows] == ["frames/step-0000.png", "", "frames/step-0002.png", ""]
    assert sorted(p.name for p in (run_dir / "frames").iterdir()) == ["step-0000.png", "step-0002.png"]


# ---- Ctrl-C at start-up ----------------------------------------------------------------


def test_ctrl_c_while_the_bench_opens_is_one_line_and_leaves_no_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def interrupted(*args: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr("dea_bench.bench.specimen_change.BenchSession", interrupted)
    code, _, err = cli_run(capsys, "run", str(write(tmp_path, "p.toml", PROTOCOL)), "--out", str(tmp_path / "run"))
    assert code == 130 and "Traceback" not in err and "interrupted" in err
    assert not (tmp_path / "run").exists()


def test_ctrl_c_while_the_record_starts_still_ends_safe_with_a_record(
    tmp_path: Path, api: ModelApi, monkeypatch: pytest.MonkeyPatch
) -> None:
    def interrupted() -> dict:
        raise KeyboardInterrupt

    monkeypatch.setattr("dea_bench.run.record.software_versions", interrupted)
    result, run_dir = _library_run(tmp_path, api, PROTOCOL)
    assert (result.status, result.reason) == ("aborted", "interrupted")
    assert read_run(run_dir)["status"] == "aborted"


# ---- fuzzing the loaders ----------------------------------------------------------------

_VALUES = st.one_of(
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(["", "16", "16mm", "-1kV", "1e308V", "3 kV", "nan", "inf", "0.8", "mmH2O", "\x00", "é" * 50]),
    st.lists(st.integers(-5, 5), max_size=3),
    st.dictionaries(st.sampled_from(["a", "radius", "steps"]), st.integers(0, 3), max_size=2),
)


def _toml_value(value: Any) -> str:
    import json
    import math

    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"


def _mutate(text: str, data: st.DataObject) -> str:
    lines = text.splitlines()
    assignments = [i for i, line in enumerate(lines) if "=" in line and not line.lstrip().startswith("#")]
    for _ in range(data.draw(st.integers(1, 3))):
        i = data.draw(st.sampled_from(assignments))
        key = lines[i].split("=", 1)[0].strip()
        action = data.draw(st.sampled_from(["value", "drop", "rename"]))
        if action == "value":
            lines[i] = f"{key} = {_toml_value(data.draw(_VALUES))}"
        elif action == "drop":
            lines[i] = ""
        else:
            lines[i] = f"{key}_typo = 1"
    return "\n".join(lines) + "\n"


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_fuzzed_protocol_files_exit_0_or_2_never_a_traceback(tmp_path_factory: Any, data: st.DataObject) -> None:
    source = ROOT / "protocols" / data.draw(st.sampled_from(["default-sweep.toml", "paper-fig5c-radius.toml"]))
    path = tmp_path_factory.mktemp("fuzz") / "p.toml"
    path.write_text(_mutate(source.read_text(), data), encoding="utf-8")
    _assert_exit_0_or_2(["check", str(path)])


@settings(max_examples=30, deadline=None)
@given(data=st.data())
def test_fuzzed_bench_files_exit_0_or_2_never_a_traceback(tmp_path_factory: Any, data: st.DataObject) -> None:
    path = tmp_path_factory.mktemp("fuzz") / "bench.toml"
    path.write_text(_mutate((ROOT / "benches" / "simulated.toml").read_text(), data), encoding="utf-8")
    _assert_exit_0_or_2(["check", str(ROOT / "protocols" / "default-sweep.toml"), "--bench", str(path)])


def _assert_exit_0_or_2(argv: list[str]) -> None:
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli.main(argv)
        except SystemExit as exc:
            code = int(exc.code or 0)
    assert code in (0, 2), err.getvalue()
    assert "Traceback" not in err.getvalue()
    if code == 2:
        assert err.getvalue().strip(), "a refusal says why"


# ---- report on a damaged folder ---------------------------------------------------------


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: Any) -> Path:
    folder = tmp_path_factory.mktemp("finished")
    code = cli.main(["run", str(ROOT / "protocols" / "default-sweep.toml"), "--out", str(folder / "run")])
    assert code == 0
    return folder / "run"


@pytest.mark.parametrize(
    "damage, expected",
    [
        ("no_steps", "steps.csv is missing"),
        ("torn_row", "damaged row(s) left out"),
        ("no_frame", "frame(s) named in steps.csv are missing"),
        ("bad_event", "unreadable line(s) left out"),
        ("killed", "did not finish"),
    ],
)
def test_report_on_a_damaged_folder_says_what_is_missing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], finished_run: Path, damage: str, expected: str
) -> None:
    import json
    import shutil

    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    if damage == "no_steps":
        (run / "steps.csv").unlink()
    elif damage == "torn_row":
        text = (run / "steps.csv").read_text()
        (run / "steps.csv").write_text(text[: len(text) - 60])  # the last row cut short, as by a full disk
    elif damage == "no_frame":
        (run / "frames" / "step-0003.png").unlink()
    elif damage == "bad_event":
        with open(run / "events.jsonl", "a", encoding="utf-8") as handle:
            handle.write('{"kind": "half a li\n')
    else:
        info = json.loads((run / "run.json").read_text())
        (run / "run.json").write_text(json.dumps(info | {"status": "running", "end_time": None}))
    code, out, err = cli_run(capsys, "report", str(run))
    assert code == 0 and "Traceback" not in err, err
    assert any(line.startswith("record: ") and expected in line for line in out.splitlines()), out


def test_report_on_an_unreadable_run_json_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], finished_run: Path
) -> None:
    import shutil

    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    (run / "run.json").write_text("{garbage")
    code, _, err = cli_run(capsys, "report", str(run))
    assert_one_line_refusal(code, err, "run.json: unreadable")


# ---- measure's inputs ------------------------------------------------------------------


def _png_header_only(path: Path, width: int, height: int) -> Path:
    """A PNG whose header claims width x height pixels, with almost no data behind it."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(b"\0" * 10)) + chunk(b"IEND", b"")
    )
    return path


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--pipe-radius", "1e308m"], "--pipe-radius"),
        (["--pipe-radius", "16mm", "--profile", "100000000"], "--profile"),
        (["--pipe-radius", "16mm", "--metres-per-pixel", "1e-300"], "--metres-per-pixel"),
    ],
)
def test_measure_flags_are_bounded(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], needle: str
) -> None:
    import cv2
    import numpy as np

    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), np.full((480, 640), 190, np.uint8))
    code, _, err = cli_run(capsys, "measure", str(image), *extra)
    assert_one_line_refusal(code, err, needle)


def test_measure_refuses_an_image_whose_header_claims_40000_by_40000(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:

    path = _png_header_only(tmp_path / "huge.png", 40_000, 40_000)
    code, _, err = cli_run(capsys, "measure", str(path), "--pipe-radius", "16mm")
    assert_one_line_refusal(code, err, str(path), "larger than any camera frame")


def test_a_live_display_that_fails_cannot_stop_the_run(tmp_path: Path, api: ModelApi) -> None:
    """The terminal goes away mid-run (SSH dropped, `| head` closed the pipe): the run goes on,
    finishes its record and ends with the bench safe."""
    from dea_bench.run.live import PlainLive

    class ClosedTerminal(io.StringIO):
        def write(self, text: str) -> int:
            if self.getvalue().count("\n") >= 3:
                raise BrokenPipeError(32, "Broken pipe")
            return super().write(text)

    protocol_path = write(tmp_path, "p.toml", PROTOCOL)
    write(tmp_path, "bench.toml", BENCH)
    protocol = load_protocol(protocol_path)
    clock = VirtualClock()
    bench = open_bench(load_bench(tmp_path / "bench.toml"), clock, protocol.membrane(0.016))
    run_dir = claim_run_dir(tmp_path / "run")
    recorder = Recorder(
        run_dir,
        protocol_path=protocol_path,
        protocol_text=protocol.text,
        bench_path=None,
        bench_text=None,
        columns=COLUMNS,
    )
    try:
        result = run_protocol(
            protocol, bench, recorder, clock, threading.Event(), api=api, live=PlainLive(ClosedTerminal())
        )
        clock.sleep(0.5)
        assert bench.plant is not None and bench.plant.hv_output_v <= 30.0
    finally:
        bench.close()
    assert (result.status, result.exit_code) == ("completed", 0)
    assert read_run(run_dir)["status"] == "completed" and len(read_steps(run_dir)) == 4
