"""A voltage sweep written in Python instead of a TOML protocol: predict, set, measure, log.

Notebook style: each block does one thing, and every number is SI. Run it as

    python examples/scripted_sweep.py                      # the built-in simulated bench
    python examples/scripted_sweep.py --bench benches/simulated.toml --out sweep.csv

A script like this is yours to change (adaptive steps, a fit between steps, another
instrument); a protocol run (`dea-bench run`, `db.run_protocol`) does more for you:
the full pre-flight, the abort checks between ramp increments, the record folder. So
this script keeps the essentials itself: it refuses a step the model puts near the
snap-through voltage, ramps in small increments, watches the current, and the bench's
`with` block makes everything safe (HV off first) however the loop ends.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path
from typing import Any

import dea_bench as db
from dea_bench.core.ramp import ramp_points

PRESSURE_PA = 1370.0
VOLTAGES_V = [0.0, 500.0, 1000.0, 1500.0, 2000.0]
RAMP_STEP_V = 50.0
RAMP_RATE_V_PER_S = 500.0
DWELL_S = 1.0
FRAMES = 3
SNAP_MARGIN = 0.15  # a step at most 85 % of the predicted snap-through voltage
CURRENT_LIMIT_A = 20e-6  # above this, stop: a breakdown or a leak


def sweep(bench: Any, clock: Any, membrane: Any, pressure_pa: float, voltages_v: list[float]) -> list[dict[str, Any]]:
    """Run the sweep on an open bench; return one row per step (SI, unit-suffixed keys)."""
    bench.pressure_head.set_pressure_pa(pressure_pa, clock)
    rows: list[dict[str, Any]] = []
    amplifier = bench.amplifier
    try:
        amplifier.enable()
        for voltage_v in voltages_v:
            # 1. predict (the pipe is water-filled: the pressure falls with height inside the
            # dome), and refuse a step the model puts near the snap-through
            prediction = db.predict(membrane, pressure_pa, voltage_v, water_column=True)
            limit_v = (1.0 - SNAP_MARGIN) * (prediction.snap_through_voltage_v or 0.0)
            if prediction.status != "ok" or not (voltage_v <= limit_v):
                raise RuntimeError(f"{voltage_v:.0f} V refused: {prediction.status}, limit {limit_v:.0f} V")
            # 2. set: ramp from the known setpoint in small increments, watching the current
            for point_v in ramp_points(amplifier.setpoint_v or 0.0, voltage_v, RAMP_STEP_V):
                amplifier.set_voltage_v(point_v)
                clock.sleep(RAMP_STEP_V / RAMP_RATE_V_PER_S)
                current_a = amplifier.measured_current_a()
                if current_a is not None and not (current_a <= CURRENT_LIMIT_A):
                    raise RuntimeError(f"current {current_a * 1e6:.1f} uA at {point_v:.0f} V: stopping")
            clock.sleep(DWELL_S)
            # 3. measure: the median apex of a few frames
            images = [bench.camera.grab().image for _ in range(FRAMES)]
            measured = db.measure_frames(images, pipe_radius_m=membrane.radius_m)
            # 4. log
            measured_m = measured.apex_deflection_m if measured.quality == "ok" else None
            row = {
                "time_s": clock.now(),
                "voltage_set_v": voltage_v,
                "voltage_monitor_v": amplifier.measured_voltage_v(),
                "current_a": amplifier.measured_current_a(),
                "apex_predicted_m": prediction.apex_deflection_m,
                "apex_measured_m": measured_m,
                "apex_uncertainty_m": measured.apex_uncertainty_m,
                "error_m": None if measured_m is None else measured_m - prediction.apex_deflection_m,
                "vision_quality": measured.quality,
            }
            rows.append(row)
            print(
                f"{voltage_v / 1e3:4.1f} kV  predicted {prediction.apex_deflection_m * 1e3:6.3f} mm  "
                + (f"measured {measured_m * 1e3:6.3f} mm" if measured_m is not None else measured.quality)
            )
    finally:
        amplifier.make_safe()  # output off and 0 V at once; the bench's exit does it again
    return rows


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    """Write the rows as a CSV file (empty cells for missing values)."""
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows({k: ("" if v is None else v) for k, v in row.items()} for row in rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bench", default=None, help="bench file (default: the built-in simulated bench)")
    parser.add_argument("--out", type=Path, default=Path("scripted-sweep.csv"), help="CSV file to write")
    args = parser.parse_args(argv)
    membrane = db.Membrane(radius_m=16e-3, thickness_m=100e-6, youngs_modulus_pa=0.8e6)
    config = db.load_bench(None if args.bench is None else Path(args.bench))
    clock = db.RealClock() if config.simulation is None else db.VirtualClock()
    with db.open_bench(config, clock, membrane) as bench:  # leaving the block makes the bench safe
        rows = sweep(bench, clock, membrane, PRESSURE_PA, VOLTAGES_V)
    write_csv(rows, args.out)
    print(f"wrote {len(rows)} rows to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
