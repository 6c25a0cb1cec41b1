"""The uniaxial characterization (the paper's first experiment): E measured on the bench.

`protocol` (the study file), `runner` (the step loop on a Bench), `analysis` (Eq. 2 and
the fit of Eq. 1), `material` (the material file balloon protocols name), `report` (Fig. 2).
"""
