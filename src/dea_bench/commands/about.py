"""The `--help` texts of the commands: what each does, its units and its exit codes.

Each command's `register` passes `**about(NAME)` to `add_parser`, so its help page has a
description and an epilog ending in "exit codes:"; tests/faces/test_cli_help.py checks that every
subcommand's help has them. Kept here, apart from the commands' code, so that a help text
is changed without touching a command.
"""

from __future__ import annotations

import argparse
import textwrap
from typing import Any

UNITS = """\
units: every dimensional value is written with its unit: 16mm, 100um, 0.8MPa, 1.37kPa
(or 140mmH2O, 14cmH2O), 3kV, 500V/s, 2s; a bare number is refused (0 and the
dimensionless values excepted). Everything printed is SI or says its unit."""

# Shared by every command (dea_bench.cli): Ctrl-C before anything started, a closed pipe.
COMMON_CODES = """\
  130 Ctrl-C before anything started; 141 the reader of stdout went away (| head)"""

_TEXTS: dict[str, tuple[str, str]] = {
    "predict": (
        "Predict the balloon DEA's apex deflection, pole thickness strain and electric field "
        "for one pressure and voltage, with a model of choice (optionally the profile, the water "
        "column inside the dome, or a modulus calibrated on one measured apex first).",
        f"""\
{UNITS} --poisson, --permittivity and --tolerance are dimensionless. Printed: apex in mm, strain in %,
field in V/um, voltages in kV, pressures in kPa (--json: SI floats, a strain as a fraction).

exit codes:
  0   a prediction was made (its status says whether it is usable: taut, snap-through, ...)
  2   a value is wrong or out of range (one line naming the flag and value)
{COMMON_CODES}""",
    ),
    "fit-modulus": (
        "",  # fit_modulus keeps its own description: the CSV columns it reads
        f"""\
Printed: Young's modulus E in MPa with its uncertainty (--json: SI, Pa); the permittivity
is relative (dimensionless).

exit codes:
  0   a modulus was fitted
  2   the file is missing, unreadable, has unknown or missing columns, bad numbers or fewer
      than two rows (one line each, at most ten), or --permittivity is not > 0
{COMMON_CODES}""",
    ),
    "measure": (
        "Measure the dome's apex deflection (and its profile) in side-view images of the "
        "balloon: the rim, the dome's outline, the scale from the footprint or --metres-per-pixel.",
        f"""\
{UNITS} --rim-row and --roi are in pixels, --tilt in radians. Printed: apex in mm (and px),
the scale in m/px, the quality flag per image (--json: SI).
""",
    ),
    "calibrate-camera": (
        "Fit the camera's lens (focal length, principal point, radial and tangential distortion "
        "k1, k2, p1, p2, k3: OpenCV's model) to frames of a flat checkerboard, and print the "
        "[camera] lines to paste into the bench file; the vision then corrects every frame for it.",
        f"""\
{UNITS} --board counts the board's inner corners (a board of 10x7 squares has 9x6). Take
10-20 frames at the size the camera measures at, the board tilted by up to ~30 degrees
and moved so that, between the frames, it reaches every part of the frame, the corners
most of all (where the distortion is largest). Printed: the frame size, fx_px, fy_px,
cx_px, cy_px (px, OpenCV's pixel coordinates) and k1, k2, p1, p2, k3, with the fit's
reprojection error in px (--json: the same numbers, px and m). An image without the board
is left out, with a warning.

exit codes:
  0   fitted: the [camera] lines were printed
  2   an image is missing, unreadable or of another size than the first, or --board or
      --square is wrong
  1   the board is in fewer than 3 images, the fit misses its corners by more than 1 px,
      or the lens it gives folds over within the frame (more views near the corners)
{COMMON_CODES}""",
    ),
    "check": (
        "Validate a protocol (and bench file) and run the pre-flight safety check: every step "
        "with its setpoint and prediction, every problem listed, nothing opened or energized.",
        f"""\
{UNITS} Printed: voltages in kV, pressures in kPa, apex in mm.

exit codes:
  0   the protocol may run on this bench
  2   invalid or refused: every problem listed, one a line naming the file and field
  1   an unexpected failure (printed)
{COMMON_CODES}""",
    ),
    "run": (
        "Run a protocol: pre-flight, then every step (pressure, voltage ramp, frames, apex "
        "measured against predicted), recorded in a run folder. Without --bench the built-in "
        "simulated bench runs on a virtual clock (a dry run takes seconds).",
        f"""\
{UNITS} The record (run.json, steps.csv) is SI with the unit in every column's name; the
live table prints kV, uA, kPa and mm. --view serves a live page on 127.0.0.1 whose Stop
stops the run as Ctrl-C does; kill -USR1 PID pauses a cyclic run (HV off) and resumes it.

exit codes:
  0   completed: every planned step measured
  3   aborted by a safety check, Ctrl-C or SIGTERM (the reason printed and recorded; HV
      off, verified)
  2   invalid input or refused by the pre-flight (nothing energized), or the run folder
      is not usable
  1   failed: HV off not verified (a DANGER line), an instrument not made safe, an
      exception, or the record lost
{COMMON_CODES}""",
    ),
    "report": (
        "Plot a recorded run (PNG: apex against what was swept, the error, profiles, the "
        "monitor trace) and print a summary of its errors, nominal and calibrated.",
        """\
units: the plots are in kV, kPa and mm; the summary in mm and %; a --reference CSV's
columns say their unit in the name (voltage_kv, apex_mm, radius_mm, pressure_kpa, r_mm).

exit codes:
  0   the plots and summary.txt were written into the run folder
  2   not a run folder, an unreadable record or reference file, or a bad --profiles
  1   an unexpected failure (printed)
""",
    ),
    "runs": (
        "List the recorded runs in a folder, oldest first: how each ended (a killed run "
        '"did not finish"), its protocol, the steps recorded of those planned, the largest '
        "apex error and whether the bench was simulated.",
        f"""\
units: the largest |error| in mm (--json: SI, metres); start times in UTC.

exit codes:
  0   listed (also when there are none: "no runs here" without a runs/ folder)
  2   FOLDER does not exist or is a file
{COMMON_CODES}""",
    ),
    "lifetime": (
        "Gather the runs of one condition, one specimen each: failed (a breakdown) or "
        "right-censored (survived to its run's end), with its time at voltage and cycles; "
        "print the table, fit a two-parameter Weibull (lifelines, maximum likelihood) with "
        "confidence intervals and draw the Weibull probability plot (docs/lifetime.md: which "
        "fields of run.json and steps.csv are read).",
        f"""\
units: times in s, cycles counted; the shape is dimensionless, the scale in s (or cycles,
--by cycles); --confidence is a fraction (0.95). --json: SI.

exit codes:
  0   the table, the fit and the plot
  2   a RUN_DIR is no run folder (nor a folder of them), a run did not finish, a value is
      unreadable, or fewer than 2 failures (no fit; the table is printed first)
{COMMON_CODES}""",
    ),
    "sim": (
        "The simulated bench: its instruments (function generator, meter, interlock, Zaber "
        "stage, transducer, camera) served on 127.0.0.1 for any client.",
        """\
units: the bench file's (see docs/bench-file.md and `dea-bench sim serve --help`).

exit codes: (those of `dea-bench sim serve`)
  0   served, then stopped by Ctrl-C or SIGTERM
  2   an invalid bench file or flag
  1   a server could not start
""",
    ),
    "sim serve": (
        "Serve the simulated instruments on 127.0.0.1: print one JSON line with their "
        "addresses (VISA TCPIP sockets, socket:// or pty serial ports, an MJPEG URL for the "
        "camera), then serve on real time until Ctrl-C or SIGTERM.",
        """\
units: the bench file's (see docs/bench-file.md); --camera-fps in frames per second.

exit codes:
  0   served, then stopped by Ctrl-C or SIGTERM (every server stopped)
  2   an invalid bench file or --camera-fps
  1   a server could not start (printed)
""",
    ),
}


def about(name: str) -> dict[str, Any]:
    """The `add_parser` keywords that give command `name` its description and epilog."""
    description, epilog = _TEXTS[name]
    keywords: dict[str, Any] = {"epilog": fill(epilog), "formatter_class": argparse.RawDescriptionHelpFormatter}
    if description:  # one paragraph, wrapped here (the raw formatter keeps the epilog's lines)
        keywords["description"] = textwrap.fill(description, 88)
    return keywords


def measure_epilog(own: str) -> str:
    """`measure`'s epilog: the units, then its own notes (series, overlays) and exit codes."""
    return fill(_TEXTS["measure"][1] + "\n" + own)


def fill(text: str, width: int = 88) -> str:
    """Re-wrap `text`'s plain paragraphs to `width`; keep those with indented lines (lists) as written."""
    paragraphs = [p for p in text.strip("\n").split("\n\n")]
    out = []
    for paragraph in paragraphs:
        lines = paragraph.splitlines()
        if any(line.startswith(" ") for line in lines):
            out.append(paragraph)
        else:
            out.append(textwrap.fill(" ".join(line.strip() for line in lines), width))
    return "\n\n".join(out) + "\n"
