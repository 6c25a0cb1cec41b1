"""The instrument registry (`dea_bench.bench.registry`): every instrument written down once.

The bench file's instrument sections, the addresses the bench opens, the simulators'
addresses, run.json's identities and the make-safe order all come from one table.
"""

from __future__ import annotations

from dea_bench.bench.config import BenchConfig, load_bench
from dea_bench.bench.registry import INSTRUMENTS, addresses_of, identities, make_safe_order


def test_every_instrument_section_of_the_bench_file_is_in_the_registry() -> None:
    """A section with an address (or the amplifier and camera, which have none) is an instrument."""
    with_address = {
        name
        for name, field in BenchConfig.model_fields.items()
        if "address" in (getattr(field.annotation, "model_fields", None) or {})
        or any(
            "address" in (getattr(arg, "model_fields", None) or {}) for arg in getattr(field.annotation, "__args__", ())
        )
    }
    names = {entry.name for entry in INSTRUMENTS}
    assert with_address and with_address <= names
    assert names - with_address == {"amplifier", "camera"}
    config = load_bench(None)
    assert all(hasattr(config, entry.name) for entry in INSTRUMENTS)


def test_the_hv_path_is_made_safe_in_the_order_that_removes_energy_first() -> None:
    assert [e.name for e in make_safe_order()] == ["function_generator", "interlock", "pressure_head", "camera"]


def test_the_simulators_serve_every_addressed_instrument() -> None:
    from dea_bench.core.clock import VirtualClock
    from dea_bench.simulators import start_simulated_bench

    config = load_bench(None)
    sim = start_simulated_bench(config, VirtualClock())
    try:
        assert set(addresses_of(config)) <= set(sim.addresses)
    finally:
        sim.stop()


def test_the_simulators_table_and_the_registry_name_the_same_addressed_instruments() -> None:
    """A new instrument is an entry in each: the simulated start-up iterates its own table,
    which must name exactly the registry's instruments that have an address."""
    from dea_bench.simulators.bench import SIMULATED

    assert {e.name for e in SIMULATED} == {e.name for e in INSTRUMENTS if e.addressed}


def test_the_record_names_every_instrument_but_the_amplifier_it_is_built_from() -> None:
    recorded = identities(object())  # a double without drivers: every identity None, none missing
    assert set(recorded) == {e.name for e in INSTRUMENTS} - {"amplifier"}
    assert all(value is None for value in recorded.values())
