"""The balloon kind as the session runs it: check, plan, open the bench, loop, report.

A real bench stays open for the whole run (the operator remounts the pipe between
cases); a simulated bench's plant holds the specimen, so a remount reopens it with the
new membrane (`BenchSession`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dea_bench.bench.config import BenchConfig
from dea_bench.core.bench_defaults import CAMERA_HEIGHT_PX, CAMERA_WIDTH_PX
from dea_bench.protocols.balloon.protocol import BalloonProtocol, load_protocol
from dea_bench.protocols.balloon.row import COLUMNS
from dea_bench.protocols.common import (
    CheckProgress,
    KindOutcome,
    ProtocolCheck,
    ProtocolKind,
    Report,
    RunContext,
    run_on_specimen_bench,
)
from dea_bench.protocols.preflight import StepCheck, preflight
from dea_bench.run.record import estimated_run_bytes

OK_LINE = "pre-flight ok: every step is within the bench's limits and the safety margins"


def check(protocol: BalloonProtocol, config: BenchConfig, progress: CheckProgress | None = None) -> ProtocolCheck:
    """Pre-flight every step against the model and the bench (nothing opened); `progress`
    hears of a slow one (the full solve)."""
    checks, problems = preflight(protocol, config, progress=progress)
    return ProtocolCheck(
        protocol,
        problems,
        notes=protocol.notes(),
        checks=checks,
        estimated_duration_s=protocol.estimated_duration_s(config.timing()),
    )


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


def plan(result: ProtocolCheck) -> tuple[list[str], str]:
    """What `dea-bench check` prints: the protocol's line and the step table; the ok line."""
    protocol = result.protocol
    head = (
        f"protocol {protocol.name}: {len(result.checks)} steps, model {protocol.model}, "
        f"about {result.estimated_duration_s:.0f} s of bench time"
    )
    return [head, format_table(result.checks)], OK_LINE


def run_size_bytes(protocol: BalloonProtocol, config: BenchConfig) -> int:
    """Estimate the run folder's size in bytes from the step count, the frame policy and the camera."""
    n_steps = len(protocol.cases()) * protocol.spec.voltage.step_count()
    camera = config.camera
    width, height = camera.width or CAMERA_WIDTH_PX, camera.height or CAMERA_HEIGHT_PX
    frames = protocol.frame_policy().planned_frames(n_steps)
    return estimated_run_bytes(n_steps, frames, width * height, colour=not config.simulated)


def execute(context: RunContext) -> KindOutcome:
    """Open the bench (its first case's specimen), run the step loop, close the bench."""
    from dea_bench.protocols.balloon.loop import run_protocol

    protocol: BalloonProtocol = context.protocol

    def loop(session: Any, recorder: Any) -> Any:
        return run_protocol(
            protocol,
            session.bench,
            recorder,
            context.clock,
            context.stop_event,
            live=context.live,
            change_specimen=session.remount,
            checks=context.check.checks if context.check is not None else None,
            on_step=context.on_step,
        )

    return run_on_specimen_bench(context, COLUMNS, loop)


def report(run_dir: Path, profile_steps: int = 3, reference: Path | str | None = None) -> Report:
    """Draw a balloon run: apex, error, profiles, monitor trace; the summary."""
    from dea_bench.protocols.balloon.report import make_report

    return make_report(run_dir, profile_steps=profile_steps, reference=reference)


def is_run(run_dir: Path) -> bool:
    """Every run that is not another kind's is a balloon run (the default kind)."""
    return True


def _load(path: Path) -> Any:
    return load_protocol(path)


def _live_panel() -> Any:
    """The balloon kind's panel on the live page (imported only for `run --view`)."""
    from dea_bench.protocols.balloon.live_page import PANEL

    return PANEL


KIND = ProtocolKind(
    name="balloon",
    protocol_type=BalloonProtocol,
    load=_load,
    check=check,
    plan=plan,
    run_size_bytes=run_size_bytes,
    execute=execute,
    report=report,
    is_run=is_run,
    live_panel=_live_panel,
)
