"""`dea-bench check PROTOCOL [--bench FILE]`: validate, pre-flight, print the steps.

Exit 0 when the protocol may run on the bench, 2 when it is invalid or refused (every
problem listed, not only the first).
"""

from __future__ import annotations

import argparse
import sys

from dea_bench.bench import load_bench
from dea_bench.commands.paths import existing_file
from dea_bench.preflight import StepCheck, preflight
from dea_bench.protocol import load_protocol


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("check", help="validate a protocol and run the pre-flight safety check")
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


def _check(args: argparse.Namespace) -> int:
    from dea_bench.uniaxial.protocol import protocol_kind

    if protocol_kind(args.protocol) == "uniaxial":  # its own schema and checks
        from dea_bench.uniaxial.runner import check_uniaxial

        return check_uniaxial(args.protocol, args.bench)
    protocol = load_protocol(args.protocol)
    config = load_bench(args.bench)
    checks, problems = preflight(protocol, config)
    print(
        f"protocol {protocol.name}: {len(checks)} steps, model {protocol.model}, "
        f"about {protocol.estimated_duration_s():.0f} s of bench time"
    )
    print(format_table(checks))
    if problems:
        print_refused(problems)
        return 2
    print("\npre-flight ok: every step is within the bench's limits and the safety margins")
    return 0
