"""`dea-bench check PROTOCOL [--bench FILE]`: validate, pre-flight, print the steps.

Exit 0 when the protocol may run on the bench, 2 when it is invalid or refused (every
problem listed, not only the first).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from dea_bench.commands.about import about
from dea_bench.commands.paths import existing_file
from dea_bench.protocols.balloon.preflight import StepCheck
from dea_bench.session import BalloonCheck, check_protocol


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "check", help="validate a protocol and run the pre-flight safety check", **about("check")
    )
    parser.add_argument("protocol", type=existing_file("protocol file", (".toml",)), help="protocol file (TOML)")
    parser.add_argument(
        "--bench",
        type=existing_file("bench file", (".toml",)),
        default=None,
        help="bench file (default: the built-in simulated bench)",
    )
    parser.set_defaults(handler=_check)


def print_refused(problems: list[str], lead: str = "\nREFUSED: ") -> None:
    """Print `lead`, the problem count and each pre-flight problem on stderr."""
    print(f"{lead}{len(problems)} problem(s):", file=sys.stderr)
    for problem in problems:
        print(f"  {problem}", file=sys.stderr)


def _opt(value: float | None, scale: float, fmt: str) -> str:
    return "-" if value is None else f"{value * scale:{fmt}}"


def format_table(checks: list[StepCheck]) -> str:
    """Return the step table: setpoints, prediction and safety figures per step."""
    lines = [
        f"{'step':>4} {'case':>4} {'a mm':>6} {'p kPa':>6} {'V kV':>6} {'apex mm':>8} {'strain':>7} "
        f"{'E V/um':>7} {'Vc kV':>7} {'plim kPa':>8}  status"
    ]
    for c in checks:
        s = c.step
        verdict = "ok" if c.ok else f"REFUSED ({len(c.problems)})"
        lines.append(
            f"{s.index:>4} {s.case:>4} {s.radius_m * 1e3:>6.1f} {s.pressure_pa / 1e3:>6.3f} {s.voltage_v / 1e3:>6.2f} "
            f"{_opt(c.apex_predicted_m, 1e3, '8.3f'):>8} {_opt(c.pole_thickness_strain, 1.0, '7.3f'):>7} "
            f"{_opt(c.field_true_v_per_m, 1e-6, '7.1f'):>7} {_opt(c.snap_through_voltage_v, 1e-3, '7.3f'):>7} "
            f"{_opt(c.limit_pressure_pa, 1e-3, '8.3f'):>8}  {c.status}, {verdict}"
        )
    return "\n".join(lines)


def format_uniaxial_plan(protocol: Any) -> str:
    """Return a uniaxial study's plan: strips, steps, voltages and each strip's peak field."""
    steps = protocol.steps()
    samples = protocol.samples()
    voltages = protocol.spec.voltage.sequence_v()
    lines = [
        f"uniaxial study {protocol.name}: {len(samples)} strips, {len(steps)} steps "
        f"({len(voltages)} voltages {min(voltages) / 1e3:g}-{max(voltages) / 1e3:g} kV), "
        f"about {protocol.estimated_duration_s():.0f} s of bench time plus the operator's mounting"
    ]
    for sample in samples:
        field = max(voltages) / sample.thickness_m
        lines.append(
            f"  {sample.sample_id}: t0 = {sample.thickness_m * 1e6:g} um, {sample.repeats} sweep(s), "
            f"peak nominal field {field / 1e6:.1f} V/um"
        )
    return "\n".join(lines)


def _check(args: argparse.Namespace) -> int:
    report = check_protocol(args.protocol, args.bench)
    if isinstance(report, BalloonCheck):
        protocol = report.protocol
        print(
            f"protocol {protocol.name}: {len(report.checks)} steps, model {protocol.model}, "
            f"about {report.estimated_duration_s:.0f} s of bench time"
        )
        print(format_table(report.checks))
        ok_line = "pre-flight ok: every step is within the bench's limits and the safety margins"
    else:
        print(format_uniaxial_plan(report.protocol))
        ok_line = (
            f"pre-flight ok: every step is within max_field {report.protocol.spec.safety.max_field / 1e6:g} V/um "
            "and the amplifier's range"
        )
    for note in report.notes:
        print(note)
    if report.problems:
        print_refused(report.problems)
        return 2
    print(f"\n{ok_line}")
    return 0
