"""Each command imports only what it needs (checked in a fresh interpreter's sys.modules).

`dea-bench --help` must come up without numpy or scipy; `predict` (the table's default
model) without scipy, OpenCV or matplotlib; no command without its own reason pays for the imports of another.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from dea_bench.cli import one_blas_thread

PROBE = r"""
import json, sys
from dea_bench import cli
try:
    code = cli.main(sys.argv[1:])
except SystemExit as exc:
    code = exc.code
loaded = sorted(m for m in ("numpy", "scipy", "cv2", "matplotlib", "pydantic", "pyvisa", "serial") if m in sys.modules)
sys.stderr.write("\nPROBE " + json.dumps({"code": code, "loaded": loaded}) + "\n")
"""
PREDICT = ["predict", "--radius", "16mm", "--thickness", "100um", "--modulus", "0.8MPa", "--pressure", "1.37kPa"]


def _loaded(*argv: str) -> tuple[int, set[str]]:
    done = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True, timeout=120)
    line = next(line for line in done.stderr.splitlines() if line.startswith("PROBE "))
    probe = json.loads(line.removeprefix("PROBE "))
    return probe["code"], set(probe["loaded"])


@pytest.mark.parametrize(
    "argv, forbidden",
    [
        (["--help"], {"numpy", "scipy", "cv2", "matplotlib", "pydantic", "pyvisa", "serial"}),
        (["--version"], {"numpy", "scipy", "cv2", "matplotlib", "pydantic"}),
        (PREDICT, {"scipy", "cv2", "matplotlib", "pyvisa", "serial", "pydantic"}),
        (["runs", "--help"], {"numpy", "scipy", "cv2", "matplotlib"}),
    ],
    ids=["help", "version", "predict", "runs-help"],
)
def test_a_command_loads_only_what_it_needs(argv: list[str], forbidden: set[str]) -> None:
    code, loaded = _loaded(*argv)
    assert code == 0
    assert not (loaded & forbidden), f"{' '.join(argv)} loaded {sorted(loaded & forbidden)}"


def test_the_probe_sees_a_heavy_import() -> None:
    """The check above could not fail if the probe saw nothing: measure loads OpenCV."""
    code, loaded = _loaded("measure", "--help")
    assert code == 0 and "cv2" in loaded


BLAS_PROBE = r"""
import os, sys
from dea_bench import cli
try:
    cli.main(["predict", "--help"])
except SystemExit:
    pass
sys.stderr.write("\nBLAS " + os.environ.get("OPENBLAS_NUM_THREADS", "unset") + "\n")
"""


@pytest.mark.parametrize("preset, expected", [(None, "1"), ("2", "2")], ids=["unset", "user's"])
def test_the_command_asks_openblas_for_one_thread(preset: str | None, expected: str) -> None:
    """A fresh `dea-bench` sets OPENBLAS_NUM_THREADS=1 before numpy reads it; a user's value stays."""
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if preset is not None:
        env["OPENBLAS_NUM_THREADS"] = preset
    done = subprocess.run([sys.executable, "-c", BLAS_PROBE], capture_output=True, text=True, env=env, timeout=120)
    assert f"BLAS {expected}" in done.stderr.splitlines(), done.stderr


def test_numpy_already_loaded_is_left_as_it_is() -> None:
    """After numpy's import the variable does nothing: the Python API's caller keeps their environment."""
    environ: dict[str, str] = {}
    assert not one_blas_thread(environ, {"numpy": object()}) and environ == {}
    assert not one_blas_thread({"OPENBLAS_NUM_THREADS": "4"}, {})
    assert one_blas_thread(environ, {}) and environ == {"OPENBLAS_NUM_THREADS": "1"}
