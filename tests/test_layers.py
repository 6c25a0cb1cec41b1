"""The package's layers only point down (docs/INTERFACES.md, "Layers").

Every `import` of a dea_bench module, at the top of a file or inside a function, is
read from the source with `ast` (imports under `if TYPE_CHECKING:` are for the type
checker only and are left out). A module may import its own layer and the layers
below it, never one above.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).parents[1] / "src"

# Bottom to top. A module's layer is the first entry whose prefix names it.
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    (
        "leaves",
        (
            "core",
            "reference",
            "safety.settings",
            "safety$",
            "uniaxial$",
            "run$",  # the package's own __init__ (a docstring); `$`: this name only
        ),
    ),
    ("model", ("model",)),
    ("drivers", ("drivers",)),
    ("simulators", ("simulators",)),
    (
        "bench",
        (
            "bench",
            "safety.roles",
            "safety.hv_off",
            "safety.watchdog",
            "safety.watchdog_sessions",
            "safety.watchdog_check",
        ),
    ),
    ("vision", ("vision",)),
    ("protocol", ("protocol", "uniaxial.protocol", "uniaxial.material", "uniaxial.analysis")),
    ("preflight", ("preflight", "live_calibration")),
    ("record", ("run.record",)),
    ("guard", ("safety.guard", "run.head_correction", "run.live")),
    ("loops", ("runner", "uniaxial.runner")),
    ("report", ("rundata", "report", "report_calibration", "report_plots", "live_plot", "uniaxial.report")),
    ("session", ("session", "api")),
    ("commands", ("commands", "cli", "__main__", "benchmarks", "")),
]


def layer_of(module: str) -> int:
    """Return the layer index of `dea_bench.<module>` (the package itself is the top)."""
    name = module.removeprefix("dea_bench").lstrip(".")
    for index, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if prefix.endswith("$"):
                if name == prefix[:-1]:
                    return index
            elif prefix and (name == prefix or name.startswith(prefix + ".")):
                return index
    return len(LAYERS) - 1  # the package's own __init__: the public face, on top


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for inner in node.body:
                lines.update(range(inner.lineno, (inner.end_lineno or inner.lineno) + 1))
    return lines


def imports_of(path: Path) -> set[str]:
    """Return the dea_bench modules `path` imports at run time."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip = _type_checking_lines(tree)
    found: set[str] = set()
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("dea_bench"):
            found.add(node.module)
            for alias in node.names:  # `from dea_bench.model import stability` imports a module
                if (SRC / node.module.replace(".", "/") / f"{alias.name}.py").exists():
                    found.add(f"{node.module}.{alias.name}")
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names if alias.name.startswith("dea_bench"))
    return found


MODULES = {_module_name(path): path for path in sorted((SRC / "dea_bench").rglob("*.py"))}


def test_every_module_has_a_layer_below_the_top_or_is_a_command() -> None:
    top = len(LAYERS) - 1
    unplaced = [
        m for m in MODULES if layer_of(m) == top and not m.startswith(("dea_bench.commands", "dea_bench.benchmarks"))
    ]
    assert sorted(unplaced) == ["dea_bench", "dea_bench.__main__", "dea_bench.cli"]


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_only_point_down(module: str) -> None:
    mine = layer_of(module)
    upward = sorted(
        f"{imported} ({LAYERS[layer_of(imported)][0]})"
        for imported in imports_of(MODULES[module])
        if layer_of(imported) > mine
    )
    assert not upward, f"{module} ({LAYERS[mine][0]}) imports upward: {', '.join(upward)}"


def model_graph() -> dict[str, set[str]]:
    """Return, per model/ module, the model/ modules it imports at run time."""
    model = {m: p for m, p in MODULES.items() if m.startswith("dea_bench.model.")}
    return {m: {i for i in imports_of(p) if i in model and i != m} for m, p in model.items()}


def circle_in(graph: dict[str, set[str]]) -> list[str] | None:
    """Return one import circle of `graph` (first module repeated at the end), or None."""
    done: set[str] = set()

    def visit(node: str, path: list[str]) -> list[str] | None:
        for nxt in sorted(graph.get(node, ())):
            if nxt in path:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in done:
                found = visit(nxt, [*path, nxt])
                if found:
                    return found
        done.add(node)
        return None

    for start in sorted(graph):
        if start not in done:
            found = visit(start, [start])
            if found:
                return found
    return None


def test_the_model_modules_form_no_circle() -> None:
    """The branch ODE, the searches over it and the predictors over both (docs/model-large.md)."""
    circle = circle_in(model_graph())
    assert circle is None, "circle in model/: " + " -> ".join(circle or [])


def test_the_circle_finder_sees_the_old_circle(tmp_path: Path) -> None:
    """The test above could not fail if the finder missed a lazy import that closes a circle."""
    graph = model_graph()
    assert "dea_bench.model.neo_hookean" in graph["dea_bench.model.stability"]  # the searches stand on the ODE
    source = tmp_path / "probe.py"  # the old neo_hookean.py: a lazy import of the searches
    source.write_text("def f():\n    from dea_bench.model import stability\n")
    graph["dea_bench.model.neo_hookean"] |= imports_of(source) & set(graph)
    circle = circle_in(graph)
    assert circle is not None and {"dea_bench.model.neo_hookean", "dea_bench.model.stability"} <= set(circle)


def test_the_checker_sees_an_upward_import(tmp_path: Path) -> None:
    """The test above could not fail if imports_of missed lazy imports: it must see them."""
    source = tmp_path / "probe.py"
    source.write_text("def f():\n    from dea_bench.runner import run_protocol\n")
    assert "dea_bench.runner" in imports_of(source)
    assert layer_of("dea_bench.runner") > layer_of("dea_bench.model.fast")
