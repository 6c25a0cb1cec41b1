"""The protocol kinds: each validates its file, checks it before HV, runs its step loop and reports.

`balloon` (voltage, radius and pressure sweeps of the inflated membrane) and `uniaxial`
(the strips that measure E) have the same shape; `common` holds what they share. A kind
imports run/, safety/ and bench/, never another kind.
"""
