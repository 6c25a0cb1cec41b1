"""The uniaxial kind as the session runs it: check, plan, open the bench, loop, report.

A simulated bench writes the material file only into the run folder (a dry run must
not overwrite a measured material); a real bench also writes the protocol's `material`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dea_bench.bench.config import BenchConfig
from dea_bench.bench.open import open_bench
from dea_bench.core.bench_defaults import CAMERA_HEIGHT_PX, CAMERA_WIDTH_PX
from dea_bench.protocols.common import CheckProgress, KindOutcome, ProtocolCheck, ProtocolKind, Report, RunContext
from dea_bench.protocols.uniaxial.protocol import UniaxialProtocol, load_uniaxial
from dea_bench.run.record import estimated_run_bytes


def check(protocol: UniaxialProtocol, config: BenchConfig, progress: CheckProgress | None = None) -> ProtocolCheck:
    """Every reason the study may not run on the bench (field, amplifier range, current monitor);
    never slow (the strips' model is a closed form): `progress` hears nothing."""
    from dea_bench.protocols.uniaxial.loop import preflight_problems

    return ProtocolCheck(protocol, preflight_problems(protocol, config))


def format_plan(protocol: UniaxialProtocol) -> str:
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
            f"  {sample.sample_id}: t0 = {sample.thickness_m * 1e6:g} +- {sample.thickness_uncertainty_m * 1e6:.2g} um "
            f"({sample.thickness_tolerance * 100:.2g} %, 1 sigma), {sample.repeats} sweep(s), "
            f"peak nominal field {field / 1e6:.1f} V/um"
        )
    return "\n".join(lines)


def plan(result: ProtocolCheck) -> tuple[list[str], str]:
    """What `dea-bench check` prints: the study's plan; the ok line."""
    protocol: UniaxialProtocol = result.protocol
    ok = (
        f"pre-flight ok: every step is within max_field {protocol.spec.safety.max_field / 1e6:g} V/um "
        "and the amplifier's range"
    )
    return [format_plan(protocol)], ok


def run_size_bytes(protocol: UniaxialProtocol, config: BenchConfig) -> int:
    """Estimate the run folder's size: the rows (the strips' frames are measured, not kept)."""
    camera = config.camera
    width, height = camera.width or CAMERA_WIDTH_PX, camera.height or CAMERA_HEIGHT_PX
    return estimated_run_bytes(len(protocol.steps()), 0, width * height, colour=not config.simulated)


def execute(context: RunContext) -> KindOutcome:
    """Open the bench (no balloon specimen), run the study's loop, close the bench."""
    from dea_bench.protocols.uniaxial.loop import COLUMNS, Operator, PromptOperator, run_uniaxial, simulated_rig

    protocol: UniaxialProtocol = context.protocol
    bench = open_bench(context.config, context.clock, None)
    try:
        refused = context.refuse(bench)
        if refused:
            return KindOutcome(None, refused=refused)
        recorder = context.make_recorder(columns=COLUMNS)
        simulated = bench.plant is not None
        operator: Operator
        if simulated:
            bench.camera, operator = simulated_rig(bench, context.clock)
        else:
            operator = PromptOperator()
        paths = [context.run_dir / "material.toml"] + ([] if simulated else [protocol.material_path])
        outcome = run_uniaxial(
            protocol,
            bench,
            recorder,
            context.clock,
            context.stop_event,
            operator=operator,
            live=context.live,
            simulated=simulated,
            material_paths=paths,
            on_step=context.on_step,
        )
        return KindOutcome(outcome.result, recorder.run_id, fit=outcome.fit, material_paths=outcome.material_paths)
    finally:
        bench.close()


def report(run_dir: Path, profile_steps: int = 3, reference: Path | str | None = None) -> Report:
    """Draw a uniaxial study (the paper's Fig. 2); a reference overlay has nothing to go on."""
    from dea_bench.core.errors import UsageError
    from dea_bench.protocols.uniaxial.report import make_uniaxial_report

    if reference is not None:
        raise UsageError("--reference: a uniaxial study's report has no apex or profile plot to overlay")
    return make_uniaxial_report(run_dir)


def is_run(run_dir: Path) -> bool:
    """True when the run folder's record says it holds a uniaxial study."""
    from dea_bench.protocols.uniaxial.report import is_uniaxial_run

    return is_uniaxial_run(run_dir)


def _load(path: Path) -> Any:
    return load_uniaxial(path)


def _live_panel() -> Any:
    """The uniaxial kind's panel on the live page (imported only for `run --view`)."""
    from dea_bench.protocols.uniaxial.live_page import PANEL

    return PANEL


KIND = ProtocolKind(
    name="uniaxial",
    protocol_type=UniaxialProtocol,
    load=_load,
    check=check,
    plan=plan,
    run_size_bytes=run_size_bytes,
    execute=execute,
    report=report,
    is_run=is_run,
    live_panel=_live_panel,
)
