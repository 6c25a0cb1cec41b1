"""Opt-in device tests: the options that enable them and the fixture that opens the bench.

Tests marked `device` run only with `--bench FILE`; tests marked `energize` (they put
HV on the output) also need `--energize`; tests marked `move_stage` (they move the
reservoir) also need `--move-stage`. Without the options those tests are skipped with
a reason, so the ordinary suite never touches an instrument. The `bench` fixture opens
the bench of `--bench FILE` on the wall clock and, whatever the test did, makes it
safe and closes it in a `finally`.
"""

from __future__ import annotations

import math
import signal
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import settings

from dea_bench.bench.config import load_bench
from dea_bench.bench.open import Bench, open_bench
from dea_bench.core.clock import RealClock

# Property tests draw the same examples on every run (CI included): a failure is then a
# regression, reproducible from the test alone, not luck of the draw.
settings.register_profile("dea-bench", derandomize=True, deadline=None)
settings.load_profile("dea-bench")

# A low voltage: enough for the monitor to read it well above its noise, far below any
# membrane's snap-through. A test voltage above this needs a code change, not an option.
MAX_HV_TEST_V = 500.0

MARKERS = {
    "device": "talks to the bench of --bench FILE (skipped without it)",
    "energize": "puts HV on the amplifier output (skipped without --bench and --energize)",
    "move_stage": "moves the pressure-head stage (skipped without --bench and --move-stage)",
    # The quick inner loop: `python -m pytest -m "not slow and not e2e" -n 2` (about a minute).
    "slow": "takes seconds on its own (a full solve, a built wheel, a 4k frame): left out of the quick loop",
    "e2e": "runs the command line or a whole dry run end to end (subprocesses, simulators, run folders)",
}


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("dea-bench device tests")
    group.addoption(
        "--bench",
        metavar="FILE",
        default=None,
        help="run the device tests (test_*_with_device.py) against this bench file",
    )
    group.addoption(
        "--energize",
        action="store_true",
        default=False,
        help="also run the device tests that put HV on the output (needs --bench)",
    )
    group.addoption(
        "--move-stage",
        action="store_true",
        default=False,
        help="also run the device tests that move the pressure-head stage (needs --bench)",
    )
    group.addoption(
        "--hv-test-v",
        type=float,
        default=100.0,
        metavar="VOLTS",
        help=f"HV of the --energize test, V (default 100, at most {MAX_HV_TEST_V:g})",
    )
    group.addoption(
        "--hv-tolerance-v",
        type=float,
        default=10.0,
        metavar="VOLTS",
        help="how far the voltage monitor may read from the setpoint, V (default 10)",
    )


def pytest_configure(config: pytest.Config) -> None:
    for name, text in MARKERS.items():
        config.addinivalue_line("markers", f"{name}: {text}")
    # The Ctrl-C tests send SIGINT to this process and to `sim serve` children, which inherit
    # its disposition. A suite started in the background by a non-interactive shell (`nohup
    # ... &`) inherits SIGINT ignored, and those tests would fail for the shell's sake: the
    # process gets Python's own Ctrl-C handler, as a suite started at a terminal has.
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if config.getoption("--bench") is None:
        for flag in ("--energize", "--move-stage"):
            if config.getoption(flag):
                raise pytest.UsageError(f"{flag} needs --bench FILE (the bench to run the device tests on)")
    elif getattr(config.option, "numprocesses", None):  # pytest-xdist's -n: worker processes
        raise pytest.UsageError(
            "--bench: the device tests talk to one real bench, one test at a time; run them without -n"
        )


def pytest_report_header(config: pytest.Config) -> str | None:
    path = config.getoption("--bench")
    if path is None:
        return None
    allowed = [flag for flag in ("--energize", "--move-stage") if config.getoption(flag)]
    also = ", ".join(allowed) or "nothing that energizes or moves"
    return f"device tests on bench file {path}; also allowed: {also}"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    has_bench = config.getoption("--bench") is not None
    for item in items:
        reason = None
        if item.get_closest_marker("energize") and not (has_bench and config.getoption("--energize")):
            reason = "puts HV on the output: pass --bench FILE and --energize"
        elif item.get_closest_marker("move_stage") and not (has_bench and config.getoption("--move-stage")):
            reason = "moves the pressure-head stage: pass --bench FILE and --move-stage"
        elif item.get_closest_marker("device") and not has_bench:
            reason = "device test: pass --bench FILE to run it on that bench"
        if reason is not None:
            item.add_marker(pytest.mark.skip(reason=reason))


@pytest.fixture
def bench_clock() -> RealClock:
    """The wall clock the device tests wait on (the bench and its frames use it too)."""
    return RealClock()


@pytest.fixture
def bench(request: pytest.FixtureRequest, bench_clock: RealClock) -> Iterator[Bench]:
    """Open the bench of `--bench FILE`; afterwards ALWAYS make it safe, then close it.

    A make_safe that fails is reported as an error of the test's teardown.
    """
    path = request.config.getoption("--bench")
    if path is None:
        pytest.skip("device test: pass --bench FILE to run it on that bench")
    opened = open_bench(load_bench(Path(path)), bench_clock)
    failures: list[Exception] = []
    try:
        yield opened
    finally:
        try:
            failures = opened.make_safe()
        finally:
            opened.close()
    if failures:
        raise AssertionError(f"bench make_safe failed after the test: {failures!r}")


@pytest.fixture
def hv_test_v(request: pytest.FixtureRequest) -> float:
    """The HV of the --energize test, V (checked: > 0 and at most MAX_HV_TEST_V)."""
    volts = request.config.getoption("--hv-test-v")
    if not (0.0 < volts <= MAX_HV_TEST_V):
        raise pytest.UsageError(f"--hv-test-v {volts!r} is outside (0, {MAX_HV_TEST_V:g}] V")
    return float(volts)


@pytest.fixture
def hv_tolerance_v(request: pytest.FixtureRequest) -> float:
    """How far the voltage monitor may read from the setpoint, V (> 0, finite)."""
    volts = request.config.getoption("--hv-tolerance-v")
    if not (0.0 < volts < math.inf):
        raise pytest.UsageError(f"--hv-tolerance-v {volts!r} must be > 0 V and finite")
    return float(volts)
