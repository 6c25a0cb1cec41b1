"""The package's folders and the one rule each states (docs/INTERFACES.md, "The tree").

Every `import` of a dea_bench module, at the top of a file or inside a function, is
read from the source with `ast` (imports under `if TYPE_CHECKING:` are for the type
checker only and are left out). A folder may import itself and the folders its rule
names, nothing else; a protocol kind may import run/, safety/ and bench/ but never
another kind (what two kinds share lives in `protocols.common`).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).parents[2] / "src"

# Bottom to top: each folder, what it is, and the folders below it that it may import.
FOLDERS: list[tuple[str, str, tuple[str, ...]]] = [
    ("core", "errors, units, clocks, files, constants: nothing of the bench", ()),
    ("model", "physics only: no I/O, no clock", ("core",)),
    ("drivers", "one instrument each, over an injected transport", ("core",)),
    ("simulators", "the plant and the simulated instruments (the drivers' pure parsers)", ("core", "model", "drivers")),
    ("vision", "frames in, measurements out", ("core", "model")),
    ("analysis", "statistics and reference data over recorded numbers", ("core", "model")),
    ("run", "the run folder, the live display, the head's correction rules", ("core", "model")),
    ("safety", "everything that can switch HV off", ("core", "model", "drivers", "simulators", "run")),
    (
        "bench",
        "the bench file, the instruments it names, the open bench",
        ("core", "model", "drivers", "simulators", "safety"),
    ),
    (
        "protocols",
        "the kinds: each validates, checks, loops and reports",
        ("core", "model", "drivers", "simulators", "vision", "analysis", "run", "safety", "bench"),
    ),
    ("session", "the one path a run or check takes, for the CLI and the Python API", ("*",)),
    ("faces", "the command line, the Python API and the benchmarks", ("*",)),
]
# _build_stamp: written by setuptools-scm when the package is built (not tracked); imports nothing.
TOP_LEVEL = {
    "session": "session",
    "api": "faces",
    "cli": "faces",
    "__main__": "faces",
    "": "faces",
    "_build_stamp": "core",
}
FACE_FOLDERS = {"commands", "benchmarks"}


def folder_of(module: str) -> str:
    """Return the folder rule that `dea_bench.<module>` answers to."""
    parts = module.removeprefix("dea_bench").lstrip(".").split(".")
    if len(parts) == 1 and parts[0] in TOP_LEVEL:
        return TOP_LEVEL[parts[0]]
    if parts[0] in FACE_FOLDERS:
        return "faces"
    return parts[0]


def kind_of(module: str) -> str | None:
    """Return the protocol kind a module belongs to (`protocols.<kind>...`), or None."""
    parts = module.split(".")
    if len(parts) > 3 and parts[1] == "protocols":
        return parts[2]
    return None


def allowed(importer: str, imported: str) -> bool:
    mine, theirs = folder_of(importer), folder_of(imported)
    rule = {name: below for name, _, below in FOLDERS}[mine]
    return mine == theirs or "*" in rule or theirs in rule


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


def test_every_module_is_in_a_folder_with_a_rule() -> None:
    names = {name for name, _, _ in FOLDERS}
    unplaced = sorted(m for m in MODULES if folder_of(m) not in names)
    assert not unplaced, f"modules outside every folder rule: {unplaced}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_follow_the_folder_rules(module: str) -> None:
    bad = sorted(
        f"{imported} ({folder_of(imported)})"
        for imported in imports_of(MODULES[module])
        if not allowed(module, imported)
    )
    assert not bad, f"{module} ({folder_of(module)}) may not import: {', '.join(bad)}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if kind_of(m)))
def test_a_protocol_kind_imports_no_other_kind(module: str) -> None:
    mine = kind_of(module)
    others = sorted(i for i in imports_of(MODULES[module]) if kind_of(i) not in (None, mine, "common"))
    assert not others, f"{module} (kind {mine}) imports another kind: {', '.join(others)}"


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
    source.write_text("def f():\n    from dea_bench.protocols.balloon.loop import run_protocol\n")
    assert "dea_bench.protocols.balloon.loop" in imports_of(source)
    assert not allowed("dea_bench.model.fast", "dea_bench.protocols.balloon.loop")
    assert not allowed("dea_bench.safety.guard", "dea_bench.bench.open")
    assert kind_of("dea_bench.protocols.uniaxial.loop") == "uniaxial"
