"""The simulated plant: the physical truth behind every simulated instrument.

One object, one lock. It holds the membrane (the project's most accurate model with the
configured deviations: its state and shape in `membrane_truth.py`, `plant.truth`; its
failures and ageing here), the HV amplifier (driven by the generator's channel, slew- and
current-limited, charging and leakage current: `amplifier.HvStage`, `plant.hv`), the
reservoir on its stage (finite speed, head -> pressure, leaks: `stage.py`, `water_supply.py`)
and the faults (`faults.py`). Time comes from the bench clock: a VirtualClock
calls the plant's listener on every advance; with a real clock the plant integrates
lazily up to `clock.now()` on every access.

Lock order: the virtual clock's lock is taken before the plant's (listener); the plant
never asks the clock for the time while holding its own lock.
"""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from dea_bench.core.bench_defaults import AMPLIFIER_GAIN_V_PER_V, AMPLIFIER_SLEW_RATE_V_PER_S, STAGE_METRES_PER_STEP
from dea_bench.core.clock import Clock
from dea_bench.core.constants import STANDARD_GRAVITY_M_S2, WATER_DENSITY_KG_M3

# The frames' shapes (model/fast.py `profile_shape`) need scipy.integrate: loaded with the
# plant, not at the first frame under its lock.
from dea_bench.model import neo_hookean  # noqa: F401
from dea_bench.model.fast import profile_shape
from dea_bench.model.membrane import Membrane
from dea_bench.simulators.amplifier import MAX_SUBSTEP_S, SHORT_RESISTANCE_OHM, HvStage
from dea_bench.simulators.config import FaultSpec, SimulationConfig
from dea_bench.simulators.faults import FaultInjector, InstrumentGate
from dea_bench.simulators.lifetime import LifetimeLaw, damage_threshold
from dea_bench.simulators.membrane_truth import PROFILE_POINTS, MembraneState, MembraneTruth, true_state
from dea_bench.simulators.reservoir import DomeVolume
from dea_bench.simulators.stage import StageKinematics
from dea_bench.simulators.water_supply import WaterSupply

if TYPE_CHECKING:
    from dea_bench.simulators.waveform import Waveform

log = logging.getLogger(__name__)

SNAP_TO_BREAKDOWN_S = 0.05  # a snapped membrane thins until it breaks down
RUPTURE_FLASH_S = 0.1  # how long a rupturing membrane is seen blown out before it is gone
BREAKDOWN_SPIKE_S = 1.0  # how long the monitors show the discharge spike
# An amplifier in "trip" mode switches its HV off this long after its current reaches the
# limit (its own protection circuit, far faster than any software watchdog).
OVERCURRENT_TRIP_S = 1e-4
# The lifetime's random stream: (seed, this), apart from the plant's noise stream.
LIFETIME_STREAM = 23


@dataclass(frozen=True)
class PlantSettings:
    """Every number the plant needs, in SI units (built from a bench file by `from_bench`)."""

    membrane: Membrane
    sim: SimulationConfig = field(default_factory=SimulationConfig)
    gain_v_per_v: float = AMPLIFIER_GAIN_V_PER_V
    rating_v: float = 5000.0
    slew_rate_v_per_s: float = AMPLIFIER_SLEW_RATE_V_PER_S
    current_limit_a: float = 1.0e-3
    # At the current limit the amplifier either holds the current there ("limit") or
    # switches its HV off, latched until the HV enable is cycled ("trip").
    overcurrent: str = "limit"
    bandwidth_hz: float = math.inf  # small-signal -3 dB bandwidth (one pole); inf: slew rate only
    leakage_resistance_ohm: float = 1.0e11
    metres_per_step: float = STAGE_METRES_PER_STEP
    stage_speed_m_per_s: float = 5e-3  # [simulation] stage_speed_m_per_s, else [pressure_head] speed_m_per_s
    head_zero_steps: int = 0
    water_density_kg_m3: float = WATER_DENSITY_KG_M3
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2
    # A water-filled pipe (the bench's pressure_head.medium): the pressure falls with height
    # inside the dome, in the membrane's truth as in the models' water column.
    water_column: bool = False
    # An interlock relay in the amplifier's HV-enable loop: with one fitted, the amplifier
    # delivers HV only while the loop is closed.
    interlock_fitted: bool = False
    # The reservoir's inner diameter ([pressure_head] reservoir_diameter): the dome's water
    # comes out of it and its level falls (dea_bench.simulators.reservoir). None: it does not.
    reservoir_diameter_m: float | None = None

    @classmethod
    def from_bench(cls, config: Any, specimen: Membrane | None = None) -> PlantSettings:
        """Build settings from a BenchConfig (read duck-typed) and the protocol's specimen."""
        sim = getattr(config, "simulation", None) or SimulationConfig()
        amplifier = getattr(config, "amplifier", None)
        head = getattr(config, "pressure_head", None)
        base = specimen or Membrane(sim.specimen_radius_m, sim.specimen_thickness_m, sim.specimen_youngs_modulus_pa)
        membrane = Membrane(
            radius_m=base.radius_m,
            thickness_m=base.thickness_m * sim.thickness_factor,
            youngs_modulus_pa=base.youngs_modulus_pa * sim.modulus_factor,
            poisson_ratio=base.poisson_ratio,
            permittivity_rel=base.permittivity_rel,
        )
        defaults = cls(membrane=membrane)

        def pick(override: float | None, section: Any, name: str, default: float) -> float:
            if override is not None:
                return float(override)
            value = getattr(section, name, None)
            return float(value) if value is not None else default

        return cls(
            membrane=membrane,
            sim=sim,
            gain_v_per_v=pick(sim.amplifier_gain_v_per_v, amplifier, "gain_v_per_v", defaults.gain_v_per_v),
            rating_v=sim.amplifier_rating_v,
            slew_rate_v_per_s=pick(
                sim.amplifier_slew_rate_v_per_s, amplifier, "slew_rate_v_per_s", defaults.slew_rate_v_per_s
            ),
            current_limit_a=pick(sim.amplifier_current_limit_a, amplifier, "current_limit_a", defaults.current_limit_a),
            overcurrent=str(
                getattr(sim, "amplifier_overcurrent", None) or getattr(amplifier, "overcurrent", None) or "limit"
            ),
            bandwidth_hz=float(getattr(sim, "amplifier_bandwidth_hz", None) or math.inf),
            leakage_resistance_ohm=sim.leakage_resistance_ohm,
            metres_per_step=pick(None, head, "metres_per_step", defaults.metres_per_step),
            head_zero_steps=int(pick(None, head, "head_zero_steps", defaults.head_zero_steps)),
            water_density_kg_m3=pick(None, head, "water_density_kg_m3", defaults.water_density_kg_m3),
            water_column=head is not None and getattr(head, "medium", "water") == "water",
            gravity_m_s2=pick(None, head, "gravity_m_s2", defaults.gravity_m_s2),
            stage_speed_m_per_s=pick(sim.stage_speed_m_per_s, head, "speed_m_per_s", defaults.stage_speed_m_per_s),
            interlock_fitted=getattr(config, "interlock", None) is not None,
            reservoir_diameter_m=getattr(head, "reservoir_diameter", None),
        )


class Plant:
    """The simulated bench's physical state; thread-safe. Units: V, A, Pa, m, s, steps."""

    def __init__(self, settings: PlantSettings, clock: Clock) -> None:
        self.settings = settings
        self._clock = clock
        self._lock = threading.RLock()
        self.rng = np.random.default_rng(settings.sim.seed)
        self._t_s = clock.now()
        self.start_s = self._t_s
        self.events: list[tuple[float, str]] = []
        # The generator channel, the interlock loop and the amplifier's output.
        self.hv = HvStage(wave_origin_s=self._t_s)
        # Membrane: "intact", "snapped" (blown out, about to fail) or "ruptured" (gone).
        self._membrane_state = "intact"
        self._pending: list[tuple[float, str]] = []
        self.truth = MembraneTruth()  # the membrane's state and shape, cached
        self._settled_state: tuple[object, ...] | None = None  # after an idle step: what it left
        # Reservoir stage, in microsteps; reported = true - offset until homed.
        sim = settings.sim
        start = settings.head_zero_steps if sim.start_steps is None else sim.start_steps
        self._stage = StageKinematics(
            start, sim.stage_travel_steps, settings.stage_speed_m_per_s / settings.metres_per_step
        )
        self.water = WaterSupply(
            settings, self.start_s, DomeVolume(settings.membrane, settings.water_column, true_state, profile_shape)
        )
        self.faults = FaultInjector(settings.sim.faults, self._lock, self.start_s)
        # A stochastic lifetime ([simulation.lifetime]): damage accumulated at the true field
        # until it reaches this specimen's threshold, drawn from a stream of its own.
        self.lifetime_law: LifetimeLaw | None = None
        self.lifetime_threshold = math.inf
        self.lifetime_damage = 0.0
        life = getattr(settings.sim, "lifetime", None)
        if life is not None:
            self.lifetime_law = LifetimeLaw(life.shape, life.scale, life.reference_field, life.exponent)
            stream = np.random.default_rng([settings.sim.seed, LIFETIME_STREAM])
            self.lifetime_threshold = damage_threshold(self.lifetime_law, stream)
        add_listener = getattr(clock, "add_listener", None)
        if add_listener is not None:
            add_listener(lambda t_from, t_to: self._advance_locked(t_to))
        # The model's first answer loads its table (and, with the water column, scipy's root
        # finder: ~0.3 s): here, not later under the lock while an instrument's reply waits.
        self._truth_now()

    # ---- time ---------------------------------------------------------------------
    @property
    def clock(self) -> Clock:
        """The bench clock the plant integrates on."""
        return self._clock

    @property
    def lock(self) -> threading.RLock:
        """The plant's one lock (shared with the fault injector)."""
        return self._lock

    def update(self) -> None:
        """Integrate up to the clock's now (the real-clock path; a no-op if up to date)."""
        now = self._clock.now()  # outside the lock: see the module's lock order
        if now > self._t_s:  # already there (a virtual clock's listener brought it): no lock
            self._advance_locked(now)

    @property
    def time_s(self) -> float:
        """Return the plant's bench time in s."""
        with self._lock:
            return self._t_s

    def _advance_locked(self, t_to: float) -> None:
        with self._lock:
            self._advance(t_to)

    def _advance(self, t_to: float) -> None:
        if self._t_s < t_to and self._settled():
            # Nothing moves: a step would give the same state. Time passes, the faults' own
            # triggers are still checked (an after_s fault lands on a step boundary, below).
            self._t_s = t_to
            self._apply_faults(self.faults.check_plant(self._t_s, self.hv.v_out))
            return
        before = None
        while self._t_s < t_to:
            before = self._state_signature()
            t_next = t_to
            if self._changing():
                t_next = min(t_next, self._t_s + self._substep_s())
                if not (t_next > self._t_s):  # t + substep == t at huge bench times: one step
                    t_next = t_to
            for when in [p[0] for p in self._pending] + self.faults.due_times() + self._lifetime_due():
                if self._t_s < when < t_next:
                    t_next = when
            self._step(t_next - self._t_s)
            self._t_s = t_next
            self._check_lifetime()
            self._fire_pending()
            self._apply_faults(self.faults.check_plant(self._t_s, self.hv.v_out))
            self._check_membrane()
            self._check_overcurrent()
        # Settled only after a step that changed nothing (the step after a slew still drops
        # the charging current): the next steps would change nothing either.
        if before is None:
            return  # already at t_to: nothing stepped, nothing learnt
        after = self._state_signature()
        self._settled_state = after if before == after and self._idle() else None

    def _idle(self) -> bool:
        """True when no part of the plant changes with time on its own: the output at its
        target, nothing pending or in flight (a trip, a spike), the stage still, no leak."""
        return self._still() and not self._changing()

    def _still(self) -> bool:
        """True when nothing is pending or in flight (a trip, a spike), the stage is still and nothing leaks."""
        return (
            not self._pending
            and not self._stage.moving
            and self.water.leak_rate_pa_per_s == 0.0
            and not self._t_s < self.hv.spike_until_s
        )

    def _state_signature(self) -> tuple[object, ...]:
        """Everything a step reads (and the current it writes): equal signatures, equal steps."""
        return (
            self.hv.v_out,
            self.hv.current_a,
            self.hv.gen_on,
            self.hv.gen_level_v,
            self.hv.gen_load_ohm,
            self.hv.waveform,
            self.hv.interlock_closed,
            self.hv.tripped,
            self.hv.shorted,
            self._membrane_state,
            self._stage.true_steps,
            self.water.leak_loss_pa,
            id(self.settings),
        )

    def _settled(self) -> bool:
        """True when the last step left the plant idle and nothing has changed it since, and
        no after_s fault is due before the next step ends (a step would then change nothing).
        An ageing specimen under a field is never settled: its damage grows."""
        if self._ageing():
            return False
        settled = self._settled_state
        if settled is None or self.faults.due_times() or settled != self._state_signature():
            return False
        if self.hv.waveform is None:
            # Everything `_changing` reads is in the signature (the settings by identity), and
            # it was False when the plant settled: only what lies outside it is asked again.
            return self._still()
        return self._idle()

    def _check_overcurrent(self) -> None:
        """An amplifier in "trip" mode whose current reaches its limit switches its HV off."""
        s = self.settings
        if s.overcurrent != "trip" or self.hv.tripped or any(a == "trip" for _, a in self._pending):
            return
        demand_a = self.hv.demand_a(self._t_s)
        if demand_a >= s.current_limit_a * (1.0 - 1e-9) or self.hv.shorted:
            self._pending.append((self._t_s + OVERCURRENT_TRIP_S, "trip"))

    def _changing(self) -> bool:
        # Stage motion and leaks are linear in time and integrate exactly in one step; a
        # slewing HV output is substepped because the load capacitance and the at_voltage
        # triggers depend on it along the way.
        if self.hv.shorted and not self.hv.tripped:  # pinned at the current limit: nothing left to resolve
            return False
        hv, waveform = self.hv, self.hv.waveform
        if hv.gen_on and waveform is not None and waveform.changes_with_time(MAX_SUBSTEP_S) and self._hv_permitted():
            return True
        return abs(self._amplifier_target_v() - self.hv.v_out) > 1e-9

    def _substep_s(self) -> float:
        return self.hv.substep_s()

    # ---- ageing ------------------------------------------------------------------------
    def _ageing(self) -> bool:
        return (
            self.lifetime_law is not None
            and self._membrane_state == "intact"
            and not self.hv.shorted
            and self.hv.v_out > 0.0
        )

    def true_field_v_per_m(self) -> float:
        """The true field at the pole, V/m: the HV output over the stretched thickness H / (l1 l2)."""
        with self._lock:
            if self._membrane_state != "intact" or self.hv.v_out <= 0.0:
                return 0.0
            return self.hv.v_out * self._truth_now().area_stretch / self.settings.membrane.thickness_m

    def _lifetime_due(self) -> list[float]:
        """The bench time the damage reaches the threshold at the present field (a step ends there)."""
        if not self._ageing():
            return []
        assert self.lifetime_law is not None
        rate = self._damage_rate_per_s()
        if rate <= 0.0:
            return []
        return [self._t_s + max(self.lifetime_threshold - self.lifetime_damage, 0.0) / rate]

    def _damage_rate_per_s(self) -> float:
        if not self._ageing():
            return 0.0
        assert self.lifetime_law is not None
        return self.lifetime_law.damage_rate_per_s(self.true_field_v_per_m())

    def _age(self, rate_per_s: float, dt_s: float) -> None:
        """Add a step's damage (at the field at its start)."""
        if rate_per_s > 0.0 and self._ageing():
            self.lifetime_damage += rate_per_s * dt_s

    def _check_lifetime(self) -> None:
        """Break down once the damage has reached the specimen's threshold (after a step)."""
        if self._ageing() and self.lifetime_damage >= self.lifetime_threshold * (1.0 - 1e-12):
            self._log(f"lifetime reached: damage {self.lifetime_damage:.6g} at {self.hv.v_out:.0f} V")
            self.breakdown()

    def _step(self, dt_s: float) -> None:
        damage_rate_per_s = self._damage_rate_per_s()
        self._step_amplifier(dt_s)
        self._step_stage(dt_s)
        self.water.step_leak(self._stage.true_steps, dt_s)
        self._age(damage_rate_per_s, dt_s)

    # ---- generator and amplifier ------------------------------------------------------
    def set_generator(self, level_v: float, output_on: bool, load_ohm: float, waveform: Waveform | None = None) -> None:
        """Set what the generator channel drives: programmed level (V), output, load setting,
        and, for a non-DC shape, the waveform (sampled in bench time; `level_v` is then unused).

        The waveform's phase counts from the first call that passes it unchanged.
        """
        self.update()
        with self._lock:
            if not output_on and self.hv.tripped:  # the HV enable cycled: the trip resets
                self.hv.tripped = False
                self._log("amplifier over-current trip reset (HV enable off)")
            if bool(output_on) != self.hv.gen_on:  # when HV went on and off, for latency figures
                self._log(f"generator output {'on' if output_on else 'off'}")
            self.hv.gen_level_v = float(level_v)
            self.hv.gen_on = bool(output_on)
            self.hv.gen_load_ohm = float(load_ohm)
            if waveform != self.hv.waveform:
                self.hv.wave_origin_s = self._t_s
            if waveform is not None and waveform.origin_s is not None:  # the generator's running phase
                self.hv.wave_origin_s = waveform.origin_s
            self.hv.waveform = waveform

    def set_interlock(self, closed: bool) -> None:
        """Open or close the amplifier's interlock loop (no effect without an interlock fitted)."""
        self.update()
        with self._lock:
            if not closed and self.hv.tripped and self.settings.interlock_fitted:
                self.hv.tripped = False
                self._log("amplifier over-current trip reset (interlock open)")
            self.hv.interlock_closed = bool(closed)

    @property
    def interlock_closed(self) -> bool:
        """Return True while the interlock loop is closed (HV permitted)."""
        with self._lock:
            return self.hv.interlock_closed

    def _hv_permitted(self) -> bool:
        return self.hv.permitted(self.settings)

    @property
    def amplifier_input_v(self) -> float:
        """Return the voltage at the amplifier's (high-Z) input, V."""
        self.update()
        with self._lock:
            return self._amplifier_input_v()

    def _amplifier_input_v(self, t_s: float | None = None) -> float:
        return self.hv.input_v(self._t_s if t_s is None else t_s)

    def _amplifier_target_v(self, t_s: float | None = None) -> float:
        return self.hv.target_v(self.settings, self._t_s if t_s is None else t_s)

    def _capacitance_f(self) -> float:
        m = self.settings.membrane
        area_stretch = 1.0
        if self._membrane_state == "intact":
            area_stretch = self._truth_now().area_stretch
        # Incompressible: thickness H / (l1 l2) and area A l1 l2, so C grows as (l1 l2)^2.
        return m.permittivity_f_per_m * math.pi * m.radius_m**2 * area_stretch**2 / m.thickness_m

    def _step_amplifier(self, dt_s: float) -> None:
        ruptured = self._membrane_state == "ruptured"
        leak_r = self.settings.leakage_resistance_ohm if not ruptured else math.inf
        self.hv.step(self.settings, self._t_s, dt_s, lambda: 1e-12 if ruptured else self._capacitance_f(), leak_r)

    def monitor_outputs(self) -> tuple[float, float]:
        """Return (true HV output V, true output current A) at one instant (a meter's scan)."""
        self.update()
        with self._lock:
            current_a = self.hv.demand_a(self._t_s)
            return self.hv.v_out, current_a

    @property
    def hv_output_v(self) -> float:
        """Return the true HV output, V."""
        self.update()
        with self._lock:
            return self.hv.v_out

    @property
    def hv_current_a(self) -> float:
        """Return the true HV output current, A (the discharge spike right after breakdown)."""
        return self.monitor_outputs()[1]

    @property
    def amplifier_tripped(self) -> bool:
        """Return True while the amplifier's own over-current trip holds its HV off."""
        self.update()
        with self._lock:
            return self.hv.tripped

    @property
    def hv_output_enabled(self) -> bool:
        """Return True while the generator drives the amplifier (its output is on)."""
        self.update()
        with self._lock:
            return self.hv.gen_on

    # ---- membrane -------------------------------------------------------------------
    def _truth_now(self) -> MembraneState:
        s = self.settings
        return self.truth.state(s.membrane, s.water_column, self.pressure_at_membrane_pa(), self.hv.v_out)

    def pressure_at_membrane_pa(self) -> float:
        """Gauge pressure the membrane sees, Pa (never below 0: suction is not modelled)."""
        with self._lock:
            return max(self._pressure_pa(), 0.0)

    def _check_membrane(self) -> None:
        if self._membrane_state != "intact":
            return
        state = self._truth_now()
        if not state.exists:
            self._log(
                f"membrane snaps through ({state.status}) at {self.hv.v_out:.0f} V, "
                f"{self.pressure_at_membrane_pa():.0f} Pa"
            )
            self._membrane_state = "snapped"
            follow = "breakdown" if self.hv.v_out > 0 else "rupture"
            self._pending.append((self._t_s + SNAP_TO_BREAKDOWN_S, follow))

    def _fire_pending(self) -> None:
        due = [p for p in self._pending if p[0] <= self._t_s]
        self._pending = [p for p in self._pending if p[0] > self._t_s]
        for _, action in due:
            if action == "trip":
                self.hv.tripped = True
                self.hv.spike_until_s = min(self.hv.spike_until_s, self._t_s)  # it no longer feeds the arc
                self._log(f"amplifier over-current trip at {self.hv.v_out:.0f} V: HV off (latched)")
            elif action == "breakdown":
                self.breakdown()
            elif action == "gone":
                self._membrane_state = "ruptured"
                self._log("membrane gone")
            elif action == "rupture":
                self.rupture()

    # ---- faults -------------------------------------------------------------------------
    def gate(self, instrument: str) -> InstrumentGate:
        """Return the fault gate a line server uses for `instrument`."""
        return InstrumentGate(self, instrument)

    def count_command(self, instrument: str) -> None:
        """Bring the plant up to now (real clock), count one command to `instrument`, apply what fires."""
        self.update()
        with self._lock:
            fired = self.faults.count_command(instrument, self._t_s)
            if fired:
                self._apply_faults(fired)

    def _apply_faults(self, fired: list[FaultSpec]) -> None:
        """Log each fault that fired; apply those that act on the physics (lock held)."""
        for spec in fired:
            self.events.append((self._t_s, f"fault {spec.kind} ({spec.trigger})"))
            if spec.kind == "breakdown":
                self.breakdown(spec.spike_current_a)
            elif spec.kind == "rupture":
                self.rupture()
            elif spec.kind == "leak":
                assert spec.leak_rate_pa_per_s is not None  # the schema requires it
                self.start_leak(spec.leak_rate_pa_per_s)
            elif spec.kind == "reset":  # the generator's *RST state: output off, 50 ohm, level 0
                if self.hv.gen_on:
                    self._log("generator output off")
                self.hv.gen_on = False
                self.hv.gen_load_ohm = 50.0
                self.hv.gen_level_v = 0.0
                self.hv.waveform = None
                self._log("function generator reset to its defaults (output off)")

    def breakdown(self, spike_current_a: float | None = None) -> None:
        """Break the membrane down: discharge spike over the limit, HV collapses, rupture."""
        with self._lock:
            if self.hv.shorted:
                return
            limit = self.settings.current_limit_a
            self.hv.spike_a = spike_current_a if spike_current_a is not None else 10.0 * limit
            self.hv.spike_until_s = self._t_s + BREAKDOWN_SPIKE_S
            self.hv.shorted = True
            self.hv.v_out = min(self.hv.v_out, limit * SHORT_RESISTANCE_OHM)
            self._log(f"electrical breakdown: spike {self.hv.spike_a:.3g} A, HV collapses")
            self._check_overcurrent()  # the spike is over the limit: a tripping amplifier trips now
            self.rupture()

    def rupture(self) -> None:
        """Rupture the membrane: it blows out for a moment, then there is no dome."""
        with self._lock:
            if self._membrane_state == "ruptured" or any(a == "gone" for _, a in self._pending):
                return
            self._membrane_state = "snapped"
            self._pending.append((self._t_s + RUPTURE_FLASH_S, "gone"))
            self._log("membrane ruptures")

    @property
    def membrane_state(self) -> str:
        """Return "intact", "snapped" (blown out, failing) or "ruptured" (gone)."""
        self.update()
        with self._lock:
            return self._membrane_state

    @property
    def apex_m(self) -> float:
        """Return the true apex deflection, m (0 once the membrane is gone)."""
        self.update()
        with self._lock:
            if self._membrane_state == "ruptured":
                return 0.0
            if self._membrane_state == "snapped":
                return self._blown_out_apex_m()
            return self._truth_now().apex_m

    def _blown_out_apex_m(self) -> float:
        return 1.5 * self.settings.membrane.radius_m  # past a hemisphere: visibly failing

    def profile(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Return the true profile (radius_m, deflection_m) from the axis to the clamp, or None
        once the membrane is gone."""
        self.update()
        with self._lock:
            if self._membrane_state == "ruptured":
                return None
            state = self._truth_now()
            if self._membrane_state == "intact" and state.exists:
                shape = self.truth.shape(self.settings.membrane, self.settings.water_column)
                if shape is not None:
                    return shape[0].copy(), shape[1] * state.apex_m
            # Blown out, flat, or no profile from the model: the paper's plate shape, scaled.
            m = self.settings.membrane
            rho = np.linspace(0.0, 1.0, PROFILE_POINTS)
            plate = (1.0 - rho**2) * (1.0 - (1.0 + m.poisson_ratio) / (5.0 + m.poisson_ratio) * rho**2)
            apex_m = self._blown_out_apex_m() if self._membrane_state == "snapped" else state.apex_m
            apex_m = apex_m if math.isfinite(apex_m) else 0.0
            return rho * m.radius_m, plate * apex_m

    # ---- reservoir stage -----------------------------------------------------------------
    def _pressure_pa(self) -> float:
        return self.water.pressure_pa(self._stage.true_steps, self._t_s, self._membrane_state, self.hv.v_out, self._log)

    @property
    def dome_volume_m3(self) -> float:
        """The water the dome holds above the clamp plane, m^3 (solved with a finite reservoir only)."""
        return self.water.dome_volume_m3

    @property
    def pressure_pa(self) -> float:
        """Return the true gauge pressure at the membrane, Pa (what a transducer reads)."""
        self.update()
        with self._lock:
            return self._pressure_pa()

    @property
    def warnings(self) -> set[str]:
        """The stage controller's warning flags, as they are now (WR, NI, FS)."""
        return self._stage.warnings

    @property
    def stage_speed_steps_per_s(self) -> float:
        """Return the speed of the present (or next) move, microsteps/s."""
        return self._stage.speed

    @property
    def stage_max_speed_steps_per_s(self) -> float:
        """Return the stage's maximum speed (moves and homing), microsteps/s."""
        return self._stage.max_speed

    def set_stage_max_speed(self, steps_per_s: float) -> None:
        """Set the maximum speed, microsteps/s (> 0), as the controller's `maxspeed` does."""
        self.update()
        with self._lock:
            self._stage.max_speed_steps_per_s = float(steps_per_s)
            self._stage.move_speed_steps_per_s = None

    def set_stage_speed(self, steps_per_s: float) -> None:
        """Set the speed of the move about to start, microsteps/s (> 0)."""
        self.update()
        with self._lock:
            self._stage.move_speed_steps_per_s = float(steps_per_s)

    def _step_stage(self, dt_s: float) -> None:
        stalled = self._stage.step(dt_s)
        if stalled is not None:
            self._log(stalled)

    def stage_move_abs(self, steps: int) -> bool:
        """Start a move to reported position `steps`; False if outside the travel."""
        self.update()
        with self._lock:
            return self._stage.move_abs(steps)

    def stage_home(self) -> None:
        """Start homing: move to the home sensor at 0, then positions are referenced."""
        self.update()
        with self._lock:
            self._stage.home()

    def stage_stop(self, emergency: bool = False) -> None:
        """Stop the stage; a motion cut short sets NI."""
        self.update()
        with self._lock:
            self._stage.stop()

    @property
    def stage_position_steps(self) -> int:
        """Return the position the controller reports, microsteps."""
        self.update()
        with self._lock:
            return self._stage.position_steps

    @property
    def stage_busy(self) -> bool:
        """Return True while the stage moves or homes."""
        self.update()
        with self._lock:
            return self._stage.moving

    @property
    def stage_warnings(self) -> frozenset[str]:
        """Return the stage's warning flags (WR not homed, NI interrupted, FS stalled)."""
        self.update()
        with self._lock:
            return frozenset(self._stage.warnings)

    def clear_warnings(self) -> set[str]:
        """Clear the clearable warnings (not WR); return those that were set."""
        with self._lock:
            return self._stage.clear_warnings()

    def start_leak(self, rate_pa_per_s: float) -> None:
        """Start a leak: the pressure at the membrane falls at `rate_pa_per_s` Pa/s."""
        with self._lock:
            self.water.leak_rate_pa_per_s += rate_pa_per_s
            self._log(f"leak starts: {rate_pa_per_s:g} Pa/s")

    # ---- noise and log ---------------------------------------------------------------------
    def gauss(self, sigma: float) -> float:
        """Return one normal sample with std `sigma` from the plant's seeded generator."""
        with self._lock:
            return float(self.rng.normal(0.0, sigma)) if sigma > 0 else 0.0

    def _log(self, text: str) -> None:
        self.events.append((self._t_s, text))
        log.info("plant t=%.3f s: %s", self._t_s, text)
