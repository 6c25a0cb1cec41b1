"""`dea-bench run --view`: a live page of a run on http://127.0.0.1:PORT/, and its Stop.

The page shows the latest frame with what the vision found on it, the kind's own panel
(a `LivePanel`: a balloon sweep's apex against voltage with the prediction and its band, a
wave's apex against time, a strip's thickness strain against (V/t)^2), the voltage
setpoint, monitor and current against bench time from the watchdog's trace (monitor.csv),
the step count and the last warnings; it refreshes itself once a second. Its one control,
Stop, does what Ctrl-C does: the run's next poll aborts `stop_requested` (the record says
the page stopped it), the HV is removed and verified off, and the run's record is
finished. It is no substitute for the amplifier's own HV switch.

Nothing here runs in the step loop but a list append and a reference kept: the plots are
drawn by the server's thread when the page asks (matplotlib's Agg canvas, no pyplot), from
the tails of steps.csv and monitor.csv (as recorded, flushed row by row) and the latest
frame. The server listens on 127.0.0.1 only and serves GET requests, plus POST /stop; it
lives as long as the process (a run's window may stay open after the run ends).
"""

from __future__ import annotations

import csv
import html
import io
import json
import logging
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

REFRESH_MS = 1000
TAIL_BYTES = 1 << 20  # the panel reads the last MiB of steps.csv: a lifetime test's rows stay cheap
MONITOR_TAIL_BYTES = 4 << 20  # about a minute of the watchdog's trace at 1 kHz
TRACE_WINDOW_S = 60.0  # the trace panel's last minute of bench time
STOPPED_BY = "the live page's Stop button"
PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>dea-bench: {name}</title>
<style>body{{font-family:sans-serif;margin:1em}} img{{max-width:49%;border:1px solid #ccc}}
#stop{{font-size:1.3em;background:#c00;color:#fff;padding:.4em 1.2em;border:0}}
pre{{background:#f4f4f4;padding:.5em}}</style></head>
<body><h2>{name} <button id="stop" onclick="stopRun()">Stop</button></h2>
<p>Stop removes the HV through the software (as Ctrl-C does); it is no substitute for the
amplifier's own HV switch.</p>
<pre id="state">{state}</pre>
<img id="frame" src="frame.png" alt="latest frame"> <img id="panel" src="panel.png" alt="{panel}">
<img id="trace" src="trace.png" alt="HV and current">
<script>
// Each picture asks for its next copy only once the last has arrived: a server slower than the
// refresh (a loaded machine draws a panel in over a second) is never asked for two at once.
function reload(img){{ img.src = img.id + ".png?t=" + Date.now(); }}
for (const id of ["frame","panel","trace"]) {{
  const img = document.getElementById(id);
  img.onload = img.onerror = () => setTimeout(() => reload(img), {refresh});
  if (img.complete) setTimeout(() => reload(img), {refresh});  // arrived before this ran
}}
function refresh(){{
  fetch("state.json").then(r => r.json()).then(s => {{
    document.getElementById("state").textContent = s.text; }});
}}
function stopRun(){{ fetch("stop", {{method: "POST"}}).then(refresh); }}
setInterval(refresh, {refresh});
</script></body></html>
"""


@dataclass(frozen=True)
class LivePanel:
    """What a protocol kind shows on its live page: `title` (the panel's alt text), `draw(ax, rows)`
    on a matplotlib Axes from the recorded rows (dicts of steps.csv's strings), `describe(row)`
    the latest row in one line, and `overlay(image, measurement)` the frame with what the vision
    found drawn on it (None: the frame as grabbed)."""

    title: str
    draw: Callable[[Any, list[dict[str, str]]], None]
    describe: Callable[[dict[str, str]], str]
    overlay: Callable[[Any, Any], Any] | None = None


class LivePage:
    """A live display (start, tick, step, event, frame, stop) that serves the page; `url` once started."""

    def __init__(self, name: str, run_dir: Path, stop_event: threading.Event, panel: LivePanel, port: int = 0) -> None:
        self.name = name
        self.panel = panel
        self.run_dir = Path(run_dir)
        self.stop_event = stop_event
        self._lock = threading.Lock()
        self.steps = 0  # rows the step hook has seen (the panel reads the record itself)
        self.last_row: dict[str, Any] | None = None
        self.events: deque[str] = deque(maxlen=8)
        self.total_steps = 0
        self.status = "running"
        self._frame: tuple[Any, Any] | None = None
        self._server = ThreadingHTTPServer(("127.0.0.1", port), _handler(self))
        self._server.daemon_threads = True
        self.url = f"http://127.0.0.1:{self._server.server_address[1]}/"
        self._thread = threading.Thread(target=self._server.serve_forever, name="live-page", daemon=True)
        self._thread.start()
        log.warning("live page: %s (Stop there removes the HV as Ctrl-C does)", self.url)

    # ---- the live display's hooks (the step loop's thread: keep them cheap) -----------------
    def start(self, total_steps: int, duration_s: float, now_s: float, planned_ends_s: Any = None) -> None:
        with self._lock:
            self.total_steps = total_steps

    def tick(self, now_s: float) -> None:
        """Bench time moved on: nothing to do (the page reads the trace itself)."""

    def step(self, row: dict[str, Any], now_s: float) -> None:
        with self._lock:
            self.steps += 1
            self.last_row = dict(row)

    def event(self, kind: str, data: dict[str, Any], now_s: float) -> None:
        with self._lock:
            self.events.append(f"{now_s:.1f} s {kind}: {data.get('detail') or data.get('reason') or ''}".rstrip(": "))

    def frame(self, image: Any, measurement: Any) -> None:
        with self._lock:
            self._frame = (image, measurement)

    def stop(self, status: str, reason: str, detail: str) -> None:
        with self._lock:
            said = [status] if reason == status else [status, reason]  # "completed: completed" once
            self.status = ": ".join(["run " + said[0], *said[1:], detail])

    closing_note = "the live page stops with this command"

    def close(self) -> None:
        """Stop serving."""
        self._server.shutdown()
        self._server.server_close()

    def wait_closed(self) -> None:
        """The command's end: the run is over and recorded, the page stops (nothing to wait for)."""
        self.close()

    # ---- what the page asks for (the server's threads) ----------------------------------------
    def stop_run(self) -> None:
        """Stop the run as Ctrl-C would: the next poll aborts stop_requested, HV off verified."""
        self.stop_event.stopped_by = STOPPED_BY  # type: ignore[attr-defined]
        self.stop_event.set()
        log.warning("live page: Stop pressed")

    def state(self) -> dict[str, Any]:
        with self._lock:
            last = self.last_row
            lines = [f"{self.name}: {self.steps} of {self.total_steps} steps; {self.status}"]
            if last is not None:
                lines.append(self.panel.describe(last))
            lines += list(self.events)
            return {"steps": self.steps, "total": self.total_steps, "status": self.status, "text": "\n".join(lines)}

    def html(self) -> bytes:
        """The page, with the state as of now (a first paint is not a step behind)."""
        return PAGE.format(
            name=html.escape(self.name),
            refresh=REFRESH_MS,
            panel=html.escape(self.panel.title),
            state=html.escape(self.state()["text"]),
        ).encode()

    def frame_png(self) -> bytes:
        import cv2

        with self._lock:
            latest = self._frame
        if latest is None:
            return _text_png("no frame yet")
        image, measurement = latest
        overlay = self.panel.overlay
        drawn = overlay(image, measurement) if overlay is not None and measurement is not None else np.asarray(image)
        ok, encoded = cv2.imencode(".png", drawn)
        return bytes(encoded) if ok else _text_png("frame not encodable")

    def panel_png(self) -> bytes:
        """The kind's panel (a balloon's apex against voltage, a wave's apex against time...)."""
        rows = _steps_tail(self.run_dir / "steps.csv")
        fig, ax = _figure()
        if not rows:
            ax.text(0.5, 0.5, "no step yet", ha="center", transform=ax.transAxes)
            return _png(fig)
        self.panel.draw(ax, rows)
        return _png(fig)

    def trace_png(self) -> bytes:
        trace = _monitor_tail(self.run_dir / "monitor.csv", TRACE_WINDOW_S)
        fig, ax = _figure()
        if trace is None:
            ax.text(0.5, 0.5, "no monitor trace yet (HV not enabled)", ha="center", transform=ax.transAxes)
            return _png(fig)
        t = trace["time_s"]
        ax.plot(t, trace["voltage_set_v"] / 1e3, color="0.4", label="setpoint")
        ax.plot(t, trace["voltage_monitor_v"] / 1e3, label="voltage monitor")
        ax.set_xlabel("bench time (s)")
        ax.set_ylabel("HV (kV)")
        current = ax.twinx()
        current.plot(t, trace["current_a"] * 1e6, color="tab:orange", lw=0.8, label="current")
        current.set_ylabel("current (uA)")
        handles = ax.get_legend_handles_labels()[0] + current.get_legend_handles_labels()[0]
        ax.legend(handles=handles, loc="upper left", fontsize=8)
        return _png(fig)


def _handler(page: LivePage) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # noqa: N802 (the http.server API)
            path = self.path.split("?", 1)[0]
            routes = {
                "/": (
                    page.html,
                    "text/html; charset=utf-8",
                ),
                "/state.json": (lambda: json.dumps(page.state()).encode(), "application/json"),
                "/frame.png": (page.frame_png, "image/png"),
                "/panel.png": (page.panel_png, "image/png"),
                "/trace.png": (page.trace_png, "image/png"),
            }
            if path not in routes:
                self.send_error(404)
                return
            make, content_type = routes[path]
            try:
                body = make()
            except Exception as exc:  # a drawing that fails must not take the page down
                log.warning("live page: %s failed: %s", path, exc)
                self.send_error(500, str(exc))
                return
            self.send_response(200)
            self.send_header("Content-Type", content_type)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def do_POST(self) -> None:  # noqa: N802
            if self.path.split("?", 1)[0] != "/stop":
                self.send_error(404)
                return
            page.stop_run()
            body = b'{"stopping": true}'
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, format: str, *args: Any) -> None:  # the run's terminal stays the run's
            log.debug("live page: " + format, *args)

    return Handler


def _figure() -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.0, 4.0), dpi=90)
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot(1, 1, 1)


def _png(fig: Any) -> bytes:
    buffer = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buffer, format="png")
    return buffer.getvalue()


def _text_png(text: str) -> bytes:
    fig, ax = _figure()
    ax.text(0.5, 0.5, text, ha="center", transform=ax.transAxes)
    ax.set_axis_off()
    return _png(fig)


def column(rows: list[dict[str, Any]], name: str) -> np.ndarray:
    """The column `name` of `rows` as floats, NaN where empty (for drawing only)."""
    return np.array([np.nan if r.get(name) in (None, "") else float(r[name]) for r in rows], dtype=float)


def _steps_tail(path: Path, max_bytes: int = TAIL_BYTES) -> list[dict[str, str]]:
    """The complete rows in the last `max_bytes` of a steps.csv (see `_csv_tail`)."""
    return _csv_tail(path, "step", max_bytes)


def _csv_tail(path: Path, key: str, max_bytes: int) -> list[dict[str, str]]:
    """The complete rows with a `key` in the last `max_bytes` of a CSV file (its header from the
    first line); a row still being written (no newline yet) is left for the next refresh."""
    try:
        with open(path, "rb") as handle:
            header = handle.readline()
            size = handle.seek(0, io.SEEK_END)
            start = max(len(header), size - max_bytes)
            handle.seek(start - 1)
            body = handle.read()  # from the byte before the tail: a newline there means no row is cut
    except OSError:
        return []
    body = body[body.find(b"\n") + 1 :]  # the end of the header, or of a cut row
    body = body[: body.rfind(b"\n") + 1]
    text = (header + body).decode("utf-8", errors="replace")
    return [row for row in csv.DictReader(io.StringIO(text, newline="")) if row.get(key)]


def _monitor_tail(path: Path, window_s: float) -> dict[str, np.ndarray] | None:
    """The trace's last `window_s` of bench time (None: no trace yet), from the file's tail:
    a lifetime test's monitor.csv grows by megabytes an hour and is never read whole."""
    rows = _csv_tail(path, "time_s", MONITOR_TAIL_BYTES)
    if not rows:
        return None
    trace = {name: column(rows, name) for name in ("time_s", "voltage_set_v", "voltage_monitor_v", "current_a")}
    keep = trace["time_s"] >= trace["time_s"][-1] - window_s
    return {name: values[keep] for name, values in trace.items()}


def kv(value: Any) -> str:
    """A voltage in V as kV text for the page ("-" when not recorded)."""
    return "-" if value in (None, "") else f"{float(value) / 1e3:.2f} kV"


def mm(value: Any) -> str:
    """A length in m as mm text for the page ("-" when not recorded)."""
    return "-" if value in (None, "") else f"{float(value) * 1e3:.3f} mm"
