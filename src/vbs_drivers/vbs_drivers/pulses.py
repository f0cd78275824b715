"""Timed ballast pulses for BallastCommand.MODE_MASS_STEP: a signed water mass -> ONE pulse the
Uno times on its 1 ms tick (docs/protocol.md, commands O and U), sized from the models.

What the Uno does with a pulse (protocol 2):
- valve pulse (``voltage_v == 0``, command O): pump off, the direction's valve open (the
  other closed) for ``duration_ms``, then closed. Water moves by the pressure difference
  alone: in through the fill path while the sea is above the tank air, out through the drain
  path while the tank air is above the sea (vbs_sim.valves: the pumps' check valves block
  the reverse way);
- pump pulse (command U): the direction's valve opens, ``VALVE_SETTLE_MS`` later the pump
  runs ``duration_ms`` at ``voltage_v``, stops, ``VALVE_SETTLE_MS`` later the valve closes.
  While the pump runs, its path carries max(pump curve, passive flow); during the two settle
  phases only the passive flow.

Sizing (``size_pulse``): where the passive flow in the wanted direction delivers the mass
within ``PULSE_MS_MAX``, a valve pulse of duration = mass / passive rate (orifice flow of
vbs_sim.valves at the present sea and tank-air pressures; the tank air by Boyle's law eq. 4
taken at the middle of the step, so a long fill's rising cushion pressure is counted);
else a pump pulse at the lowest voltage that delivers the mass within ``PULSE_MS_MAX``
(9 V: the finest resolution; pump curve of vbs_sim.pump.pump_model, the voltage as the Uno's
PWM will apply it), the passive flow of the settle phases subtracted. A mass that even
14 V for ``PULSE_MS_MAX`` cannot move is clipped (``limited_by = "pulse_max"``); one that
rounds to less than 1 ms is not sent (``"pulse_min"``). The estimate of the mass moved
(``PulsePlan.mass_kg``) is what the driver reports in ActuatorState.last_step_mass_kg.

``pulse_phases`` lists what the Uno's outputs do during a pulse, for in-process users (the
closed-loop bench, the sizing tests) that apply it to a vbs_sim Plant.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from vbs_sim.plant import ActuatorCommand
from vbs_sim.tank import BallastTank
from vbs_sim.valves import HydraulicCircuit
from vbs_uno.board import PUMP_SUPPLY_MV, pump_pwm_for_mv, pump_voltage_for_pwm
from vbs_uno.protocol import PULSE_MS_MAX, PULSE_MS_MIN, VALVE_SETTLE_MS

from vbs_drivers.backends.base import Pulse
from vbs_drivers.interlocks import TankReading, pump_head_pa
from vbs_drivers.limits import DriverLimits

MS_PER_S = 1000.0
MV_PER_V = 1000.0

PULSE_MAX = "pulse_max"     # the step was clipped to the longest pulse at the top voltage
PULSE_MIN = "pulse_min"     # the step is below what 1 ms moves: nothing sent


@dataclass(frozen=True)
class PulsePlan:
    """A sized step: the pulse to send (None: nothing) and the model's estimate of it."""

    pulse: Pulse | None
    mass_kg: float            # [kg] signed water mass the pulse moves (model), + fills
    limited_by: str           # '' or PULSE_MAX / PULSE_MIN
    rate_kg_s: float = 0.0    # [kg/s] model rate while the valve is open / the pump runs


class PulseSizer:
    """The models a pulse is sized from: the hydraulic circuit (valves + pump curve), the tank
    cushion, the driver's limits, the Uno's PWM."""

    def __init__(self, circuit: HydraulicCircuit, tank: BallastTank, limits: DriverLimits,
                 supply_mv: int = PUMP_SUPPLY_MV):
        self.circuit = circuit
        self.tank = tank
        self.limits = limits
        self.supply_mv = supply_mv

    # -- rates ---------------------------------------------------------------------------
    def _air_pressure_after_pa(self, reading: TankReading, delta_kg: float) -> float:
        """Cushion pressure after ``delta_kg`` more water (Boyle, eq. 4, from the reading)."""
        rho = self.limits.water_density_kgpm3
        v_air = self.tank.inner_volume_m3 - reading.water_mass_kg / rho
        v_air_after = v_air - delta_kg / rho
        floor = self.tank.min_air_volume_m3
        if v_air <= floor or v_air_after <= floor:
            return reading.tank_air_pressure_pa
        n = self.tank.polytropic_index
        return reading.tank_air_pressure_pa * (v_air / v_air_after) ** n

    def passive_rate_kg_s(self, direction: int, sea_pa: float, tank_pa: float) -> float:
        """Forward flow through the open ``direction`` path by the pressures alone [kg/s]."""
        rho = self.limits.water_density_kgpm3
        dp = (sea_pa - tank_pa) if direction > 0 else (tank_pa - sea_pa)
        return self.circuit.passive_flow_m3ps(dp, rho) * rho

    def applied_voltage_v(self, voltage_v: float) -> float:
        """The mean voltage the Uno's PWM gives for a commanded voltage (whole mV, Timer0)."""
        mv = int(round(voltage_v * MV_PER_V))
        return pump_voltage_for_pwm(pump_pwm_for_mv(mv, self.supply_mv), self.supply_mv)

    def pump_rate_kg_s(self, direction: int, voltage_v: float, reading: TankReading) -> float:
        """Pump curve flow against the head of ``reading``, at the voltage the PWM applies
        [kg/s]."""
        head = pump_head_pa(direction, reading)
        q = self.circuit.pump.flow_m3ps(self.applied_voltage_v(voltage_v), head)
        return max(0.0, q) * self.limits.water_density_kgpm3

    # -- sizing --------------------------------------------------------------------------
    def size(self, mass_kg: float, reading: TankReading) -> PulsePlan:
        """ONE pulse for a signed water mass (+ fills) at the state of ``reading``."""
        if mass_kg == 0.0 or not math.isfinite(mass_kg):
            return PulsePlan(None, 0.0, "")
        plan = self._size(mass_kg, reading, mass_kg)
        if plan.limited_by == PULSE_MAX and plan.pulse is not None:
            # clipped: the cushion changes by what the pulse moves, not by what was asked
            plan = self._size(mass_kg, reading, plan.mass_kg)
        return plan

    def _size(self, mass_kg: float, reading: TankReading, moved_kg: float) -> PulsePlan:
        """The pulse for ``mass_kg``, the rates taken at the middle of ``moved_kg``."""
        d = 1 if mass_kg > 0.0 else -1
        m = abs(mass_kg)
        # the cushion pressure at the middle of the step (fill raises it, drain lowers it)
        tank_mid = self._air_pressure_after_pa(reading, 0.5 * moved_kg)
        sea = reading.sea_pressure_pa
        mid = TankReading(reading.water_mass_kg + 0.5 * moved_kg, sea, tank_mid)
        passive = self.passive_rate_kg_s(d, sea, tank_mid)
        t_max_s = PULSE_MS_MAX / MS_PER_S
        if passive > 0.0 and m / passive <= t_max_s:
            return self._plan(d, 0.0, m / passive, passive, 0.0)
        settle_s = 2.0 * VALVE_SETTLE_MS / MS_PER_S
        settle_kg = passive * settle_s
        lim = self.limits
        v = lim.pump_min_voltage_v
        rate = max(self.pump_rate_kg_s(d, v, mid), passive)
        need = max(m - settle_kg, 0.0)
        if rate <= 0.0:                      # the pump cannot move water against this head
            return PulsePlan(None, 0.0, PULSE_MAX)
        if need / rate > t_max_s:            # 9 V is too slow: the voltage that makes it
            head = pump_head_pa(d, mid)
            q = need / t_max_s / lim.water_density_kgpm3
            v = min(max(self.circuit.pump.voltage_for_flow(q, head), lim.pump_min_voltage_v),
                    lim.pump_max_voltage_v)
            v = self._voltage_reaching(d, v, need / t_max_s, mid)
            rate = max(self.pump_rate_kg_s(d, v, mid), passive)
        return self._plan(d, v, need / rate, rate, settle_kg)

    def _voltage_reaching(self, d: int, v: float, rate_kg_s: float, reading: TankReading
                          ) -> float:
        """The lowest whole-mV voltage from ``v`` up whose PWM rate reaches ``rate_kg_s``."""
        top = self.limits.pump_max_voltage_v
        while v < top and self.pump_rate_kg_s(d, v, reading) < rate_kg_s:
            v = min(top, round(v + 0.01, 2))
        return v

    def _plan(self, d: int, voltage_v: float, duration_s: float, rate: float,
              settle_kg: float) -> PulsePlan:
        ms = int(round(duration_s * MS_PER_S))
        limited = ""
        if ms > PULSE_MS_MAX:
            ms, limited = PULSE_MS_MAX, PULSE_MAX
        if ms < PULSE_MS_MIN:
            return PulsePlan(None, 0.0, PULSE_MIN, rate)
        mass = rate * ms / MS_PER_S + settle_kg
        return PulsePlan(Pulse(d, float(voltage_v), ms), d * mass, limited, rate)


def pulse_phases(pulse: Pulse, supply_mv: int = PUMP_SUPPLY_MV
                 ) -> list[tuple[float, ActuatorCommand]]:
    """What the Uno's outputs do during ``pulse``: [(duration_s, command)], in order (the pump
    at the mean voltage its PWM gives for the pulse's whole-mV voltage)."""
    d = pulse.direction
    path = ActuatorCommand(fill_valve_open=d > 0, drain_valve_open=d < 0)
    t_s = pulse.duration_ms / MS_PER_S
    if pulse.voltage_v <= 0.0:
        return [(t_s, path)]
    settle_s = VALVE_SETTLE_MS / MS_PER_S
    pwm = pump_pwm_for_mv(int(round(pulse.voltage_v * MV_PER_V)), supply_mv)
    running = ActuatorCommand(pump_voltage_v=pump_voltage_for_pwm(pwm, supply_mv),
                              pump_direction=d,
                              fill_valve_open=d > 0, drain_valve_open=d < 0)
    return [(settle_s, path), (t_s, running), (settle_s, path)]
