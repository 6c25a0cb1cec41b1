"""The cyclic kind as the session runs it: check, plan, open the bench, loop, report."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dea_bench.bench.config import BenchConfig
from dea_bench.core.bench_defaults import CAMERA_HEIGHT_PX, CAMERA_WIDTH_PX
from dea_bench.protocols.common import (
    KindOutcome,
    ProtocolCheck,
    ProtocolKind,
    Report,
    RunContext,
    run_on_specimen_bench,
)
from dea_bench.protocols.cyclic.preflight import check
from dea_bench.protocols.cyclic.protocol import CyclicProtocol, load_cyclic
from dea_bench.protocols.cyclic.report import is_cyclic_run
from dea_bench.protocols.cyclic.row import COLUMNS
from dea_bench.protocols.cyclic.sampling import plan_frames
from dea_bench.run.record import estimated_run_bytes

OK_LINE = "pre-flight ok: every step's peak is within the margins, and every wave within the bench's reach"


def plan(result: ProtocolCheck) -> tuple[list[str], str]:
    """What `dea-bench check` prints: the protocol's line and its steps; the ok line (the notes follow them)."""
    protocol: CyclicProtocol = result.protocol
    checks = {c.step.index: c for c in result.checks}
    lines = [
        f"protocol {protocol.name} (cyclic): {len(protocol.cyclic_steps())} steps, model {protocol.model}, "
        f"about {result.estimated_duration_s:.0f} s of bench time",
        f"{'step':>4} {'case':>4}  {'what':<44} {'peak kV':>7} {'apex mm':>8} {'Vc kV':>7}  status",
    ]
    for step in protocol.cyclic_steps():
        c = checks.get(step.index)
        apex = "-" if c is None or c.apex_predicted_m is None else f"{c.apex_predicted_m * 1e3:.3f}"
        vc = "-" if c is None or c.snap_through_voltage_v is None else f"{c.snap_through_voltage_v / 1e3:.3f}"
        verdict = "ok" if c is None or c.ok else f"REFUSED ({len(c.problems)})"
        what = f"{step.label[:44]:<44}"
        lines.append(f"{step.index:>4} {step.case:>4}  {what} {step.peak_v / 1e3:>7.2f} {apex:>8} {vc:>7}  {verdict}")
    return lines, OK_LINE


def run_size_bytes(protocol: CyclicProtocol, config: BenchConfig) -> int:
    """Estimate the run folder's size: one row per frame, the frames kept by the policy and the evidence."""
    frame_s = config.timing().frame_s
    rows = 0
    for step in protocol.cyclic_steps():
        if step.wave is None:
            rows += int(step.duration_s / step.frame_interval_s) + 1
        else:
            rows += len(plan_frames(step.wave, 0.0, frame_s, step.frames_per_cycle, step.measure_every).times_s)
    kept = rows if protocol.spec.frames == "all" else protocol.spec.evidence_frames
    camera = config.camera
    width, height = camera.width or CAMERA_WIDTH_PX, camera.height or CAMERA_HEIGHT_PX
    return estimated_run_bytes(rows, kept, width * height, colour=not config.simulated)


def execute(context: RunContext) -> KindOutcome:
    """Open the bench (its first case's specimen), run the cyclic loop, close the bench."""
    from dea_bench.protocols.cyclic.loop import run_cyclic

    protocol: CyclicProtocol = context.protocol

    def loop(session: Any, recorder: Any) -> Any:
        return run_cyclic(
            protocol,
            session.bench,
            recorder,
            context.clock,
            context.stop_event,
            live=context.live,
            remount=session.remount,
            on_step=context.on_step,
            pause_event=context.pause_event,
            recheck=lambda: check(protocol, context.config).problems,
        )

    return run_on_specimen_bench(context, COLUMNS, loop)


def report(run_dir: Path, profile_steps: int = 3, reference: Path | str | None = None) -> Report:
    """Draw a cyclic run: apex against time, cycles, hysteresis loop, monitor trace; the summary."""
    from dea_bench.protocols.cyclic.report import make_report

    return make_report(run_dir, profile_steps=profile_steps, reference=reference)


def _load(path: Path) -> Any:
    return load_cyclic(path)


def _live_panel() -> Any:
    """The cyclic kind's panel on the live page (imported only for `run --view`)."""
    from dea_bench.protocols.cyclic.live_page import PANEL

    return PANEL


KIND = ProtocolKind(
    name="cyclic",
    protocol_type=CyclicProtocol,
    load=_load,
    check=check,
    plan=plan,
    run_size_bytes=run_size_bytes,
    execute=execute,
    report=report,
    is_run=is_cyclic_run,
    live_panel=_live_panel,
)
