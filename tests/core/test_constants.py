"""One home per physical constant: dea_bench/core/constants.py, imported everywhere else.

Every number literal in the package's source is read with `ast`; one within 0.1 % of a
constant's value (9.81 for g, 998 for water, 8.85e-12 for eps0 included) outside
constants.py is a second copy that can drift from the first.
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

import pytest

from dea_bench.core import constants

SRC = Path(__file__).parents[2] / "src" / "dea_bench"
HOME = SRC / "core" / "constants.py"
# The values whose copies are refused (CONVENTIONAL_WATER_DENSITY_KG_M3, 1000.0, is also
# a voltage, a field range and a count: its literal cannot be told apart and is not checked).
VALUES = {
    "WATER_DENSITY_KG_M3": constants.WATER_DENSITY_KG_M3,
    "STANDARD_GRAVITY_M_S2": constants.STANDARD_GRAVITY_M_S2,
    "VACUUM_PERMITTIVITY_F_PER_M": constants.VACUUM_PERMITTIVITY_F_PER_M,
}


def copies_in(source: str) -> list[str]:
    """Return "line: literal (NAME)" for every number literal within 0.1 % of a constant."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Constant) and type(node.value) in (int, float):
            for name, value in VALUES.items():
                if math.isclose(node.value, value, rel_tol=1e-3):
                    found.append(f"{node.lineno}: {node.value!r} ({name})")
    return found


def test_the_constants_are_the_standard_values() -> None:
    # CODATA 2018 eps0 and the CGPM's standard gravity, written independently of the module.
    assert constants.VACUUM_PERMITTIVITY_F_PER_M == pytest.approx(8.8541878128e-12, rel=1e-10)
    assert constants.STANDARD_GRAVITY_M_S2 == 9.80665
    assert 998.0 < constants.WATER_DENSITY_KG_M3 < 998.4  # water at 20 C: 998.21 kg/m^3


@pytest.mark.parametrize("path", sorted(p for p in SRC.rglob("*.py") if p != HOME), ids=lambda p: p.name)
def test_no_other_module_writes_a_constant(path: Path) -> None:
    copies = copies_in(path.read_text(encoding="utf-8"))
    assert not copies, f"{path.relative_to(SRC)}: import these from dea_bench.core.constants: {'; '.join(copies)}"


def test_the_finder_sees_a_copy() -> None:
    """The test above could not fail if the finder missed a rounded copy in a default."""
    probe = "G = 9.81\n\ndef f(rho: float = 998) -> float:\n    return 8.854e-12 * rho\n"
    assert sorted(copies_in(probe)) == [
        "1: 9.81 (STANDARD_GRAVITY_M_S2)",
        "3: 998 (WATER_DENSITY_KG_M3)",
        "4: 8.854e-12 (VACUUM_PERMITTIVITY_F_PER_M)",
    ]
    assert copies_in("x = 9.7\ny = 1000.0\nz = '9.81m/s2'\n") == []
