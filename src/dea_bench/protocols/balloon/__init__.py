"""The balloon kind: the inflated membrane swept in voltage, radius or pressure (the paper's Figs. 5 and 7)."""
