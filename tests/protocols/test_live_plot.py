"""`run --plot`: the live window under Xvfb, checked from a screenshot against the recorded rows;
and without a display the run goes on and says so."""

from __future__ import annotations

import csv
import json
import os
import select
import shutil
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from dea_bench.cli import main
from dea_bench.run.live import guarded_callback

ROOT = Path(__file__).resolve().parents[2]
PROTOCOL = """
name = "live-plot"
pressure = "1.37kPa"
frames_per_step = 1
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
start = "0kV"
stop = "2kV"
step = "0.5kV"
dwell = "0.5s"
"""

# Runs the protocol with the live plot on the display in $DISPLAY, then grabs the screen.
SCRIPT = textwrap.dedent(
    """
    import json, os, sys
    import dea_bench as db
    from dea_bench.protocols.balloon.live_plot import LivePlot, display_problem
    from matplotlib.colors import to_hex
    from PIL import ImageGrab

    assert display_problem() is None, display_problem()
    protocol = db.load_protocol(sys.argv[1])
    plot = LivePlot.for_protocol(protocol)
    outcome = db.run_protocol(protocol, sys.argv[4], out=sys.argv[2], live=plot)
    widget = plot.fig.canvas.get_tk_widget()
    widget.update()
    ImageGrab.grab(xdisplay=os.environ["DISPLAY"]).save(sys.argv[3])
    # Where the axes are on the screen, only to crop away the legend's sample marker.
    box = plot.ax.get_window_extent()
    height = plot.fig.canvas.get_width_height(physical=True)[1]
    x0, y0 = widget.winfo_rootx(), widget.winfo_rooty()
    print(json.dumps({
        "status": outcome.status,
        "axes": [x0 + box.x0, y0 + height - box.y1, x0 + box.x1, y0 + height - box.y0],
        "colour": to_hex(plot.series["0"][0].get_color()),
    }))
    """
)


@pytest.fixture
def xvfb_display() -> Iterator[str]:
    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.skip("Xvfb is not installed (Debian: apt-get install xvfb): the live-plot window needs a display")
    read_fd, write_fd = os.pipe()
    server = subprocess.Popen(
        [exe, "-displayfd", str(write_fd), "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
        pass_fds=[write_fd],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write_fd)
    try:
        # Xvfb writes its display number once it accepts clients: no polling, no sleep.
        ready, _, _ = select.select([read_fd], [], [], 30.0)
        number = os.read(read_fd, 32).decode().strip() if ready else ""
        if not number:
            pytest.skip("Xvfb did not start")
        yield f":{number}"
    finally:
        os.close(read_fd)
        server.terminate()
        server.wait(timeout=10)


def _blobs(mask: np.ndarray) -> np.ndarray:
    """Return the centroids (x, y) of marker-sized blobs: the opening removes the thin line."""
    opened = cv2.morphologyEx(mask, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5)))
    count, _, stats, centroids = cv2.connectedComponentsWithStats(opened)
    return np.array([centroids[k] for k in range(1, count) if stats[k, cv2.CC_STAT_AREA] >= 10])


def test_the_live_window_shows_every_row_where_the_data_puts_it(tmp_path: Path, xvfb_display: str) -> None:
    protocol = tmp_path / "live.toml"
    protocol.write_text(PROTOCOL)
    (tmp_path / "script.py").write_text(SCRIPT)
    shot, run_dir = tmp_path / "screen.png", tmp_path / "run"
    env = {**os.environ, "DISPLAY": xvfb_display, "MPLBACKEND": "TkAgg"}
    done = subprocess.run(
        [sys.executable, str(tmp_path / "script.py"), str(protocol), str(run_dir), str(shot)]
        + [str(ROOT / "benches" / "simulated.toml")],
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    info = json.loads(done.stdout.strip().splitlines()[-1])
    assert info["status"] == "completed"
    with open(run_dir / "steps.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    volts = np.array([float(r["voltage_set_v"]) for r in rows])

    def apex(row: dict[str, str], stem: str) -> float:  # metres, from either column convention
        return float(row[f"{stem}_m"]) if f"{stem}_m" in row else float(row[f"{stem}_mm"]) * 1e-3

    measured = np.array([apex(r, "apex_measured") for r in rows])
    predicted = np.array([apex(r, "apex_predicted") for r in rows])
    assert np.min(np.abs(measured - predicted)) > 0.1 * np.ptp(predicted)  # the two can be told apart

    screen = cv2.imread(str(shot))
    x0, y0, x1, y1 = (int(round(v)) for v in info["axes"])
    axes = screen[y0 + 2 : y1 - 2, x0 + 2 : x1 - 2]  # inside the spines
    bgr = np.array([int(info["colour"][k : k + 2], 16) for k in (5, 3, 1)])  # "#1f77b4" -> B, G, R
    mask = (np.abs(axes.astype(int) - bgr).max(axis=2) < 40).astype(np.uint8)
    centres = _blobs(mask)
    assert len(centres) == len(rows)  # one marker per recorded row, nothing else in that colour
    centres = centres[np.argsort(centres[:, 0])]
    # The markers are the rows up to the axes' linear map, which we fit, not read from the plot.
    kx, bx = np.polyfit(volts, centres[:, 0], 1)
    ky, by = np.polyfit(measured, centres[:, 1], 1)
    assert kx > 0 and ky < 0  # voltage to the right, deflection up
    assert np.max(np.abs(kx * volts + bx - centres[:, 0])) < 1.5
    assert np.max(np.abs(ky * measured + by - centres[:, 1])) < 1.5
    # The predicted line runs through the predicted values: check between the markers.
    for k in range(len(rows) - 1):
        x = kx * (volts[k] + volts[k + 1]) / 2 + bx
        y = ky * (predicted[k] + predicted[k + 1]) / 2 + by
        near = mask[int(y) - 3 : int(y) + 4, int(x) - 3 : int(x) + 4]
        assert near.any(), f"no predicted line between steps {k} and {k + 1}"


def test_run_plot_opens_the_window_and_waits_for_it_once_the_record_is_complete(
    tmp_path: Path, xvfb_display: str
) -> None:
    protocol = tmp_path / "live.toml"
    protocol.write_text(PROTOCOL.replace('stop = "2kV"', 'stop = "0.5kV"'))
    run_dir = tmp_path / "run"
    env = {**os.environ, "DISPLAY": xvfb_display, "MPLBACKEND": "TkAgg"}
    command = [sys.executable, "-m", "dea_bench", "run", str(protocol), "--plot", "--out", str(run_dir)]
    process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        while True:  # read stderr until the command says it waits for the window
            ready, _, _ = select.select([process.stderr], [], [], 120.0)
            line = process.stderr.readline() if ready else ""
            if not line:
                break
            lines.append(line)
            if "close the plot window to finish" in line:
                break
        assert any("close the plot window to finish" in line for line in lines), "".join(lines)
        assert not any("running without the plot window" in line for line in lines)
        assert process.poll() is None  # still showing the window
        record = json.loads((run_dir / "run.json").read_text())
        assert record["status"] == "completed" and record["steps_completed"] == 2
    finally:
        process.terminate()
        process.wait(timeout=30)


def test_without_a_display_the_run_says_so_and_goes_on(tmp_path: Path, monkeypatch, capsys, caplog) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    protocol = tmp_path / "live.toml"
    protocol.write_text(PROTOCOL.replace('stop = "2kV"', 'stop = "0.5kV"'))
    if not sys.platform.startswith("linux"):
        pytest.skip("display detection by DISPLAY is the Linux case")
    assert main(["run", str(protocol), "--plot", "--out", str(tmp_path / "run")]) == 0
    assert "no display (DISPLAY is not set); running without the plot window" in caplog.text
    assert "run completed" in capsys.readouterr().out


def test_a_failing_callback_is_logged_once_and_left_out(caplog) -> None:
    calls: list[int] = []

    def broken(row: dict) -> None:
        calls.append(row["step"])
        raise RuntimeError("plot bug")

    guarded = guarded_callback(broken)
    for i in range(3):
        guarded({"step": i})
    assert calls == [0]
    assert caplog.text.count("on_step callback failed") == 1
    assert guarded_callback(None) is None


def test_the_calibrated_prediction_is_a_dashed_line_in_the_case_colour() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dea_bench.protocols.balloon.live_plot import LivePlot
    from dea_bench.protocols.balloon.rundata import AXES

    plot = LivePlot(AXES["voltage"], "t")
    plot.start(3, 10.0, 0.0)
    rows = [  # recorded out of voltage order; the first step has no calibrated prediction yet
        {"case": 0, "voltage_set_v": 0.0, "apex_predicted_m": 7.0e-3, "apex_measured_m": 7.1e-3},
        {"case": 0, "voltage_set_v": 2000.0, "apex_predicted_m": 8.0e-3, "apex_calibrated_m": 8.2e-3},
        {"case": 0, "voltage_set_v": 1000.0, "apex_predicted_m": 7.4e-3, "apex_calibrated_m": 7.5e-3},
    ]
    try:
        for row in rows:
            plot.step(row, 0.0)
        measured, predicted, calibrated, _ = plot.series["0"]
        assert calibrated.get_linestyle() == "--" and predicted.get_linestyle() == "-"
        assert calibrated.get_color() == predicted.get_color() == measured.get_color()
        np.testing.assert_allclose(calibrated.get_xdata(), [0.0, 1.0, 2.0])
        np.testing.assert_allclose(calibrated.get_ydata(), [np.nan, 7.5, 8.2])
        np.testing.assert_allclose(predicted.get_ydata(), [7.0, 7.4, 8.0])
        labels = [text.get_text() for text in plot.ax.get_legend().get_texts()]
        assert "predicted, calibrated E" in labels
    finally:
        plt.close(plot.fig)
