"""Lifetime tables from run folders: one specimen per run, failed or right-censored, with its
time at voltage (and cycles) to that end. Any protocol kind's run folder will do.

What is read, and in this order (docs/lifetime.md; the cyclic kind writes the first ones):

- run.json `status`, `reason`: status "aborted" with reason "breakdown" is a failure;
  any other finished run ("completed"; "aborted" for a stop, a rupture, an instrument
  fault; "failed") is a survivor, right-censored where it ended, its reason shown. A run
  whose run.json still says "created", "running" or "claimed" did not finish (killed or
  crashed): its specimen's fate is unknown, and it is refused.
- the time: run.json `time_at_voltage_s` (a number) if present; else the last non-empty
  `time_at_voltage_s` of steps.csv; else bench time: the last steps.csv row's `time_s`
  (for a breakdown, run.json's `bench_time_end_s` where later: the run ended at the
  breakdown) minus run.json's `bench_time_start_s` (0 if absent). Bench time counts
  everything from the run's start (filling the dome included), so it is an upper bound on
  the time at voltage; the cyclic kind writes `time_at_voltage_s` (docs/cyclic.md).
- the cycles: run.json `cycles`, else the last non-empty `cycles` of steps.csv; else none.
- the specimen's name: run.json `metadata.sample` if given, else the run folder's name;
  the condition: run.json `protocol_name` (a mix is reported, not refused).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

UNFINISHED = ("created", "running", "claimed")


@dataclass(frozen=True)
class LifetimeRow:
    """One specimen: `failed` (breakdown) or censored at `time_s`, with its `cycles` if recorded."""

    specimen: str
    run_dir: Path
    failed: bool
    time_s: float
    time_source: str  # "run.json time_at_voltage_s", "steps.csv time_at_voltage_s" or "bench time"
    cycles: float | None
    status: str
    reason: str
    protocol: str
    detail: str = ""  # run.json's detail: what the signature saw (current over the limit, a collapse)

    @property
    def ended(self) -> str:
        """How the specimen's test ended, as the table prints it."""
        return "failed: breakdown" if self.failed else f"censored: {self.status} ({self.reason or '-'})"

    def to_json(self) -> dict[str, Any]:
        return {
            "specimen": self.specimen,
            "run_dir": str(self.run_dir),
            "failed": self.failed,
            "time_s": self.time_s,
            "time_source": self.time_source,
            "cycles": self.cycles,
            "status": self.status,
            "reason": self.reason,
            "protocol": self.protocol,
            "detail": self.detail,
        }


def run_folders(paths: Iterable[Path]) -> tuple[list[Path], list[str]]:
    """Each path that holds a run.json, or else its subfolders that do (sorted); problems for the rest."""
    found: list[Path] = []
    problems: list[str] = []
    for path in paths:
        path = Path(path)
        if not path.is_dir():
            problems.append(f"{path}: not a folder")
        elif (path / "run.json").exists():
            found.append(path)
        else:
            inner = sorted(p for p in path.iterdir() if p.is_dir() and (p / "run.json").exists())
            if not inner:
                problems.append(f"{path}: no run.json in it nor in any folder inside it")
            found.extend(inner)
    return found, problems


def _number(value: Any) -> float | None:
    if value is None or value == "" or isinstance(value, bool):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _last(rows: list[dict[str, str]], column: str) -> float | None:
    for row in reversed(rows):
        value = _number(row.get(column))
        if value is not None:
            return value
    return None


def read_lifetime(run_dir: Path) -> LifetimeRow:
    """Read one run folder's specimen; ValueError naming the folder and the field on bad input."""
    run_dir = Path(run_dir)
    info_path = run_dir / "run.json"
    if not info_path.is_file():
        raise ValueError(f"{run_dir}: no run.json")
    try:
        info = json.loads(info_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{info_path}: not readable JSON ({exc})") from None
    except RecursionError:
        raise ValueError(f"{info_path}: not readable JSON (nested too deep to read)") from None
    if not isinstance(info, dict):
        raise ValueError(f"{info_path}: not a JSON object")
    status, reason = str(info.get("status", "")), str(info.get("reason", "") or "")
    if status in UNFINISHED or not status:
        raise ValueError(f"{run_dir}: status {status!r}: run did not finish (killed or crashed): its end is unknown")
    rows: list[dict[str, str]] = []
    steps = run_dir / "steps.csv"
    if steps.is_file():
        try:
            with steps.open(newline="", encoding="utf-8") as handle:
                rows = list(csv.DictReader(handle))
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise ValueError(f"{steps}: not readable CSV ({exc})") from None
    failed = status == "aborted" and reason == "breakdown"
    time_s, source = _number(info.get("time_at_voltage_s")), "run.json time_at_voltage_s"
    if time_s is None:
        time_s, source = _last(rows, "time_at_voltage_s"), "steps.csv time_at_voltage_s"
    if time_s is None:
        source = "bench time"
        end_s = _last(rows, "time_s")
        bench_end_s = _number(info.get("bench_time_end_s"))
        if failed and bench_end_s is not None:
            end_s = bench_end_s if end_s is None else max(end_s, bench_end_s)
        if end_s is None:
            raise ValueError(
                f"{run_dir}: no time: neither run.json's time_at_voltage_s nor a steps.csv row "
                "(time_at_voltage_s or time_s)" + (" nor bench_time_end_s" if failed else "")
            )
        time_s = end_s - (_number(info.get("bench_time_start_s")) or 0.0)
    if not (time_s > 0.0):
        raise ValueError(f"{run_dir}: time at voltage {time_s!r} s ({source}) is not > 0")
    cycles = _number(info.get("cycles"))
    if cycles is None:
        cycles = _last(rows, "cycles")
    metadata = info.get("metadata")
    sample = metadata.get("sample") if isinstance(metadata, dict) else None
    return LifetimeRow(
        specimen=str(sample) if sample else run_dir.name,
        run_dir=run_dir,
        failed=failed,
        time_s=float(time_s),
        time_source=source,
        cycles=cycles,
        status=status,
        reason=reason,
        protocol=str(info.get("protocol_name", "") or ""),
        detail=str(info.get("detail", "") or ""),
    )


def lifetime_table(run_dirs: Iterable[Path | str]) -> tuple[list[LifetimeRow], list[str]]:
    """Every specimen of `run_dirs` (run folders, or folders of them), and a problem line for
    each folder that could not be read (the rows leave it out)."""
    folders, problems = run_folders(Path(p) for p in run_dirs)
    rows = []
    for folder in folders:
        try:
            rows.append(read_lifetime(folder))
        except ValueError as exc:
            problems.append(str(exc))
    return rows, problems
