"""Everything that can switch the HV off, and what decides when: the guard, the watchdog, hv_off.

`hv_off` removes the HV and proves it; `watchdog` samples the monitors on its own sessions
and trips; `guard` is the one owner of a run's HV state; `roles` says what they need of a
bench; `settings` is the `[safety]` table every HV run shares.
"""
