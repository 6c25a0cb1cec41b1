"""A recorded run read back for the report: SI columns, what was swept, branches, the abort.

`load_run(run_dir)` reads run.json, steps.csv, events.jsonl and (when the run folder has
one) monitor.csv, and works out what a reader of the plots needs: which variable the
run swept (voltage as in the paper's Fig. 7, pipe radius as in Fig. 5c, pressure as in
Fig. 5d), the series (one per case, or per fixed radius/pressure), the up and down
branches of a voltage sweep, where an abort happened, and how the run ended (a run
killed outright still says "running" in run.json: it did not finish).

steps.csv columns are SI with the unit in the name (`apex_measured_m`); folders recorded
before the apex columns were in metres (`apex_measured_mm`) are read too.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dea_bench.core.errors import RecordLost
from dea_bench.core.pathnames import path_problem
from dea_bench.protocols.balloon.row import COLUMNS, TEXT_COLUMNS
from dea_bench.run.record import (
    BUILT_IN_BENCH,
    DAMAGED,
    check_record,
    read_csv_rows,
    read_events,
    read_run,
    read_steps,
)

# The apex columns, by stem: steps.csv has <stem>_m (older folders <stem>_mm).
APEX_STEMS = (
    "apex_predicted",
    "apex_measured",
    "apex_uncertainty",
    "error",
    "apex_calibrated",  # the live calibration's prediction and the band (empty: none)
    "apex_predicted_low",
    "apex_predicted_high",
)
# The number columns read back as floats (the apex columns apart: an old folder has them in mm).
NUMBER_COLUMNS = tuple(c for c in COLUMNS if c not in TEXT_COLUMNS and not any(c == f"{stem}_m" for stem in APEX_STEMS))
UNFINISHED = ("running", "created", "claimed")  # run.json never got its final status
# A run whose only early ends were cases ended after a live calibration (see live_calibration).
CASE_END_REASON = "margin_after_calibration"


@dataclass(frozen=True)
class SweepAxis:
    """The variable a run swept: its steps.csv column and how to show it."""

    name: str  # "voltage", "radius", "pressure" or "step"
    column: str
    label: str
    scale: float  # SI -> shown unit
    unit: str

    def show(self, value_si: float) -> str:
        """Return `value_si` in the shown unit, e.g. "2.4 kV"."""
        return f"{value_si * self.scale:g} {self.unit}".strip()


AXES = {
    "voltage": SweepAxis("voltage", "voltage_set_v", "voltage V (kV)", 1e-3, "kV"),
    "radius": SweepAxis("radius", "radius_m", "pipe radius a (mm)", 1e3, "mm"),
    "pressure": SweepAxis("pressure", "pressure_set_pa", "pressure p (kPa)", 1e-3, "kPa"),
    "step": SweepAxis("step", "step", "step", 1.0, ""),
}


@dataclass(frozen=True)
class Series:
    """Rows drawn as one colour: a case, or every case at one fixed radius and pressure."""

    label: str
    rows: np.ndarray  # indices into the run's rows
    radius_m: float
    pressure_pa: float
    voltage_v: float  # the fixed voltage of a radius or pressure sweep (first row's otherwise)


@dataclass(frozen=True)
class AbortMark:
    """Where and why a run stopped early, for the plots."""

    status: str
    reason: str
    detail: str
    time_s: float | None  # bench time of the abort event
    x: float | None  # on the sweep axis, SI
    where: str  # e.g. "at 2.4 kV" or "after step 23"


@dataclass
class RunData:
    """One run folder's record, with SI arrays (NaN = no value) and what the plots need."""

    run_dir: Path
    info: dict[str, Any]
    rows: list[dict[str, str]]
    columns: dict[str, np.ndarray]
    events: list[dict[str, Any]]
    monitor: dict[str, np.ndarray] | None
    axis: SweepAxis = field(init=False)
    series: list[Series] = field(init=False)
    branch: np.ndarray = field(init=False)  # "up" or "down" per row

    def __post_init__(self) -> None:
        self.axis = choose_axis(self.columns)
        self.series = make_series(self.columns, self.axis)
        self.branch = branches(self.columns, self.axis)

    @property
    def x(self) -> np.ndarray:
        """Return the swept variable per row, SI."""
        return self.columns[self.axis.column]

    @property
    def status(self) -> str:
        return str(self.info.get("status") or "unknown")

    @property
    def finished(self) -> bool:
        """False when run.json still says "running": the process was killed or crashed."""
        return self.status not in UNFINISHED

    @property
    def simulated(self) -> bool:
        """True when the run was on a simulated bench (the record's flag, else the bench file)."""
        flag = self.info.get("simulated")
        if isinstance(flag, bool):
            return flag
        bench = self.info.get("bench") or {}
        if bench.get("path") == BUILT_IN_BENCH:
            return True
        try:
            return "simulation" in tomllib.loads(bench.get("content") or "")
        except (tomllib.TOMLDecodeError, RecursionError):  # a bench text in run.json that does not read
            return False

    def status_line(self) -> str:
        """Return how the run ended, in words ("did not finish (killed or crashed)" if so)."""
        if not self.finished:
            return f"did not finish (killed or crashed): {self.last_step_text()}"
        reason = str(self.info.get("reason") or "")
        detail = str(self.info.get("detail") or "")
        if self.status == "completed":
            return "completed" + (f": {detail}" if detail else "")
        text = self.status + (f": {reason}" if reason and reason != self.status else "")
        return text + (f" ({detail})" if detail else "")

    def short_status(self) -> str:
        """Return the end in a few words: "completed", "aborted: breakdown", "did not finish"."""
        if not self.finished:
            return "did not finish (killed or crashed)"
        reason = str(self.info.get("reason") or "")
        return self.status + (f": {reason}" if reason and reason != self.status else "")

    def last_step_text(self) -> str:
        """Return what was recorded, e.g. "3 of 31 steps recorded, the last step 2 at V = 0.2 kV, ..."."""
        planned = self.info.get("steps_planned", "?")
        if not self.rows:
            return f"no step recorded of {planned}"
        i = len(self.rows) - 1
        time_s = self.columns["time_s"][i]
        when = f", bench time {time_s:.1f} s" if math.isfinite(time_s) else ""
        return (
            f"{len(self.rows)} of {planned} steps recorded, the last step {self.rows[i].get('step', i)} at "
            f"V = {AXES['voltage'].show(self.columns['voltage_set_v'][i])}, "
            f"a = {AXES['radius'].show(self.columns['radius_m'][i])}, "
            f"p = {AXES['pressure'].show(self.columns['pressure_set_pa'][i])}{when}"
        )

    def abort(self) -> AbortMark | None:
        """Return where and why the run stopped early, or None if it completed."""
        if self.status == "completed":
            return None
        event = next((e for e in reversed(self.events) if e.get("kind") == "abort"), None)
        if event is None and self.finished and self.case_ends() and self.info.get("reason") == CASE_END_REASON:
            return None  # not stopped: cases were ended early (`case_ends`), the others ran
        end = next((e for e in reversed(self.events) if e.get("kind") == "run_end"), None)
        time_s = _float((event or end or {}).get("time_s"))
        reason = str(self.info.get("reason") or (event or {}).get("reason") or self.status)
        detail = str(self.info.get("detail") or (event or {}).get("detail") or "")
        if not self.finished:
            reason, detail = "did not finish", self.last_step_text()
        x, where = self._abort_position(event, time_s)
        return AbortMark(self.status, reason, detail, time_s, x, where)

    def fit_rows(self) -> np.ndarray:
        """Return a bool per row: True where the row's step was a point of a live calibration
        fit (run.json `specimen_fit`: one entry per fit, naming its step; with `calibrate =
        "running"` every measured step is one), so its calibrated prediction is not
        independent of its own measurement."""
        fits = self.info.get("specimen_fit") or []
        fitted = {(int(f["case"]), int(f["step"])) for f in fits if "step" in f and "error" not in f}
        return np.array([(_int(r.get("case")), _int(r.get("step"))) in fitted for r in self.rows], dtype=bool)

    def case_ends(self) -> list[dict[str, Any]]:
        """Return the cases the run ended early and went on (their `case_ended` events, in order)."""
        return [e for e in self.events if e.get("kind") == "case_ended"]

    def _abort_position(self, event: dict[str, Any] | None, time_s: float | None) -> tuple[float | None, str]:
        if not self.rows:
            return None, "before the first step"
        statuses = [r.get("step_status", "") for r in self.rows]
        flagged = [i for i, s in enumerate(statuses) if s.startswith("abort:")]
        if flagged:  # the step that tripped it was recorded (deviation, rupture)
            i = flagged[-1]
            return float(self.x[i]), f"at step {self.rows[i].get('step')}, {self.axis.show(self.x[i])}"
        if self.axis.name == "voltage":
            setpoint_v = _float((event or {}).get("voltage_set_v"))
            if setpoint_v is None and time_s is not None:
                setpoint_v = self.monitor_setpoint_at(time_s)
            if setpoint_v is not None:
                return setpoint_v, f"at {self.axis.show(setpoint_v)}"
        i = len(self.rows) - 1
        return float(self.x[i]), f"after step {self.rows[i].get('step')} ({self.axis.show(self.x[i])})"

    def planned_x(self) -> np.ndarray | None:
        """Return the swept variable of every planned step (SI), from the protocol in run.json.

        None when run.json has no balloon protocol text that validates (an old or a
        uniaxial record); the plots then show only what was recorded.
        """
        text = (self.info.get("protocol") or {}).get("content") or ""
        try:
            from dea_bench.core.units import FILE_CONTEXT
            from dea_bench.protocols.balloon.protocol import BalloonProtocol, ProtocolFile

            spec = ProtocolFile.model_validate(tomllib.loads(text), context=FILE_CONTEXT)
            modulus_pa = float((self.info.get("specimen") or {}).get("youngs_modulus_pa") or 1e6)
            steps = BalloonProtocol(spec, Path("protocol.toml"), text, modulus_pa).steps()
        except Exception:  # not a balloon protocol we can read: nothing planned to show
            return None
        by_axis = {"voltage": "voltage_v", "radius": "radius_m", "pressure": "pressure_pa", "step": "index"}
        return np.array([float(getattr(step, by_axis[self.axis.name])) for step in steps])

    def monitor_setpoint_at(self, time_s: float) -> float | None:
        """Return the monitor trace's last setpoint before `time_s`, V (None without a trace).

        Strictly before: a sample at the abort's own time may already show the HV off.
        """
        if self.monitor is None or "voltage_set_v" not in self.monitor:
            return None
        t, setpoint = self.monitor["time_s"], self.monitor["voltage_set_v"]
        before = np.flatnonzero((t < time_s - 1e-6) & np.isfinite(setpoint))
        return float(setpoint[before[-1]]) if before.size else None


def load_run(run_dir: Path | str) -> RunData:
    """Read a run folder (run.json, steps.csv, events.jsonl, monitor.csv if any)."""
    run_dir = Path(run_dir)
    info = read_run(run_dir)
    rows = read_steps(run_dir)
    return RunData(run_dir, info, rows, si_columns(rows), read_events(run_dir), read_monitor(run_dir))


def si_columns(rows: list[dict[str, str]]) -> dict[str, np.ndarray]:
    """Return the numeric columns of steps.csv as float arrays in SI (NaN for an empty cell).

    The apex columns are read from `<stem>_m`, or from an older folder's `<stem>_mm`.
    """
    out = {name: np.array([_cell(r.get(name)) for r in rows], dtype=float) for name in NUMBER_COLUMNS}
    for stem in APEX_STEMS:
        metres = [_cell(r.get(f"{stem}_m")) for r in rows]
        millimetres = [_cell(r.get(f"{stem}_mm")) * 1e-3 for r in rows]
        out[f"{stem}_m"] = np.where(np.isfinite(metres), metres, millimetres) if rows else np.zeros(0)
    return out


def choose_axis(columns: dict[str, np.ndarray]) -> SweepAxis:
    """Return the swept variable: voltage if it varies, else radius or pressure, else the step."""
    distinct = {name: _distinct(columns[AXES[name].column]) for name in ("voltage", "radius", "pressure")}
    if distinct["voltage"] > 1:
        return AXES["voltage"]
    if distinct["radius"] > 1 or distinct["pressure"] > 1:
        return AXES["radius"] if distinct["radius"] >= distinct["pressure"] else AXES["pressure"]
    return AXES["step"] if len(columns["step"]) > 1 else AXES["voltage"]


def make_series(columns: dict[str, np.ndarray], axis: SweepAxis) -> list[Series]:
    """Group the rows into series: per case for a voltage sweep, else per fixed value of the
    variables not swept (one series for the paper's Figs. 5c and 5d)."""
    n = len(columns["step"])
    if n == 0:
        return []
    if axis.name in ("voltage", "step"):
        keys = [("case", columns["case"][i]) for i in range(n)]
    else:
        other = "pressure_set_pa" if axis.name == "radius" else "radius_m"
        keys = [(other, _round(columns[other][i])) for i in range(n)]
    out = []
    for key in dict.fromkeys(keys):
        index = np.array([i for i in range(n) if keys[i] == key])
        first = index[0]
        radius_m, pressure_pa = float(columns["radius_m"][first]), float(columns["pressure_set_pa"][first])
        voltage_v = float(columns["voltage_set_v"][first])
        if axis.name == "radius":
            label = f"p = {AXES['pressure'].show(pressure_pa)}"
        elif axis.name == "pressure":
            label = f"a = {AXES['radius'].show(radius_m)}"
        else:
            label = f"a = {AXES['radius'].show(radius_m)}, p = {AXES['pressure'].show(pressure_pa)}"
        if axis.name in ("radius", "pressure") and voltage_v > 0:
            label += f", V = {AXES['voltage'].show(voltage_v)}"
        out.append(Series(label, index, radius_m, pressure_pa, voltage_v))
    return out


def branches(columns: dict[str, np.ndarray], axis: SweepAxis) -> np.ndarray:
    """Return "up" or "down" per row: the direction the voltage moved to reach it in its case.

    A voltage equal to the case's previous one keeps the previous direction; the first
    row of each case is "up". Only a voltage sweep has a down branch.
    """
    n = len(columns["step"])
    out = np.full(n, "up", dtype=object)
    if axis.name != "voltage":
        return out
    voltage, case = columns["voltage_set_v"], columns["case"]
    for i in range(1, n):
        if case[i] != case[i - 1]:
            continue
        if voltage[i] < voltage[i - 1]:
            out[i] = "down"
        elif voltage[i] == voltage[i - 1]:
            out[i] = out[i - 1]
    return out


# The monitor trace's columns, and the names other writers may give them.
_MONITOR_NAMES = {
    "time_s": ("time_s", "bench_time_s", "t_s"),
    "voltage_set_v": ("voltage_set_v", "setpoint_v", "voltage_setpoint_v"),
    "voltage_monitor_v": ("voltage_monitor_v", "monitor_v", "voltage_measured_v"),
    "current_a": ("current_a", "current_monitor_a", "current_measured_a"),
}


def read_monitor(run_dir: Path) -> dict[str, np.ndarray] | None:
    """Return monitor.csv (bench time, setpoint, voltage monitor, current) as SI arrays, or None.

    The column names follow steps.csv (`time_s`, `voltage_set_v`, `voltage_monitor_v`,
    `current_a`); a file without a time column, or with no rows, is treated as absent; its
    torn rows are left out; RecordLost when it is a folder or cannot be read.
    """
    rows = read_csv_rows(Path(run_dir), "monitor.csv")
    if not rows:
        return None
    header = list(rows[0])
    out: dict[str, np.ndarray] = {}
    for name, aliases in _MONITOR_NAMES.items():
        column = next((a for a in aliases if a in header), None)
        if column is not None:
            out[name] = np.array([_cell(r.get(column)) for r in rows], dtype=float)
    return out if "time_s" in out else None


def _cell(text: str | None) -> float:
    if text in (None, ""):
        return math.nan
    try:
        return float(text)
    except ValueError:
        return math.nan


def _float(value: Any) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _int(value: Any) -> int | None:
    number = _float(value)
    return None if number is None else int(number)


def _round(value: float) -> float:
    """Round to 9 significant digits, so 0.016 and 0.016000000000000004 are one value."""
    return float(f"{value:.9g}") if math.isfinite(value) else value


def _distinct(values: np.ndarray) -> int:
    return len({_round(v) for v in values if math.isfinite(v)})


@dataclass(frozen=True)
class RunSummary:
    """One line of `dea-bench runs`: a run folder, how it ended, what it ran, its largest error."""

    folder: Path
    run_id: str
    status: str  # "completed", "aborted: breakdown", "did not finish (killed or crashed)", ...
    protocol: str
    steps_recorded: int
    steps_planned: int | None
    max_abs_error_m: float | None
    start_time: str
    simulated: bool
    damage: tuple[str, ...] = ()  # what `check_record` found missing or damaged (what is listed is what is left)

    def to_json(self) -> dict[str, Any]:
        """Return the summary as JSON-ready values (the folder as text)."""
        return {
            "folder": str(self.folder),
            "run_id": self.run_id,
            "status": self.status,
            "protocol": self.protocol,
            "steps_recorded": self.steps_recorded,
            "steps_planned": self.steps_planned,
            "max_abs_error_m": self.max_abs_error_m,
            "start_time": self.start_time,
            "simulated": self.simulated,
            "damage": list(self.damage),
        }


def summarize_run(run_dir: Path) -> RunSummary:
    """Return the `runs` line of one run folder; RecordLost naming the file and what is wrong
    when its record cannot be read (run.json missing, a folder, not JSON, a field of the wrong
    type; steps.csv or events.jsonl a folder), ValueError for anything else it cannot read."""
    try:
        data = load_run(run_dir)
        damage = tuple(check_record(Path(run_dir), unfinished=False))
        error = data.columns["error_m"]
        planned = data.info.get("steps_planned")
        return RunSummary(
            folder=Path(run_dir),
            run_id=str(data.info.get("run_id") or ""),
            status=data.short_status(),
            protocol=str(data.info.get("protocol_name") or "?"),
            # a cyclic run records a row per frame: its steps are the distinct step numbers
            steps_recorded=len({r.get("step") for r in data.rows})
            if data.info.get("kind") == "cyclic"
            else len(data.rows),
            steps_planned=int(planned) if isinstance(planned, int) else None,
            max_abs_error_m=float(np.nanmax(np.abs(error))) if np.isfinite(error).any() else None,
            start_time=str(data.info.get("start_time") or ""),
            simulated=data.simulated,
            damage=damage,
        )
    except (OSError, ValueError, TypeError, KeyError, AttributeError, IndexError) as exc:
        raise ValueError(f"{run_dir}: unreadable record: {type(exc).__name__}: {exc}") from None


# The files of a run folder besides run.json: a folder that holds one of them and no run.json
# is a run folder whose run.json was lost; a folder with none of them is no run's, passed by.
RECORD_FILES = ("steps.csv", "events.jsonl", "monitor.csv")


def _holds(folder: Path, name: str) -> bool:
    return os.path.lexists(folder / name)  # a run.json that is a folder or a broken link is there, damaged


def list_runs(folder: Path | str) -> tuple[list[RunSummary], list[str]]:
    """Return the runs in `folder` (its subfolders with a run.json, oldest first) and one line
    for each folder whose record cannot be read: its run.json missing where the folder holds
    steps.csv, events.jsonl or monitor.csv, a folder, not JSON, a field of the wrong type, ...
    A run folder itself lists alone."""
    folder = Path(folder)
    if any(_holds(folder, name) for name in ("run.json", *RECORD_FILES)):
        candidates = [folder]
    else:
        try:
            candidates = sorted(p for p in folder.iterdir() if p.is_dir())
        except OSError as exc:
            return [], [f"{folder}: {path_problem(exc)}: its runs cannot be listed"]
    runs, problems = [], []
    for path in candidates:
        if not _holds(path, "run.json"):
            found = [name for name in RECORD_FILES if _holds(path, name)]
            if found:
                problems.append(f"{path / 'run.json'}: missing, where the folder holds {', '.join(found)}: {DAMAGED}")
            continue
        try:
            runs.append(summarize_run(path))
        except (ValueError, RecordLost) as exc:
            problems.append(str(exc))
    runs.sort(key=lambda run: (run.start_time, str(run.folder)))
    return runs, problems
