"""Regenerate every image the README and docs/ show, and the README's printed run, from dry runs.

    python docs/make_images.py            # from the repository's root: runs, reports, copies
    python docs/make_images.py --check    # only say which images are stale (exit 1 if any)

Each recipe dry-runs a shipped protocol on a bench file (the virtual clock: the records are
the same on every machine), draws its report and copies the named plots into docs/images/.
docs/images/SOURCES.json records, per image, what made it: the recipe, the protocol's and
the bench's sha256, the model, whether the prediction had the water column, the run id, and
the sha256 of the run's steps.csv. tests/faces/test_doc_images.py dry-runs each recipe again
and fails when a steps.csv no longer matches: the code now records something else than the
pictures show, and this script must be run again. The README's block between
`<!-- run-fig7 -->` and `<!-- /run-fig7 -->` is the Fig. 7 recipe's printed run and report.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import logging
import shutil
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IMAGES = ROOT / "docs" / "images"
SOURCES = IMAGES / "SOURCES.json"
README = ROOT / "README.md"
BREAKDOWN_FAULT = """
[[simulation.faults]]
kind = "breakdown"
at_voltage = "2.4kV"
"""


@dataclass(frozen=True)
class Recipe:
    """One dry run and the plots it gives the docs: report file name -> docs image name."""

    name: str
    protocol: str
    bench: str
    images: dict[str, str]
    bench_extra: str = ""
    report_args: tuple[str, ...] = ()
    readme_block: bool = False
    notes: dict[str, str] = field(default_factory=dict)


RECIPES = [
    Recipe(
        "fig7",
        "protocols/paper-fig7-voltage-sweep.toml",
        "benches/simulated.toml",
        {
            "apex_vs_voltage.png": "fig7-apex-vs-voltage.png",
            "error_vs_voltage.png": "fig7-error-vs-voltage.png",
            "profiles.png": "fig7-profiles.png",
        },
        report_args=("--reference", "references/koike-hayakawa-2021-fig7.csv"),
        readme_block=True,
    ),
    Recipe(
        "up-down",
        "protocols/default-sweep.toml",
        "benches/simulated.toml",
        {"apex_vs_voltage.png": "up-down-apex-vs-voltage.png"},
    ),
    Recipe(
        "fig5c",
        "protocols/paper-fig5c-radius.toml",
        "benches/simulated.toml",
        {"apex_vs_radius.png": "fig5c-apex-vs-radius.png", "profiles.png": "fig5c-profiles.png"},
    ),
    Recipe(
        "fig5d",
        "protocols/paper-fig5d-pressure.toml",
        "benches/simulated.toml",
        {"apex_vs_pressure.png": "fig5d-apex-vs-pressure.png"},
    ),
    Recipe(
        "breakdown",
        "protocols/paper-fig7-voltage-sweep.toml",
        "benches/simulated.toml",
        {"apex_vs_voltage.png": "breakdown-apex-vs-voltage.png", "monitor.png": "breakdown-monitor.png"},
        bench_extra=BREAKDOWN_FAULT,
    ),
]


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def bench_file(recipe: Recipe, folder: Path) -> Path:
    """The recipe's bench file (the shipped one, with the recipe's extra lines appended)."""
    source = ROOT / recipe.bench
    if not recipe.bench_extra:
        return source
    path = folder / f"{recipe.name}-bench.toml"
    path.write_text(source.read_text(encoding="utf-8") + recipe.bench_extra, encoding="utf-8")
    return path


def dry_run(recipe: Recipe, folder: Path) -> tuple[Path, str]:
    """Run the recipe's protocol on its bench into `folder`/<name>; return the run folder and what it printed."""
    from dea_bench.cli import main

    out = folder / recipe.name
    bench = bench_file(recipe, folder)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        main(["run", str(ROOT / recipe.protocol), "--bench", str(bench), "--out", str(out)])
    return out, printed.getvalue()


def source_of(recipe: Recipe, run_dir: Path, bench: Path) -> dict[str, object]:
    """What made a recipe's images: the inputs, the model and the record's fingerprint."""
    info = json.loads((run_dir / "run.json").read_text(encoding="utf-8"))
    return {
        "recipe": recipe.name,
        "protocol": recipe.protocol,
        "protocol_sha256": sha256(ROOT / recipe.protocol),
        "bench": recipe.bench + (" + the recipe's extra lines" if recipe.bench_extra else ""),
        "bench_sha256": sha256(bench),
        "model": info.get("model"),
        "water_column": info.get("water_column"),
        "run_id": info.get("run_id"),
        "code": (info.get("git") or {}).get("commit"),
        "steps_sha256": sha256(run_dir / "steps.csv"),
    }


def readme_block(run_text: str, report_text: str, recipe: Recipe) -> str:
    """The README's printed run: the first step, the last two, the end line, then the report."""
    lines = run_text.rstrip("\n").splitlines()
    step_lines = [i for i, line in enumerate(lines) if line[:4].strip().isdigit()]
    if len(step_lines) > 3:
        keep = lines[: step_lines[0] + 1] + [" ..."] + lines[step_lines[-2] :]
    else:
        keep = lines
    keep = [line for line in keep if not line.startswith("record:")]
    command = f"$ dea-bench run {recipe.protocol} --bench {recipe.bench} --out run-fig7"
    report = f"$ dea-bench report run-fig7 {' '.join(recipe.report_args)}".rstrip()
    body = [command, *keep, report, *[line for line in report_text.splitlines() if not line.startswith("plot:")]]
    return "```\n" + "\n".join(body) + "\n```"


def make(recipes: list[Recipe]) -> int:
    """Run every recipe, draw its report, copy its images, write SOURCES.json and the README block."""
    from dea_bench.cli import main

    sources: dict[str, object] = {}
    with tempfile.TemporaryDirectory(prefix="dea-bench-doc-images-") as tmp:
        folder = Path(tmp)
        for recipe in recipes:
            run_dir, run_text = dry_run(recipe, folder)
            printed = io.StringIO()
            with contextlib.redirect_stdout(printed):
                main(
                    ["report", str(run_dir), *[str(ROOT / a) if a.endswith(".csv") else a for a in recipe.report_args]]
                )
            for made, shown in recipe.images.items():
                shutil.copyfile(run_dir / made, IMAGES / shown)
                sources[shown] = source_of(recipe, run_dir, bench_file(recipe, folder))
            if recipe.readme_block:
                report_text = printed.getvalue().replace(str(run_dir), "run-fig7").replace(str(ROOT) + "/", "")
                run_text = run_text.replace(str(run_dir), "run-fig7")
                write_readme_block(readme_block(run_text, report_text, recipe))
            logging.info("%s: %s", recipe.name, ", ".join(recipe.images.values()))
    SOURCES.write_text(json.dumps(sources, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return 0


def write_readme_block(block: str) -> None:
    text = README.read_text(encoding="utf-8")
    start, end = "<!-- run-fig7 -->", "<!-- /run-fig7 -->"
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    README.write_text(f"{head}{start}\n{block}\n{end}{tail}", encoding="utf-8")


def stale(recipes: list[Recipe], folder: Path) -> list[str]:
    """The images whose recipe's dry run no longer records what SOURCES.json says made them."""
    recorded = json.loads(SOURCES.read_text(encoding="utf-8")) if SOURCES.exists() else {}
    problems = []
    for recipe in recipes:
        run_dir, _ = dry_run(recipe, folder)
        now = source_of(recipe, run_dir, bench_file(recipe, folder))
        for shown in recipe.images.values():
            was = recorded.get(shown)
            if not (IMAGES / shown).exists() or was is None:
                problems.append(f"docs/images/{shown}: missing, or not in SOURCES.json")
                continue
            for key in ("protocol_sha256", "bench_sha256", "model", "water_column", "steps_sha256"):
                if was.get(key) != now[key]:
                    problems.append(
                        f"docs/images/{shown}: {key} was {was.get(key)!r}, a dry run now gives {now[key]!r}"
                    )
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only list the stale images (exit 1 if any)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    logging.getLogger("dea_bench").setLevel(logging.CRITICAL)  # the breakdown recipe's trip is expected
    if args.check:
        with tempfile.TemporaryDirectory(prefix="dea-bench-doc-images-") as tmp:
            problems = stale(RECIPES, Path(tmp))
        for problem in problems:
            print(problem)
        print("stale: run python docs/make_images.py" if problems else "every image is current")
        return 1 if problems else 0
    return make(RECIPES)


if __name__ == "__main__":
    sys.exit(main())
