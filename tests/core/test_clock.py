import threading

import pytest

from dea_bench.core.clock import VirtualClock


def test_virtual_clock_advances_at_once_and_tells_listeners():
    clock = VirtualClock()
    seen = []
    clock.add_listener(lambda t0, t1: seen.append((t0, t1)))
    clock.sleep(2.5)
    clock.sleep(0.0)
    clock.sleep(float("nan"))
    clock.sleep(-1.0)
    clock.sleep(0.5)
    assert clock.now() == 3.0
    assert seen == [(0.0, 2.5), (2.5, 3.0)]


def test_every_calls_back_on_its_grid_outside_the_lock_and_can_be_cancelled() -> None:
    clock = VirtualClock(1.0)
    seen: list[tuple[float, float]] = []
    listened: list[float] = []
    clock.add_listener(lambda t0, t1: listened.append(t1))

    # The callback reads the clock from another thread, as a simulated instrument's server
    # does: it would deadlock if the clock's lock were held.
    def tick(t: float) -> None:
        box: list[float] = []
        reader = threading.Thread(target=lambda: box.append(clock.now()))
        reader.start()
        reader.join(5.0)
        seen.append((t, box[0]))

    cancel = clock.every(0.25, tick)
    clock.sleep(0.6)
    assert seen == [(1.25, 1.25), (1.5, 1.5)]
    assert listened == [1.25, 1.5, 1.6] and clock.now() == 1.6
    cancel()
    clock.sleep(1.0)
    assert len(seen) == 2


def test_every_at_a_huge_bench_time_does_not_spin() -> None:
    clock = VirtualClock(5e301)  # t + 0.005 == t here
    calls: list[float] = []
    clock.every(0.005, calls.append)
    clock.sleep(1e290)
    assert calls == [] and clock.now() == 5e301 + 1e290


def test_a_sleep_with_until_ends_at_the_first_tick_where_it_holds() -> None:
    # a step loop's sleep on the virtual clock ends where the watchdog tripped, not later
    clock = VirtualClock()
    ticks: list[float] = []
    clock.every(0.005, ticks.append)
    clock.sleep(1.0, until=lambda: len(ticks) >= 3)
    assert clock.now() == pytest.approx(0.015) and len(ticks) == 3
    clock.sleep(0.02, until=lambda: False)  # never true: the whole sleep
    assert clock.now() == pytest.approx(0.035)
