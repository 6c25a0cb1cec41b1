"""The live page (dea_bench.run.live_page), headless: a dry run on the built-in simulated bench
serves its state, frame, the kind's panel and the trace on 127.0.0.1 while it runs, for a
balloon sweep, a wave and a strip study alike, and its Stop stops the run as Ctrl-C does
(HV off verified, the record says who)."""

from __future__ import annotations

import json
import shutil
import subprocess
import urllib.request
from pathlib import Path

import pytest

from dea_bench.core.clock import VirtualClock
from dea_bench.run.record import read_events, read_run
from dea_bench.session import RunOutcome, execute_run
from sim_helpers import quick_protocol

pytestmark = pytest.mark.e2e  # whole dry runs (conftest.py: MARKERS)
PNG = b"\x89PNG\r\n\x1a\n"


def get(url: str) -> bytes:
    with urllib.request.urlopen(url, timeout=10) as reply:  # noqa: S310 (127.0.0.1 only)
        return bytes(reply.read())


@pytest.fixture
def pages(monkeypatch: pytest.MonkeyPatch) -> list:
    """Every LivePage the session makes during the test, in order."""
    import dea_bench.run.live_page as module

    made: list = []
    original = module.LivePage

    class Recording(original):  # type: ignore[misc, valid-type]
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(module, "LivePage", Recording)
    return made


def run_with_page(tmp_path: Path, on_step) -> RunOutcome:
    protocol = tmp_path / "p.toml"
    protocol.write_text(quick_protocol("page", '"0kV", "0.5kV", "1kV", "1.5kV", "2kV"'), encoding="utf-8")
    outcome = execute_run(protocol, None, tmp_path / "run", clock=VirtualClock(), view=0, on_step=on_step)
    assert isinstance(outcome, RunOutcome)
    return outcome


def test_the_page_shows_the_run_while_it_runs(tmp_path: Path, pages: list) -> None:
    seen: dict = {}

    def on_step(row: dict) -> None:  # asked in the middle of the run, as a browser would
        if row["step"] == 2:
            url = pages[0].url
            seen["state"] = json.loads(get(url + "state.json"))
            seen["html"] = get(url).decode()
            seen["pngs"] = [get(url + name) for name in ("frame.png", "panel.png", "trace.png")]

    outcome = run_with_page(tmp_path, on_step)
    assert outcome.status == "completed"
    assert seen["state"]["steps"] >= 2 and seen["state"]["total"] == 5
    assert "Stop" in seen["html"] and "no substitute for" in seen["html"] and "apex against voltage" in seen["html"]
    assert seen["state"]["text"].splitlines()[1].startswith("last step 2: V set 1.00 kV")
    assert all(png.startswith(PNG) and len(png) > 2000 for png in seen["pngs"])
    outcome.window.close()


def test_stop_on_the_page_stops_the_run_with_hv_off_verified(tmp_path: Path, pages: list) -> None:
    def on_step(row: dict) -> None:
        if row["step"] == 1:
            request = urllib.request.Request(pages[0].url + "stop", method="POST")
            with urllib.request.urlopen(request, timeout=10) as reply:  # noqa: S310
                assert json.loads(reply.read())["stopping"]

    outcome = run_with_page(tmp_path, on_step)
    info = read_run(outcome.run_dir)
    assert (outcome.status, outcome.reason) == ("aborted", "stop_requested")
    assert info["hv_off"]["verified"] and "live page" in info["detail"]
    assert [e for e in read_events(outcome.run_dir) if e["kind"] == "abort"][0]["detail"].startswith("stopped by")
    assert outcome.result.steps_completed < 5
    outcome.window.close()


BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


@pytest.mark.skipif(
    not any(shutil.which(b) for b in BROWSERS),
    reason="no headless Chromium here (Debian: apt-get install chromium): the page's screenshot test needs one",
)
def test_a_real_browser_draws_the_page(tmp_path: Path, pages: list) -> None:
    """Headless Chromium loads the page after the run: the DOM it built carries the state, and
    the screenshot shows the red Stop, the frame's dark dome and the plots."""
    import cv2

    browser = next(shutil.which(b) for b in BROWSERS if shutil.which(b))
    outcome = run_with_page(tmp_path, lambda row: None)
    shot = tmp_path / "page.png"
    command = [
        browser,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--no-first-run",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--window-size=1400,1000",
    ]
    dom = subprocess.run([*command, "--dump-dom", pages[0].url], check=True, timeout=60, capture_output=True)
    assert "page: 5 of 5 steps; run completed: all 5 steps measured" in dom.stdout.decode(), dom.stdout.decode()[-900:]
    subprocess.run([*command, f"--screenshot={shot}", pages[0].url], check=True, timeout=60, capture_output=True)
    image = cv2.imread(str(shot))
    assert image is not None and image.shape[:2] == (1000, 1400)
    blue, green, red = (image[..., i].astype(int) for i in range(3))
    stop_red = (red > 180) & (green < 40) & (blue < 40)
    assert stop_red[:150].sum() > 2000, "no Stop button in the page's top"  # the button, ~130 x 60 px
    dome = image[150:700, :700].max(axis=2) < 60  # the grease, darker than any backdrop
    assert dome.sum() > 20_000, "no dome in the frame (an image that did not load shows its alt text)"
    plotted_blue = (blue > 150) & (red < 80) & (green > 80) & (green < 150)  # matplotlib's tab:blue lines
    assert plotted_blue[:, 700:].sum() > 300 and plotted_blue[650:].sum() > 300, "a plot is missing"
    outcome.window.close()


def test_the_command_serves_the_page_and_says_where(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    from dea_bench.cli import main

    protocol = tmp_path / "p.toml"
    protocol.write_text(quick_protocol("page", '"0kV", "1kV"'), encoding="utf-8")
    with caplog.at_level("WARNING", logger="dea_bench.run.live_page"):
        assert main(["run", str(protocol), "--out", str(tmp_path / "run"), "--view", "0"]) == 0
    assert any("live page: http://127.0.0.1:" in record.getMessage() for record in caplog.records)
    with pytest.raises(SystemExit) as refused:  # argparse's usage error
        main(["run", str(protocol), "--out", str(tmp_path / "run2"), "--view", "70000"])
    assert refused.value.code == 2


CYCLIC = """
kind = "cyclic"
name = "page-wave"
pressure = "1.37kPa"
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[[steps]]
waveform = "square"
low = "0kV"
high = "1.5kV"
frequency = "1Hz"
cycles = 3
frames_per_cycle = 4
"""

UNIAXIAL = """
kind = "uniaxial"
name = "page-strips"
frames_per_step = 1
[[samples]]
thickness = "100um"
[load]
mass = "5g"
[voltage]
steps = ["0kV", "1kV", "2kV"]
dwell = "1s"
ramp_rate = "1kV/s"
ramp_step = "250V"
"""


@pytest.mark.parametrize(
    "text, title, line",
    [
        (CYCLIC, "apex against time", "last step 0 (square at 1 Hz, peak 1.50 kV): apex measured"),
        (UNIAXIAL, "thickness strain against (V/t)^2", "last step 2: sample t100um, repeat 0, V set 2.00 kV"),
    ],
    ids=["cyclic", "uniaxial"],
)
def test_every_kind_has_its_page(tmp_path: Path, pages: list, text: str, title: str, line: str) -> None:
    """A wave's and a strip study's page: the frame, the kind's own panel, the trace, the state."""
    seen: dict = {}

    def on_step(row: dict) -> None:
        if "state" not in seen and (row["step"] >= 1 or "cycle" in row):
            url = pages[0].url
            seen["html"] = get(url).decode()
            seen["pngs"] = [get(url + name) for name in ("frame.png", "panel.png", "trace.png")]
            seen["state"] = json.loads(get(url + "state.json"))

    protocol = tmp_path / "p.toml"
    protocol.write_text(text, encoding="utf-8")
    outcome = execute_run(protocol, None, tmp_path / "run", clock=VirtualClock(), view=0, on_step=on_step)
    assert isinstance(outcome, RunOutcome) and outcome.status == "completed", outcome
    assert title in seen["html"]
    assert all(png.startswith(PNG) and len(png) > 2000 for png in seen["pngs"])
    state = json.loads(get(pages[0].url + "state.json"))  # after the run: the last step's line
    assert any(text.startswith(line) for text in state["text"].splitlines()), state["text"]
    outcome.window.close()


def test_the_panel_reads_only_whole_rows_of_the_record(tmp_path: Path) -> None:
    from dea_bench.run.live_page import _steps_tail

    path = tmp_path / "steps.csv"
    path.write_text("step,apex_measured_m\n0,0.001\n1,0.002\n2,0.00", encoding="utf-8")  # row 2 being written
    assert [r["step"] for r in _steps_tail(path)] == ["0", "1"]
    assert [r["apex_measured_m"] for r in _steps_tail(path, max_bytes=16)] == ["0.002"]  # row 0 cut: left out
    assert [r["step"] for r in _steps_tail(path, max_bytes=14)] == ["1"]  # starts on row 1: nothing cut
    assert _steps_tail(tmp_path / "none.csv") == []


def test_the_trace_reads_the_tail_of_the_monitor_log_only(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import dea_bench.run.live_page as module

    path = tmp_path / "monitor.csv"
    rows = "".join(f"{t * 0.01:.2f},1000.0,999.0,1e-7\n" for t in range(20000))  # 200 s at 100 Hz
    path.write_text("time_s,voltage_set_v,voltage_monitor_v,current_a\n" + rows + "200.00,10", encoding="utf-8")
    trace = module._monitor_tail(path, window_s=60.0)
    assert trace is not None and trace["time_s"][-1] == pytest.approx(199.99)  # the row being written left out
    assert trace["time_s"][0] == pytest.approx(139.99)  # the last minute
    monkeypatch.setattr(module, "MONITOR_TAIL_BYTES", 10 * 26)
    short = module._monitor_tail(path, window_s=60.0)
    assert short is not None and 8 <= short["time_s"].size <= 10  # only the tail was read
