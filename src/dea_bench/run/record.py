"""The run record: one folder per run, every line synced to disk as it is written.

run.json (a run id, what ran, on what, with which calibration and software, on which
host, by whom, how it ended) is written atomically at the start with status "running"
and again at the end; a run killed outright leaves "running", which says it did not
finish. steps.csv (one row per measured step; SI, every column's unit in its name) and
events.jsonl (warnings and safety events) are flushed and fsync'ed after every line, so
a crash keeps every completed step. The columns are documented in docs/runs.md.
"""

from __future__ import annotations

import csv
import datetime as dt
import io
import json
import logging
import os
import platform
import queue
import shutil
import stat
import threading
import traceback
import uuid
from importlib import metadata
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from dea_bench.core.errors import RecordLost, UsageError
from dea_bench.core.fileio import write_text_atomic
from dea_bench.core.pathnames import path_problem
from dea_bench.run.provenance import code_commit, content_sha256

log = logging.getLogger(__name__)

BUILT_IN_BENCH = "built-in simulated bench"
# How long the end of a run waits for the frames still being written (wall time).
FRAME_FLUSH_TIMEOUT_S = 30.0
_PACKAGES = ("dea-bench", "numpy", "scipy", "opencv-python-headless", "pyvisa", "pyvisa-py", "pyserial", "pydantic")


def software_versions() -> dict[str, str]:
    """Return the versions of Python and the packages a run depends on."""
    versions = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def host_info() -> dict[str, str]:
    """Return the computer the run was made on: host name, OS, Python's build."""
    return {"name": platform.node(), "os": platform.platform(), "python": platform.python_implementation()}


def utc_now() -> str:
    """Return the wall-clock time now, ISO 8601 in UTC."""
    return dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds")


def default_run_dir(base: Path, protocol_name: str) -> Path:
    """Return base/<UTC timestamp>-<protocol name>, made unique if it exists."""
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    candidate = base / f"{stamp}-{protocol_name}"
    n = 1
    while candidate.exists():
        n += 1
        candidate = base / f"{stamp}-{protocol_name}-{n}"
    return candidate


# PNG level 1 of a grey camera frame: about 0.5 byte a pixel (measured on the simulated
# bench's frames: 635 kB at 1280 x 960); a colour camera writes three planes.
PNG_BYTES_PER_PIXEL = 0.55
ROW_BYTES = 400  # one steps.csv row, plus its events


def estimated_run_bytes(n_steps: int, frames: int, frame_px: int, colour: bool) -> int:
    """Rough size of a run folder in bytes: the rows and the kept frames (PNG)."""
    per_frame = frame_px * PNG_BYTES_PER_PIXEL * (3 if colour else 1)
    return int(n_steps * ROW_BYTES + (frames + 1) * per_frame)  # + the abort frame


def check_free_space(run_dir: Path, needed_bytes: int) -> None:
    """Raise UsageError when the disk under `run_dir` has less free space than the run needs (x2)."""
    free = shutil.disk_usage(run_dir).free
    if not (2 * needed_bytes <= free):  # margin: frames of warning steps, other writers
        raise UsageError(
            f"run folder {str(run_dir)!r}: the run needs about {needed_bytes / 1e6:.0f} MB and only "
            f'{free / 1e6:.0f} MB are free there: keep fewer frames (frames = "every N", "on_warning" or '
            '"none" in the protocol) or choose another --out'
        )


def claim_run_dir(run_dir: Path) -> Path:
    """Make `run_dir` this run's own folder, before any instrument is opened; return it.

    The folder is created if needed and claimed by creating its run.json exclusively
    (O_EXCL), so two runs started at the same moment with the same folder cannot both
    write into it. A folder that holds anything else already is refused: it is another
    run's, or not a run folder at all. Raises UsageError (one line) when the folder
    cannot be created, written or claimed.
    """
    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise UsageError(f"run folder {str(run_dir)!r} exists and is not a folder")
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"run folder {str(run_dir)!r} cannot be created: {exc.strerror or exc}") from None
    claim = run_dir / "run.json"
    try:
        fd = os.open(claim, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        raise UsageError(f"run folder {str(run_dir)!r} already holds a run (run.json): choose another") from None
    except OSError as exc:
        raise UsageError(f"run folder {str(run_dir)!r} is not writable: {exc.strerror or exc}") from None
    with os.fdopen(fd, "w", encoding="utf-8") as handle:
        json.dump({"status": "claimed", "pid": os.getpid(), "claimed_at": utc_now()}, handle)
        handle.write("\n")
    others = sorted(p.name for p in run_dir.iterdir() if p.name != "run.json")
    if others:
        claim.unlink()
        shown = ", ".join(others[:5]) + (", ..." if len(others) > 5 else "")
        raise UsageError(f"run folder {str(run_dir)!r} is not empty ({shown}): choose an empty or a new folder")
    return run_dir


def _claimed(run_dir: Path) -> dict[str, Any] | None:
    """run.json's claim when no run has started in the folder (status "claimed"), else None."""
    try:
        info = json.loads((run_dir / "run.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return info if isinstance(info, dict) and info.get("status") == "claimed" else None


def release_run_dir(run_dir: Path) -> None:
    """Give back a claimed folder that no run started in (the bench did not open)."""
    run_dir = Path(run_dir)
    if _claimed(run_dir) is None:
        return
    try:
        (run_dir / "run.json").unlink()
        if (run_dir / "frames").is_dir():
            (run_dir / "frames").rmdir()  # only if empty
        run_dir.rmdir()  # only if empty: anything else in it stays
    except OSError:
        pass


def stopped_before_start(run_dir: Path, reason: str) -> None:
    """A claimed folder whose run a signal (SIGTERM) stopped before it started: run.json says
    so (status "aborted", nothing energized), never "claimed" for ever."""
    run_dir = Path(run_dir)
    claim = _claimed(run_dir)
    if claim is None:
        return
    what = "SIGTERM" if reason == "sigterm" else "Ctrl-C"
    try:
        write_json_atomic(
            run_dir / "run.json",
            claim
            | {
                "status": "aborted",
                "reason": reason,
                "detail": f"{what} before the run started: nothing was energized, no step recorded",
                "end_time": utc_now(),
                "steps_recorded": 0,
            },
        )
    except OSError as exc:
        log.error("run folder %s: could not record the stop before the start: %s", run_dir, exc)


def write_json_atomic(path: Path, data: dict[str, Any]) -> None:
    """Write `data` as JSON to `path` through a synced temporary file and a rename."""
    write_text_atomic(path, json.dumps(data, indent=2, default=_json_default) + "\n")


def _json_default(value: Any) -> Any:
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    return repr(value)


def _csv_line(cells: Any) -> str:
    """One CSV line (quoted as needed, CRLF as the csv module writes) from `cells`."""
    out = io.StringIO()
    csv.writer(out).writerow(cells)
    return out.getvalue()


def _cell(value: Any) -> str:
    """Return a CSV cell: empty for a missing or non-finite number, repr precision otherwise."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return repr(float(value)) if np.isfinite(value) else ""
    return str(value)


class SyncedLog:
    """An append-only text file of whole lines, each flushed and fsync'ed as it is written.

    Every line is also kept in memory, with the file's size and its last line. Before each
    write the file on disk is checked against them: the same file (inode and device), the
    size written so far, and the last line read back. A file deleted, replaced, truncated
    or overwritten in place is written anew from memory, so nothing logged is lost, and
    `damage` says what happened. `verify()` compares the whole file (at the end). A write
    that fails (a full disk, an I/O error) raises RecordLost and is kept in `damage`.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._lines: list[str] = []
        self._size = 0  # bytes written (UTF-8)
        self.damage: list[str] = []
        self._handle: TextIO = open(self.path, "w", encoding="utf-8", newline="")

    def append(self, line: str) -> str | None:
        """Write one line (with its newline) and sync it; return what was wrong with the file, if anything.

        Raises RecordLost when the write itself fails (the line is kept in memory)."""
        problem = None
        try:
            problem = self._check()  # the file as it was before this line
        except OSError as exc:  # the file could not even be looked at, or reopened
            problem = f"{self.path.name} could not be checked ({exc.strerror or exc})"
            self.damage.append(problem)
        self._lines.append(line)
        self._size += len(line.encode("utf-8"))
        try:
            if self._handle.closed:
                raise OSError(f"{self.path.name} is not open")
            self._handle.write(line)
            Recorder._sync(self._handle)
        except (OSError, ValueError) as exc:
            failure = f"{self.path.name}: write failed ({getattr(exc, 'strerror', None) or exc})"
            self.damage.append(failure)
            log.error("record: %s", failure)
            raise RecordLost(f"{self.path.parent}: {failure}") from exc
        return problem

    def verify(self) -> str | None:
        """Compare the whole file with what was written; restore it from memory if it differs."""
        try:
            on_disk = self.path.read_bytes()
        except OSError:
            on_disk = None
        if on_disk == "".join(self._lines).encode("utf-8"):
            return None
        return self._restore(f"{self.path.name} {'is gone' if on_disk is None else 'differs from what was written'}")

    def _check(self) -> str | None:
        try:
            on_disk = os.stat(self.path)
        except FileNotFoundError:
            on_disk = None
        held = os.fstat(self._handle.fileno())
        if on_disk is None or (on_disk.st_ino, on_disk.st_dev) != (held.st_ino, held.st_dev):
            return self._restore(f"{self.path.name} was {'deleted' if on_disk is None else 'replaced'} during the run")
        if on_disk.st_size != self._size:
            return self._restore(
                f"{self.path.name} was truncated or rewritten during the run "
                f"({on_disk.st_size} bytes on disk, {self._size} written)"
            )
        if self._lines:
            last = self._lines[-1].encode("utf-8")
            try:
                with open(self.path, "rb") as handle:
                    handle.seek(self._size - len(last))
                    tail = handle.read(len(last))
            except OSError:
                tail = b""
            if tail != last:
                return self._restore(
                    f"{self.path.name} was overwritten in place during the run (its last line differs)"
                )
        return None

    def _restore(self, problem: str) -> str:
        try:
            self._handle.close()
        except OSError:
            pass
        tmp = self.path.with_name(self.path.name + ".restore")
        try:
            with open(tmp, "w", encoding="utf-8", newline="") as handle:
                handle.writelines(self._lines)
                Recorder._sync(handle)
            os.replace(tmp, self.path)
            problem += f"; rewritten from memory ({len(self._lines)} lines)"
        except OSError as exc:
            problem += f"; could not be rewritten ({exc.strerror or exc})"
        self._handle = open(self.path, "a", encoding="utf-8", newline="")
        self._size = os.fstat(self._handle.fileno()).st_size
        self.damage.append(problem)
        log.error("record: %s", problem)
        return problem

    def close(self) -> None:
        """Close the file."""
        try:
            self._handle.close()
        except OSError as exc:  # the last flush failed: verify() has said so
            log.error("record: closing %s failed: %s", self.path.name, exc)


class FrameWriter:
    """Encode and write PNG frames on one background thread, in order, with a bounded queue.

    PNG encoding costs tens of ms a frame: done on the run's thread it would hold up the
    step loop. The queue holds a few frames: if the disk is slower than the run, `put`
    waits rather than letting memory grow.
    """

    def __init__(self, depth: int = 8) -> None:
        self._queue: queue.Queue[tuple[np.ndarray, Path] | None] = queue.Queue(maxsize=depth)
        self.failures: list[str] = []
        self._thread = threading.Thread(target=self._work, name="frame writer", daemon=True)
        self._thread.start()

    def put(self, image: np.ndarray, path: Path) -> None:
        """Queue one frame (blocks while the queue is full)."""
        self._queue.put((image, path))

    def flush(self, timeout_s: float) -> list[str]:
        """Wait until the queue is empty, at most `timeout_s` (wall); return the failures so far."""
        done = threading.Event()

        def wait_for_queue() -> None:
            self._queue.join()
            done.set()

        threading.Thread(target=wait_for_queue, daemon=True).start()
        if not done.wait(timeout_s):
            self.failures.append(f"frames still being written after {timeout_s:g} s: not all are on disk")
        return list(self.failures)

    def _work(self) -> None:
        import cv2

        # Huffman coding only, after the one "sub" filter: a camera's noise leaves deflate's
        # string matching almost nothing to find, and trying every filter per row buys 5 %.
        # A 1280x960 frame of the simulated bench: 548 kB in 21 ms, against 620 kB in 48 ms
        # with OpenCV's defaults at level 1 (lossless either way).
        options = [
            *(cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY),
            *(cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB),
        ]
        while True:
            item = self._queue.get()
            try:
                if item is None:
                    return
                image, path = item
                if not cv2.imwrite(str(path), image, options):
                    self.failures.append(f"could not write {path.name}")
            except Exception as exc:  # a frame is evidence: a failure is recorded, not raised
                self.failures.append(f"could not write {item[1].name if item else '?'}: {exc}")
            finally:
                self._queue.task_done()


class Recorder:
    """Write one run's folder: run.json, steps.csv, events.jsonl and frames/."""

    def __init__(
        self,
        run_dir: Path,
        *,
        protocol_path: Path | None,
        protocol_text: str,
        bench_path: Path | None,
        bench_text: str | None,
        columns: tuple[str, ...],
    ) -> None:
        self.run_dir = Path(run_dir)
        self.columns = tuple(columns)  # the kind's own (dea_bench.protocols.balloon.row.COLUMNS, ...)
        self.frames_dir = self.run_dir / "frames"
        self.frames_dir.mkdir(parents=True, exist_ok=True)
        self.run_id = str(uuid.uuid4())  # names this run wherever its folder is copied to
        self._info: dict[str, Any] = {
            "run_id": self.run_id,
            "protocol": {
                "path": str(protocol_path) if protocol_path else None,
                "content": protocol_text,
                "sha256": content_sha256(protocol_text),
            },
            "bench": {
                "path": str(bench_path) if bench_path else BUILT_IN_BENCH,
                "content": bench_text,
                "sha256": content_sha256(bench_text),
            },
            "status": "created",
        }
        self._steps: SyncedLog | None = None
        self._events: SyncedLog | None = None
        self._frames: FrameWriter | None = None
        self.rows_written = 0
        self.write_failures: list[str] = []  # writes that failed (events, monitor.csv): the run is lost

    @property
    def info(self) -> dict[str, Any]:
        """Return a copy of what run.json holds now."""
        return json.loads(json.dumps(self._info, default=_json_default))

    def start(self, **fields: Any) -> None:
        """Open the files and write run.json with status "running" plus `fields`.

        `metadata` (the protocol's `[metadata]`: operator, sample, ...) is kept as given.
        """
        self._info.update(fields)
        self._info.update(
            status="running",
            reason="",
            start_time=utc_now(),
            end_time=None,
            software=software_versions(),
            git=code_commit(),
            host=host_info(),
        )
        self._info.setdefault("metadata", {})
        # run.json first: a folder with steps.csv and no run.json says nothing of what ran.
        write_json_atomic(self.run_dir / "run.json", self._info)
        self._steps = SyncedLog(self.run_dir / "steps.csv")
        self._steps.append(_csv_line(self.columns))
        self._events = SyncedLog(self.run_dir / "events.jsonl")

    def update(self, **fields: Any) -> None:
        """Add `fields` to run.json (written at the end, or now with `flush_info`)."""
        self._info.update(fields)

    def flush_info(self) -> None:
        """Rewrite run.json now (atomically)."""
        write_json_atomic(self.run_dir / "run.json", self._info)

    def step(self, row: dict[str, Any]) -> None:
        """Append one measured step to steps.csv and sync it (unknown columns refused)."""
        if self._steps is None:
            raise RuntimeError("Recorder.start() was not called")
        unknown = set(row) - set(self.columns)
        if unknown:
            raise KeyError(f"steps.csv has no column(s) {sorted(unknown)}")
        try:
            problem = self._steps.append(_csv_line([_cell(row.get(name)) for name in self.columns]))
        finally:
            self.rows_written += 1  # kept in memory, and rewritten with the file if it can be
        if problem is None and self.write_failures:
            problem = "; ".join(self.write_failures)
        if problem is None and self._frames is not None and self._frames.failures:
            problem = "frames: " + "; ".join(self._frames.failures)
        if problem is not None:  # the row is kept; the run must not go on writing into a folder being emptied
            self.update(record_damage=self.damage)
            raise RecordLost(f"{self.run_dir}: {problem}")

    def note_write_failure(self, what: str) -> None:
        """Keep a failed write of another part of the record (monitor.csv, the watchdog's
        thread): the next step raises RecordLost, and the run's end says so."""
        if what not in self.write_failures:
            self.write_failures.append(what)
            log.error("record: %s", what)

    def verify(self) -> list[str]:
        """At the end: every file against what was written to it (steps.csv and events.jsonl
        in full), every frame written, every other write failure; return the problems."""
        problems = list(self.write_failures)
        for handle in (self._steps, self._events):
            if handle is not None:
                damage = handle.verify()
                if damage is not None:
                    problems.append(damage)
        problems += [f"frames: {failure}" for failure in self.flush_frames()]
        for handle in (self._steps, self._events):
            problems += [d for d in (handle.damage if handle else []) if d not in problems]
        return problems

    def event(self, kind: str, bench_time_s: float | None, level: str = "info", **data: Any) -> None:
        """Append one event (kind, level, bench and wall time, data) to events.jsonl, synced."""
        line = {"time_s": bench_time_s, "wall_time": utc_now(), "level": level, "kind": kind} | data
        text = json.dumps(line, default=_json_default)
        if self._events is None:  # before start: keep it in the log at least
            log.warning("event before the record started: %s", text)
            return
        # Never raises for a replaced file (events are written on the way out too): the
        # file is rewritten and the damage is in run.json at the end.
        try:
            damaged = self._events.append(text + "\n") is not None
        except RecordLost as exc:  # never raises: the next step does, and the end says so
            self.note_write_failure(self._events.damage[-1] if self._events.damage else str(exc))
            damaged = True
        if damaged:
            self.update(record_damage=self.damage)

    def exception(self, kind: str, bench_time_s: float | None, exc: BaseException) -> None:
        """Record an exception with its traceback as an error event."""
        self.event(
            kind,
            bench_time_s,
            level="error",
            error=type(exc).__name__,
            message=str(exc),
            traceback="".join(traceback.format_exception(type(exc), exc, exc.__traceback__)),
        )

    def save_frame(self, image: np.ndarray, name: str) -> Path:
        """Queue `image` to be written as frames/<name>.png (off the run's thread); return the path.

        The image must not be changed afterwards. `finish` (or `flush_frames`) waits for
        the writes; a frame that could not be written is named in run.json.
        """
        path = self.frames_dir / f"{name}.png"
        if self._frames is None:
            self._frames = FrameWriter()
        self._frames.put(image, path)
        return path

    def flush_frames(self, timeout_s: float = FRAME_FLUSH_TIMEOUT_S) -> list[str]:
        """Wait (at most `timeout_s`) until every queued frame is written; return the failures."""
        return [] if self._frames is None else self._frames.flush(timeout_s)

    @property
    def damage(self) -> list[str]:
        """What happened to the record files during the run (empty when nothing)."""
        return [*(self._steps.damage if self._steps else []), *(self._events.damage if self._events else [])]

    def finish(self, status: str, reason: str, **fields: Any) -> None:
        """Write the final run.json (status "completed", "aborted" or "failed") and close."""
        frame_failures = self.flush_frames()
        if frame_failures:
            fields = {**fields, "frame_failures": frame_failures}
        damage = [*self.damage, *(f for f in self.write_failures if f not in self.damage)]
        if damage:
            fields = {**fields, "record_damage": damage}
        self._info.update(fields)
        self._info.update(status=status, reason=reason, end_time=utc_now(), steps_recorded=self.rows_written)
        path = self.run_dir / "run.json"
        try:
            write_json_atomic(path, self._info)
        except OSError as exc:  # a full disk has no room for the temporary file: rewrite in place
            log.error("record: run.json could not be replaced (%s): rewriting it in place", exc)
            text = json.dumps(self._info, indent=2, default=_json_default) + "\n"
            try:
                with open(path, "w", encoding="utf-8") as out:
                    out.write(text)
                    Recorder._sync(out)
            except OSError as again:
                raise RecordLost(f"{path}: the run's end could not be written ({again.strerror or again})") from again
        for handle in (self._steps, self._events):
            if handle is not None:
                handle.close()
        self._steps = self._events = None

    @staticmethod
    def _sync(handle: io.TextIOBase | TextIO) -> None:
        handle.flush()
        os.fsync(handle.fileno())


DAMAGED = "the run's record is damaged"


def _record_file(run_dir: Path, name: str) -> Path | None:
    """The path of a record file that is there (None when it is not); RecordLost, naming it,
    for a folder, a FIFO or device (never opened: a FIFO would block) or a path that cannot be read."""
    path = Path(run_dir) / name
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        raise RecordLost(f"{path}: {path_problem(exc)}: {DAMAGED}") from None
    if stat.S_ISDIR(mode):
        raise RecordLost(f"{path}: is a folder, not a file: {DAMAGED}")
    if not stat.S_ISREG(mode):
        raise RecordLost(f"{path}: is not a regular file: not read: {DAMAGED}")
    return path


def _text(path: Path) -> str:
    """A record file's text (bytes that are not UTF-8 replaced); RecordLost naming it when it cannot be read."""
    try:
        return path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise RecordLost(f"{path}: {path_problem(exc)}: {DAMAGED}") from None


def read_steps(run_dir: Path) -> list[dict[str, str]]:
    """Return steps.csv's whole rows as dicts of strings (empty cell = missing; no file: none).

    A row with too few or too many cells (a file cut short, or mangled), or with a NUL
    byte (the zeros a crash can leave at a file's end), is left out: `check_record` names it.
    RecordLost when steps.csv is a folder or cannot be read.
    """
    return _split_steps(run_dir)[0]


def read_csv_rows(run_dir: Path, name: str) -> list[dict[str, str]]:
    """Return a CSV file of the record (steps.csv, monitor.csv) as `read_steps` does: its whole
    rows (none when there is no such file); RecordLost when it is a folder or cannot be read."""
    return _split_csv(run_dir, name)[0]


def _split_steps(run_dir: Path) -> tuple[list[dict[str, str]], list[int]]:
    return _split_csv(run_dir, "steps.csv", required="step")


def _split_csv(run_dir: Path, name: str, required: str = "") -> tuple[list[dict[str, str]], list[int]]:
    """The whole rows of a CSV record file and the line numbers of those left out; RecordLost
    when its first line is no header (a NUL byte in it, or no column `required`: every kind's
    steps.csv has a column "step"), since no row can then be read."""
    path = _record_file(run_dir, name)
    if path is None:
        return [], []
    rows, torn = [], []
    reader = csv.DictReader(io.StringIO(_text(path), newline=""), restkey="__extra__")
    try:
        header = reader.fieldnames or []
    except csv.Error:
        header = ["\x00"]
    if header and (any("\x00" in column for column in header) or (required and required not in header)):
        why = "a NUL byte in it" if any("\x00" in column for column in header) else f"no column {required!r}"
        raise RecordLost(f"{path}: its first line is no header ({why}): no row can be read: {DAMAGED}")
    try:
        for row in reader:
            if None in row.values() or "__extra__" in row or any("\x00" in cell for cell in row.values()):
                torn.append(reader.line_num)
            else:
                rows.append(row)
    except csv.Error:  # an unclosed quote swallowed the rest into one cell past the csv module's limit
        torn.append(reader.line_num)
    return rows, torn


def read_events(run_dir: Path) -> list[dict[str, Any]]:
    """Return events.jsonl as a list of dicts (a line that is not JSON is left out: see `check_record`)."""
    return _split_events(run_dir)[0]


def _split_events(run_dir: Path) -> tuple[list[dict[str, Any]], list[int]]:
    path = _record_file(run_dir, "events.jsonl")
    if path is None:
        return [], []
    events, bad = [], []
    for number, line in enumerate(_text(path).splitlines(), start=1):
        if not line.strip():
            continue
        try:
            event = json.loads(line)
        except (ValueError, RecursionError):  # not JSON, or nested too deep to read
            bad.append(number)
            continue
        if isinstance(event, dict):
            events.append(event)
        else:
            bad.append(number)
    return events, bad


# What the readers of run.json rely on (`report` of each kind, `runs`), by field (a dotted name
# is a field of a table), and the JSON type each must be; null stands for a field not written.
# The fields no reader reads (software, host, git, the watchdog's figures) are not checked:
# a record is refused only for what would stop it being read.
_TEXT, _WHOLE, _NUMBER = ((str,), "not text"), ((int,), "not a whole number"), ((int, float), "not a number")
_TABLE, _LIST, _FLAG = ((dict,), "not a JSON object"), ((list,), "not a list"), ((bool,), "not true or false")
RUN_FIELDS: dict[str, tuple[tuple[type, ...], str]] = {
    **dict.fromkeys(
        ("run_id", "status", "reason", "detail", "kind", "protocol_name", "model", "start_time", "end_time"), _TEXT
    ),
    **dict.fromkeys(("protocol.path", "protocol.content", "bench.path", "bench.content", "specimen.kind"), _TEXT),
    **dict.fromkeys(("steps_planned", "steps_recorded", "cycles"), _WHOLE),
    **dict.fromkeys(("bench_time_start_s", "bench_time_end_s", "time_at_voltage_s", "peak_band"), _NUMBER),
    **dict.fromkeys(
        ("protocol", "bench", "specimen", "calibration", "limits", "metadata", "simulation", "instruments"), _TABLE
    ),
    **dict.fromkeys(("prediction_band",), _TABLE),
    **dict.fromkeys(("record_damage", "step_summaries", "specimen_fit", "evidence_frames"), _LIST),
    **dict.fromkeys(("simulated", "water_column"), _FLAG),
}


def run_field_problems(info: dict[str, Any]) -> list[str]:
    """Return "FIELD = VALUE: not text" for each field of run.json (RUN_FIELDS) of the wrong type."""
    problems = []
    for name, (types, words) in RUN_FIELDS.items():
        table, _, field = name.rpartition(".")
        holder = info.get(table) if table else info
        value = holder.get(field) if isinstance(holder, dict) else None
        if value is not None and (not isinstance(value, types) or (isinstance(value, bool) and bool not in types)):
            shown = json.dumps(value)
            problems.append(f"{name} = {shown if len(shown) <= 40 else shown[:37] + '...'}: {words}")
    return problems


def read_run(run_dir: Path) -> dict[str, Any]:
    """Return run.json as a dict; RecordLost (naming the file and what is wrong) when it is
    missing, a folder, not JSON, not a JSON object, or a field of RUN_FIELDS has the wrong type."""
    path = _record_file(run_dir, "run.json")
    if path is None:
        raise RecordLost(f"{Path(run_dir) / 'run.json'}: missing: this is not a run folder, or its record was lost")
    try:
        info = json.loads(path.read_bytes().decode("utf-8"))
    except OSError as exc:
        raise RecordLost(f"{path}: {path_problem(exc)}: {DAMAGED}") from None
    except RecursionError:
        raise RecordLost(f"{path}: unreadable (nested too deep to read): {DAMAGED}") from None
    except ValueError as exc:  # not JSON, or not UTF-8
        raise RecordLost(f"{path}: unreadable ({_bounded_text(str(exc))}): {DAMAGED}") from None
    if not isinstance(info, dict):
        raise RecordLost(f"{path}: not a JSON object: {DAMAGED}")
    problems = run_field_problems(info)
    if problems:
        raise RecordLost(f"{path}: {'; '.join(problems[:3])}{'; ...' if len(problems) > 3 else ''}: {DAMAGED}")
    return info


def _bounded_text(text: str, limit: int = 120) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_record(run_dir: Path, *, unfinished: bool = True) -> list[str]:
    """Return what is missing or damaged in a run folder, one line each (empty when whole).

    run.json must be readable (else RecordLost), and so must steps.csv and events.jsonl
    where they are (a folder in their place: RecordLost); steps.csv present, with whole rows
    and as many as run.json says were recorded; events.jsonl lines JSON; every frame a
    row names present. With `unfinished=False` a run.json that still says "running" is no
    problem here (`dea-bench runs` says "did not finish" in its status).
    """
    run_dir = Path(run_dir)
    info = read_run(run_dir)
    problems = [f"run.json: {damage}" for damage in info.get("record_damage") or []]
    if unfinished and info.get("status") in ("running", "claimed"):
        problems.append("run.json says the run is still running: it did not finish (killed or crashed)")
    if _record_file(run_dir, "steps.csv") is None:
        problems.append("steps.csv is missing: no step of this run can be shown")
        rows: list[dict[str, str]] = []
    else:
        rows, torn = _split_steps(run_dir)
        if torn:
            problems.append(f"steps.csv: {len(torn)} damaged row(s) left out (line {', '.join(map(str, torn[:5]))})")
        recorded = info.get("steps_recorded")
        if isinstance(recorded, int) and recorded != len(rows):
            problems.append(f"steps.csv holds {len(rows)} whole rows, run.json says {recorded} were recorded")
    _, torn_monitor = _split_csv(run_dir, "monitor.csv")
    if torn_monitor:
        problems.append(
            f"monitor.csv: {len(torn_monitor)} damaged row(s) left out (line {', '.join(map(str, torn_monitor[:5]))})"
        )
    _, bad = _split_events(run_dir)
    if bad:
        problems.append(f"events.jsonl: {len(bad)} unreadable line(s) left out (line {', '.join(map(str, bad[:5]))})")
    missing = [row["frame"] for row in rows if row.get("frame") and not (run_dir / row["frame"]).is_file()]
    if missing:
        problems.append(f"{len(missing)} frame(s) named in steps.csv are missing (first: {missing[0]})")
    return problems
