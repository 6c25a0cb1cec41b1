"""The apex's uncertainty budget in a run (issue 24): one source switched on in the simulator
grows its own term in steps.csv while the others stay, and the total is the size of the
errors against the simulator's truth.

Short dry runs of the Fig. 7 sweep (0 to 1.2 kV, three frames a step) on benches/simulated.toml
with the dome's own scatter off, so that each source shows alone (e2e: a second each); the
chi2 test runs the benchmark's default condition (that scatter on) on 0 to 1.5 kV, two seeds
(a few seconds, in the quick loop); the whole benchmark condition is slow.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dea_bench.bench.config import load_bench
from dea_bench.benchmarks import uncertainty
from dea_bench.benchmarks.uncertainty import Condition, bench_config, dry_run, figures
from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.balloon.row import BUDGET_COLUMNS, COLUMNS
from dea_bench.protocols.balloon.uncertainty import ROW_COLUMNS, RepeatEstimate, case_scatter
from dea_bench.vision.detect import UNIFORM_SIGMA

REPO = Path(__file__).resolve().parents[2]
FIG7 = (REPO / "protocols" / "paper-fig7-voltage-sweep.toml").read_text()
QUIET = {"apex_noise_m": 0.0}  # the dome's own scatter off: each source alone
TERMS = ("fit", "floor", "rim", "scale", "pressure", "repeat")
E2E = pytest.mark.e2e  # whole dry runs, a second each (conftest.py: MARKERS); the chi2 test stays in the quick loop


def short_protocol(folder: Path, stop: str = "1.2kV", frames: int = 3, specimen: str = "") -> Any:
    text = FIG7.replace('stop = "3kV"', f'stop = "{stop}"')
    text = text.replace("frames_per_step = 5", f"frames_per_step = {frames}")
    text = text.replace("permittivity_rel = 2.72\n", f"permittivity_rel = 2.72\n{specimen}")
    path = folder / f"short-{stop}-{frames}-{len(specimen)}.toml"
    path.write_text(text)
    return load_protocol(path)


def medians(rows: list[dict[str, Any]]) -> dict[str, float]:
    """Each term's median over the measured steps (0 where never estimated), m."""
    out = {}
    for name in TERMS:
        values = [float(r[f"apex_sigma_{name}_m"]) for r in rows if r[f"apex_sigma_{name}_m"] not in ("", None)]
        out[name] = float(np.median(values)) if values else 0.0
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """Dry runs by name, each once: {name: rows}."""
    folder = tmp_path_factory.mktemp("budget")
    base = load_bench(REPO / "benches" / "simulated.toml")
    cache: dict[str, list[dict[str, Any]]] = {}

    def run(name: str, simulation: dict[str, Any] | None = None, camera: dict[str, Any] | None = None, **kw: Any):
        if name not in cache:
            config = bench_config(Condition(name, {**QUIET, **(simulation or {})}, camera or {}), 1, base)
            if "given_scale" in kw:
                data = config.model_dump(mode="python", exclude_unset=True)
                data.setdefault("camera", {}).update(kw["given_scale"])
                config = type(config).model_validate(data)
            protocol = short_protocol(folder, specimen=kw.get("specimen", ""))
            result = dry_run(protocol, config, folder / name)
            assert result["status"] == "completed" and len(result["rows"]) == 13
            cache[name] = result["rows"]
        return cache[name]

    return run


@E2E
def test_the_budget_columns_are_the_rows_and_add_up_to_the_total(runs: Any) -> None:
    assert BUDGET_COLUMNS == ROW_COLUMNS and set(BUDGET_COLUMNS) < set(COLUMNS)
    for row in runs("base"):
        terms = [float(row[c]) for c in BUDGET_COLUMNS if row[c] not in ("", None)]
        assert float(row["apex_uncertainty_m"]) == pytest.approx(math.sqrt(sum(t * t for t in terms)), rel=1e-9)


@E2E
def test_camera_noise_grows_the_fit_term_and_leaves_the_floor_and_the_pressure(runs: Any) -> None:
    base, noisy = medians(runs("base")), medians(runs("noise", camera={"noise_std": 12.0}))
    assert noisy["fit"] > 3.0 * base["fit"]
    assert noisy["floor"] == pytest.approx(base["floor"], rel=0.01)
    assert noisy["pressure"] == pytest.approx(base["pressure"], abs=0.2e-6)  # the same transducer readings


@E2E
def test_blur_grows_the_fit_and_the_scale_terms_and_leaves_the_floor_and_the_pressure(runs: Any) -> None:
    base, blurred = medians(runs("base")), medians(runs("blur", camera={"blur_px": 2.5}))
    assert blurred["fit"] > 2.0 * base["fit"]
    assert blurred["scale"] > 1.3 * base["scale"]  # the footprint's flanks, extrapolated through the blur
    assert blurred["floor"] == pytest.approx(base["floor"], rel=0.01)
    assert blurred["pressure"] == pytest.approx(base["pressure"], abs=0.2e-6)


@E2E
def test_a_jittering_head_grows_the_pressure_term_and_leaves_the_frames_terms(runs: Any) -> None:
    base, jitter = medians(runs("base")), medians(runs("jitter", {"head_jitter_pa": 3.0}))
    # 3 Pa at 2.9-3.4 um/Pa (the model's d(apex)/dp at 1.37 kPa with the water column).
    assert 4e-6 < jitter["pressure"] < 14e-6 and jitter["pressure"] > 3.0 * base["pressure"] + 2e-6
    for name in ("fit", "floor", "rim", "scale"):
        assert jitter[name] == pytest.approx(base[name], rel=0.3), name


@E2E
def test_the_domes_own_scatter_is_the_repeat_term(runs: Any) -> None:
    base, scatter = medians(runs("base")), medians(runs("scatter", {"apex_noise_m": 20e-6}))
    assert base["repeat"] < 3e-6 and 10e-6 < scatter["repeat"] < 40e-6
    for name in ("fit", "floor", "rim", "scale"):
        assert scatter[name] == pytest.approx(base[name], rel=0.3), name


@E2E
def test_a_stated_pipe_radius_tolerance_is_the_scale_term_alone(runs: Any) -> None:
    base = runs("base")
    toleranced = runs("radius tolerance", specimen='radius_tolerance = "1%"\n')
    for plain, stated in zip(base, toleranced, strict=True):
        assert stated["apex_measured_m"] == plain["apex_measured_m"]  # the same frames, the same apex
        apex_m = float(plain["apex_measured_m"])
        relative = float(plain["apex_sigma_scale_m"]) / apex_m
        expected = apex_m * math.hypot(relative, 0.01 * UNIFORM_SIGMA)
        assert float(stated["apex_sigma_scale_m"]) == pytest.approx(expected, rel=1e-6)
        for name in ("fit", "floor", "rim", "pressure"):
            assert stated[f"apex_sigma_{name}_m"] == plain[f"apex_sigma_{name}_m"], name


@E2E
def test_a_given_scale_off_by_half_its_tolerance_is_covered_by_its_scale_term(runs: Any) -> None:
    """[camera] metres_per_pixel 0.5 % larger than the simulated camera's true scale, stated
    to 1 %: every apex is 0.5 % high, and the scale term (1 % / sqrt 3 of it) covers that."""
    given = {"metres_per_pixel": 50e-6 * 1.005, "metres_per_pixel_tolerance": 0.01}
    rows = runs("given scale", given_scale=given)
    for row in rows:
        apex_m, truth_m = float(row["apex_measured_m"]), float(row["truth_m"])
        assert apex_m / truth_m - 1.0 == pytest.approx(0.005, abs=0.0015)
        assert float(row["apex_sigma_scale_m"]) == pytest.approx(apex_m * 0.01 * UNIFORM_SIGMA, rel=1e-9)
        assert abs(apex_m - truth_m) < 2.0 * float(row["apex_uncertainty_m"])


def test_the_total_is_the_size_of_the_errors_against_the_truth(tmp_path: Path) -> None:
    """The benchmark's default condition (the dome's own 5 um scatter on), 0 to 1.5 kV, two
    seeds: chi2/dof against the simulator's truth within 0.5..2 with the total; with the error
    bars as they were before the budget (the frames' terms over sqrt(frames)) above 2."""
    protocol = short_protocol(tmp_path, stop="1.5kV", frames=5)
    base = load_bench(REPO / "benches" / "simulated.toml")
    rows: list[dict[str, Any]] = []
    for seed in (1, 2):
        result = dry_run(protocol, bench_config(uncertainty.CONDITIONS[0], seed, base), tmp_path / f"seed{seed}")
        assert result["status"] == "completed"
        rows += result["rows"]
    found = figures(rows, frames=5)
    low, high = uncertainty.CHI2_RANGE
    assert low <= found["chi2_dof"] <= high, found
    assert found["chi2_dof_before"] > high, found


@pytest.mark.slow
@E2E
def test_the_benchmarks_default_condition_meets_its_target() -> None:
    """The whole Fig. 7 sweep, the benchmark's seeds (about 15 s)."""
    (result,) = uncertainty.run(conditions=uncertainty.CONDITIONS[:1])
    assert result["target_met"], result


def test_the_repeat_term_waits_for_four_degrees_of_freedom_and_inflates_few() -> None:
    """The scatter of 7 steps about a parabola has 4 degrees of freedom: the t factor 4 / 2."""
    rng = np.random.default_rng(3)
    x = np.arange(7) * 100.0
    y = 1e-6 * (3.0 + 0.01 * x + rng.normal(0.0, 5.0, x.size))
    estimate = RepeatEstimate()
    estimate.current = case_scatter(x[:6], y[:6], np.zeros(6))
    assert estimate.dof == pytest.approx(3.0) and estimate.repeat_m() is None
    estimate.current = case_scatter(x, y, np.zeros(7))
    rss = float(np.sum((y - np.polyval(np.polyfit(x, y, 2), x)) ** 2))
    assert estimate.repeat_m() == pytest.approx(math.sqrt(rss / 4.0 * 2.0))
    # What the named terms explain is taken off: all of it, and nothing is left.
    estimate.current = case_scatter(x, y, np.full(7, 1.0))
    assert estimate.repeat_m() == 0.0


def test_the_tolerances_are_read_from_the_files_as_fractions(tmp_path: Path) -> None:
    from dea_bench.bench.config import BenchConfig
    from dea_bench.core.errors import ConfigError

    assert short_protocol(tmp_path, specimen='radius_tolerance = "0.2%"\n').spec.specimen.radius_tolerance == 0.002
    with pytest.raises(ConfigError, match="radius_tolerance"):
        short_protocol(tmp_path, specimen='radius_tolerance = "150%"\n')
    camera = BenchConfig.model_validate({"camera": {"metres_per_pixel": "50um", "metres_per_pixel_tolerance": "1%"}})
    assert camera.camera.metres_per_pixel_tolerance == pytest.approx(0.01)


def test_the_pressure_term_takes_the_transducers_own_noise_off() -> None:
    """Readings 2 Pa off the set pressure, the pairs' halves 1 Pa apart: the transducer's noise
    (from the pairs) is taken off, and what is left goes through the model's d(apex)/dp."""
    from types import SimpleNamespace

    from dea_bench.protocols.balloon.uncertainty import RunBudget, apex_slopes_m_per_pa

    protocol = load_protocol(REPO / "protocols" / "paper-fig7-voltage-sweep.toml")
    steps = protocol.steps()[:3]
    budget = RunBudget(protocol, SimpleNamespace(transducer=object()), water_column=True)
    budget.start_case(steps)
    measurement = SimpleNamespace(apex_uncertainty_m=3e-6, budget=None)
    for step, sign in zip(steps, (1.0, -1.0, 1.0), strict=True):
        p = step.pressure_pa + sign * 2.0
        found = budget.step(step, measurement, 7.4e-3, 7.4e-3, (p + 0.5, p - 0.5))
    noise_pa2 = 0.5 * 1.0**2  # half the pairs' squared difference
    assert budget.transducer_noise_pa() == pytest.approx(math.sqrt(noise_pa2))
    assert budget.pressure_sigma_pa() == pytest.approx(math.sqrt(4.0 - 0.5 * noise_pa2))
    slope = apex_slopes_m_per_pa(protocol, steps, True)[2]
    assert slope is not None and 2.5e-6 < slope < 3.5e-6  # m/Pa at 1.37 kPa, 0.2 kV, the water column
    assert found is not None and found.pressure_m == pytest.approx(slope * budget.pressure_sigma_pa())
    assert found.total_m == pytest.approx(math.hypot(3e-6, found.pressure_m))  # no repeat term yet
