"""The reservoir's stage as the simulated plant moves it: microsteps, speeds, homing, warnings.

Pure kinematics, no clock and no lock: the plant (`dea_bench.simulators.plant.Plant`) owns
one, steps it with its own time steps under its lock, and reads its true position for the
head's height. The reported position is the true one minus an offset until the stage has
homed (the controller powers up reading 0 wherever it is); the warnings are the Zaber
controller's flags: WR (not homed), NI (a motion interrupted), FS (stalled at the end of
its travel).
"""

from __future__ import annotations

import math


class StageKinematics:
    """One stage's state, in microsteps (see the module docstring)."""

    def __init__(self, start_steps: float, travel_steps: int, configured_speed_steps_per_s: float) -> None:
        self.travel_steps = travel_steps
        self.configured_speed_steps_per_s = configured_speed_steps_per_s
        self.true_steps = float(min(max(start_steps, 0), travel_steps))
        self.offset_steps = self.true_steps  # the controller powers up reading 0
        self.target_steps: float | None = None
        self.homing = False
        self.max_speed_steps_per_s: float | None = None  # `set maxspeed`; None: the configured speed
        self.move_speed_steps_per_s: float | None = None  # this move's speed (`move vel`)
        self.warnings: set[str] = {"WR"}

    @property
    def moving(self) -> bool:
        """True while a move or the homing is under way."""
        return self.target_steps is not None or self.homing

    @property
    def max_speed(self) -> float:
        """The maximum speed (moves and homing), microsteps/s."""
        return self.max_speed_steps_per_s or self.configured_speed_steps_per_s

    @property
    def speed(self) -> float:
        """The speed of the present (or next) move, microsteps/s."""
        return self.move_speed_steps_per_s or self.max_speed

    def step(self, dt_s: float) -> str | None:
        """Move for `dt_s`; return a line for the plant's log when the stage stalls."""
        target = 0.0 if self.homing else self.target_steps
        if target is None:
            return None
        step = self.speed * dt_s
        stop_at = min(max(target, 0.0), float(self.travel_steps))
        delta = stop_at - self.true_steps
        if abs(delta) > step:
            self.true_steps += math.copysign(step, delta)
            return None
        self.true_steps = stop_at
        stalled = None
        if self.homing:
            self.homing = False
            self.offset_steps = 0.0
            self.warnings.discard("WR")
        elif stop_at != target:  # ran into the end of travel: a stall
            self.warnings.add("FS")
            stalled = "stage stalls at the end of its travel"
        self.target_steps = None
        return stalled

    def move_abs(self, steps: int) -> bool:
        """Start a move to reported position `steps`; False if outside the travel."""
        if not (0 <= steps <= self.travel_steps):
            return False
        self.homing = False
        self.target_steps = float(steps) + self.offset_steps
        return True

    def home(self) -> None:
        """Start homing: move to the home sensor at 0, then positions are referenced."""
        self.target_steps = None
        self.homing = True
        self.move_speed_steps_per_s = None

    def stop(self) -> None:
        """Stop; a motion cut short sets NI."""
        if self.moving:
            self.warnings.add("NI")
        self.target_steps = None
        self.homing = False

    @property
    def position_steps(self) -> int:
        """The position the controller reports, microsteps."""
        return round(self.true_steps - self.offset_steps)

    def clear_warnings(self) -> set[str]:
        """Clear the clearable warnings (not WR); return those that were set."""
        before = set(self.warnings)
        self.warnings &= {"WR"}
        return before
