"""The live page of a balloon run (dea_bench.protocols.balloon.live_page), headless: a dry run on
the built-in simulated bench serves its state, frame, apex and trace on 127.0.0.1 while it
runs, and its Stop stops the run as Ctrl-C does (HV off verified, the record says who)."""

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
    import dea_bench.protocols.balloon.live_page as module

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
            seen["pngs"] = [get(url + name) for name in ("frame.png", "apex.png", "trace.png")]

    outcome = run_with_page(tmp_path, on_step)
    assert outcome.status == "completed"
    assert seen["state"]["steps"] >= 2 and seen["state"]["total"] == 5
    assert "Stop" in seen["html"] and "no substitute for" in seen["html"]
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
    browser = next(shutil.which(b) for b in BROWSERS if shutil.which(b))
    outcome = run_with_page(tmp_path, lambda row: None)
    shot = tmp_path / "page.png"
    command = [
        browser,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        f"--screenshot={shot}",
        "--window-size=1400,1000",
    ]
    subprocess.run([*command, pages[0].url], check=True, timeout=60, capture_output=True)
    assert shot.read_bytes().startswith(PNG) and shot.stat().st_size > 20_000
    outcome.window.close()


def test_the_command_serves_the_page_and_says_where(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    from dea_bench.cli import main

    protocol = tmp_path / "p.toml"
    protocol.write_text(quick_protocol("page", '"0kV", "1kV"'), encoding="utf-8")
    with caplog.at_level("WARNING", logger="dea_bench.protocols.balloon.live_page"):
        assert main(["run", str(protocol), "--out", str(tmp_path / "run"), "--view", "0"]) == 0
    assert any("live page: http://127.0.0.1:" in record.getMessage() for record in caplog.records)
    with pytest.raises(SystemExit) as refused:  # argparse's usage error
        main(["run", str(protocol), "--out", str(tmp_path / "run2"), "--view", "70000"])
    assert refused.value.code == 2
