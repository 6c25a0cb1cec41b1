"""`dea-bench lifetime RUN_DIR... [--by time|cycles] [--confidence C] [--plot PNG] [--json]`.

Gathers the runs of one condition (run folders, or folders of them), one specimen each:
failed (a breakdown) or right-censored (survived to the run's end), with its time at
voltage and cycles (`dea_bench.protocols.lifetime`; docs/lifetime.md says which fields).
Prints the table, fits a two-parameter Weibull with confidence intervals
(`dea_bench.analysis.weibull.fit_weibull`, lifelines) and draws the Weibull probability
plot. Exit 0 done; 2 for a folder that is no run, a run that did not finish, or too few
failures to fit (the table still printed).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dea_bench.commands.about import about
from dea_bench.core.errors import UsageError


def _confidence(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--confidence {text!r} is not a number") from None
    if not (0.5 <= value < 1.0):
        raise argparse.ArgumentTypeError(f"--confidence {text!r} must lie in [0.5, 1), e.g. 0.95")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("lifetime", help="Weibull statistics of breakdown across runs", **about("lifetime"))
    parser.add_argument("run_dirs", nargs="+", type=Path, metavar="RUN_DIR", help="a run folder, or a folder of them")
    parser.add_argument(
        "--by", choices=("time", "cycles"), default="time", help="fit time at voltage (default) or cycles to failure"
    )
    parser.add_argument(
        "--confidence", type=_confidence, default=0.95, help="the intervals' confidence level (default 0.95)"
    )
    parser.add_argument(
        "--plot", type=Path, default=Path("weibull.png"), help="the Weibull plot's PNG (default: weibull.png here)"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON document: the table and the fit")
    parser.set_defaults(handler=_lifetime)


def _lifetime(args: argparse.Namespace) -> int:
    from dea_bench.protocols.lifetime import lifetime_table

    rows, problems = lifetime_table(args.run_dirs)
    if problems:
        raise UsageError("; ".join(problems[:10]) + (f"; and {len(problems) - 10} more" if len(problems) > 10 else ""))
    if not rows:
        raise UsageError("no runs found in " + ", ".join(str(p) for p in args.run_dirs))
    unit = "s" if args.by == "time" else "cycles"
    if args.by == "cycles":
        missing = [row.specimen for row in rows if row.cycles is None]
        if missing:
            raise UsageError(f"--by cycles: no cycles recorded for {', '.join(missing[:10])}")
    values = [row.time_s if args.by == "time" else float(row.cycles or 0.0) for row in rows]
    failed = [row.failed for row in rows]
    conditions = sorted({row.protocol for row in rows})
    if not args.json:
        _print_table(rows)
        if len(conditions) > 1:
            print(f"note: the runs come from {len(conditions)} protocols ({', '.join(conditions)}): one condition?")
    from dea_bench.analysis.weibull import fit_weibull, plot_weibull

    try:
        fit = fit_weibull(values, failed, confidence=args.confidence)
    except ValueError as exc:
        raise UsageError(f"no Weibull fit: {exc}") from None
    label = "time at voltage" if args.by == "time" else "cycles"
    plot = plot_weibull(args.plot, values, failed, fit, unit=unit, title=f"Weibull plot of {label} to breakdown")
    if args.json:
        document = {
            "by": args.by,
            "unit": unit,
            "specimens": [row.to_json() for row in rows],
            "fit": fit.to_json(),
            "plot": str(plot),
            "protocols": conditions,
        }
        print(json.dumps(document))
        return 0
    level = f"{fit.confidence:.0%}"
    print()
    print(
        f"Weibull fit of {label} to breakdown ({fit.method}): {fit.specimens} specimens, "
        f"{fit.failures} failed, {fit.specimens - fit.failures} censored"
    )
    print(f"  shape (beta)   {fit.shape:.3g}  [{fit.shape_ci[0]:.3g}, {fit.shape_ci[1]:.3g}] ({level})")
    print(f"  scale (eta)    {fit.scale:.4g} {unit}  [{fit.scale_ci[0]:.4g}, {fit.scale_ci[1]:.4g}] {unit} ({level})")
    print(f"  median life    {fit.quantile(0.5):.4g} {unit};  10 % failed by {fit.quantile(0.1):.4g} {unit}")
    print(f"plot: {plot}")
    return 0


def _print_table(rows: list) -> None:
    cells = [
        (
            row.specimen,
            row.run_dir.name,
            row.ended,
            f"{row.time_s:.6g} s",
            "-" if row.cycles is None else f"{row.cycles:.0f}",
            row.time_source,
        )
        for row in rows
    ]
    header = ("specimen", "run", "ended", "time at voltage", "cycles", "time from")
    widths = [max(len(r[k]) for r in [header, *cells]) for k in range(len(header))]
    for row in [header, *cells]:
        print("  ".join(cell.ljust(width) for cell, width in zip(row, widths, strict=True)).rstrip())
