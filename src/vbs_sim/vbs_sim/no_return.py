"""How deep an emergency drain stops a sinking vehicle, and the no-return depth below which
draining cannot stop it at all (issue 10; ../shared/notes/safety.md).

A water-ballast VBS has one way back up: pumping water out against the sea. The drain
pump's head is p_sea(z) - p_tank(m_w) (eq. 4 for the tank air), and its flow falls to zero
at the pump's shut-off head (section 4.2: 6.8 bar). A vehicle that is heavy by dB and
sinking must shed more than dB of water before it stops; the deeper it gets, the less the
pump delivers. From some depth on, it never stops: that is the no-return depth of dB.

The emergency drain modelled here is what the firmware's link-loss failsafe and the
driver's failsafes do: after a detection delay, the drain path open and the drain pump at
its maximum voltage. Heave by eq. 13-18 (submerged: dB g - k |w| w = (m + m_a) dw/dt),
tank water by the hydraulic circuit of vbs_sim.valves (pump curve of vbs_sim.pump.pump_model,
passive outflow when the tank air is above the sea), tank air by eq. 4 (sealed cushion).
Vectorised over many start states (numpy), semi-implicit Euler at ``dt_s``.

The vehicle starts at its terminal velocity for dB (a steady descent, the worst case for a
given dB) unless a velocity is given; dB = m_w - m_w,neutral (no unknown bias).

The same model stops an ascent (``direction=-1``: light by the excess, rising at its
terminal velocity, the fill path open and the pump filling at its maximum voltage after the
delay; the shallowest point, the surface stopping it at 0 m): the controller's
stopping-distance envelope (vbs_control.recovery.StopEnvelope) uses both directions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vbs_sim.calibration import Calibration
from vbs_sim.profile import VehicleProfile
from vbs_sim.pump import pump_model
from vbs_sim.seawater import SeaWater
from vbs_sim.tank import BallastTank
from vbs_sim.valves import DRAIN, FILL, HydraulicCircuit

HEAD_TABLE_PA = np.linspace(-6.0e5, 1.0e6, 801)   # p_sea - p_tank over which drain flow is tabulated
NO_STOP_DEPTH_M = 1000.0                          # a descent past this is called lost
DEFAULT_DELAY_S = 2.0                             # the firmware watchdog's default (2000 ms)


@dataclass(frozen=True)
class DrainModel:
    """The parameters of the emergency drain for one vehicle (SI)."""

    dry_mass_kg: float
    added_mass_kg: float
    drag_k_kgpm: float              # 1/2 C_D rho A_p (eq. 13)
    displaced_volume_m3: float
    gravity_mps2: float
    density_kgpm3: float
    neutral_water_mass_kg: float
    tank: BallastTank
    sea: SeaWater
    drain_flow_m3ps: np.ndarray     # out of the tank, on HEAD_TABLE_PA (pump at max voltage)
    fill_flow_m3ps: np.ndarray | None = None   # into the tank, the same (fill path open)

    @classmethod
    def from_profile(cls, profile: VehicleProfile, calibration: Calibration | None = None,
                     voltage_v: float | None = None) -> DrainModel:
        hull = profile.hull
        rho = profile.surface_density_kgpm3
        circuit = HydraulicCircuit(profile.valves, pump_model(profile, calibration))
        volts = profile.pump.max_voltage_v if voltage_v is None else voltage_v
        p_ref = profile.sea.atmospheric_pressure_pa + 5.0e5
        flow = np.array([-circuit.flows(volts, DRAIN, False, True, p_ref + h, p_ref, rho)[0]
                         for h in HEAD_TABLE_PA])
        fill = np.array([circuit.flows(volts, FILL, True, False, p_ref + h, p_ref, rho)[0]
                         for h in HEAD_TABLE_PA])
        return cls(dry_mass_kg=hull.dry_mass_kg, added_mass_kg=profile.added_mass_kg,
                   drag_k_kgpm=0.5 * hull.drag_coefficient * rho * hull.projected_area_m2,
                   displaced_volume_m3=hull.displaced_volume_m3,
                   gravity_mps2=profile.sea.gravity_mps2, density_kgpm3=rho,
                   neutral_water_mass_kg=profile.neutral_water_mass_kg,
                   tank=BallastTank.from_params(profile.tank), sea=SeaWater(profile.sea),
                   drain_flow_m3ps=np.maximum(flow, 0.0), fill_flow_m3ps=np.maximum(fill, 0.0))

    def terminal_velocity_mps(self, excess_kg):
        """Eq. 17 with dw/dt = 0, + down; 0 for a light or neutral vehicle."""
        excess = np.maximum(np.asarray(excess_kg, dtype=float), 0.0)
        return np.sqrt(excess * self.gravity_mps2 / self.drag_k_kgpm)

    def stop_depths_m(self, depth_m, excess_kg, velocity_mps=None,
                      delay_s: float = DEFAULT_DELAY_S, dt_s: float = 0.1,
                      max_time_s: float = 1200.0, direction: int = 1):
        """Deepest point of the descent when the drain starts ``delay_s`` from now [m];
        inf where the drain cannot stop it (lost). Broadcasts its array arguments.
        ``direction=-1``: an ascent, ``excess_kg`` light (+) and a fill braking it; the
        shallowest point (>= 0: the surface stops it)."""
        up = direction < 0
        z, excess = np.broadcast_arrays(np.asarray(depth_m, dtype=float),
                                        np.asarray(excess_kg, dtype=float))
        z = z.astype(float).copy()
        w = (self.terminal_velocity_mps(excess) if velocity_mps is None
             else np.broadcast_to(np.asarray(velocity_mps, dtype=float), z.shape).copy())
        if up and velocity_mps is None:
            w = -w
        rho, g = self.density_kgpm3, self.gravity_mps2
        v_w = np.clip((self.neutral_water_mass_kg + (-excess if up else excess)) / rho, 0.0,
                      self.tank.max_water_volume_m3)
        air = self.tank.sealed_air_content
        n = self.tank.polytropic_index
        table = self.fill_flow_m3ps if up else self.drain_flow_m3ps
        z_max = z.copy()
        running = np.ones(z.shape, dtype=bool)
        lost = np.zeros(z.shape, dtype=bool)
        q = np.zeros(z.shape)
        steps_delay = int(math.ceil(delay_s / dt_s - 1e-9))
        step = 0
        while running.any() and step * dt_s < max_time_s:
            draining = step >= steps_delay
            if draining:
                v_air = np.maximum(self.tank.inner_volume_m3 - v_w, self.tank.min_air_volume_m3)
                head = self.sea.pressure_array(z) - air / v_air ** n      # eq. 4
                q = np.interp(head, HEAD_TABLE_PA, table)
                moved = (np.minimum(v_w + q * dt_s, self.tank.max_water_volume_m3) if up
                         else np.maximum(v_w - q * dt_s, 0.0))
                v_w = np.where(running, moved, v_w)
            d_b = self.dry_mass_kg + rho * v_w - rho * self.displaced_volume_m3     # eq. 14
            inertia = self.dry_mass_kg + rho * v_w + self.added_mass_kg
            a = (d_b * g - self.drag_k_kgpm * np.abs(w) * w) / inertia           # eq. 15-17
            w = np.where(running, w + a * dt_s, w)
            z = np.where(running, z + w * dt_s, z)                              # eq. 18
            step += 1
            if up:                               # rising: the shallowest point, the surface
                z_max = np.minimum(z_max, np.maximum(z, 0.0))
                running &= ~((draining & (w >= 0.0)) | (z <= 0.0))
                continue
            z_max = np.maximum(z_max, z)
            stopped = running & draining & (w <= 0.0)
            # heavy with the pump stalled: deeper only raises the head, so it never recovers
            sunk = running & ((z > NO_STOP_DEPTH_M) | (draining & (q <= 0.0) & (d_b > 0.0)))
            lost |= sunk
            running &= ~(stopped | sunk)
        lost |= running                          # still sinking at the time limit
        return np.where(lost, math.inf, z_max)


@dataclass(frozen=True)
class RecoveryEnvelope:
    """Stop depths of an emergency drain on a grid of start depth x excess mass, for quick
    look-ups at the control rate (the driver's interlock, the controller's plan)."""

    depths_m: np.ndarray          # start depths, ascending [m]
    excess_kg: np.ndarray         # net buoyancy at the start (heavy +), ascending [kg]
    stops_m: np.ndarray           # [depth, excess] deepest point, inf = lost
    delay_s: float

    @classmethod
    def build(cls, model: DrainModel, max_depth_m: float, max_excess_kg: float,
              delay_s: float = DEFAULT_DELAY_S, depth_step_m: float = 1.0,
              excess_step_kg: float = 0.05) -> RecoveryEnvelope:
        depths = np.arange(0.0, max_depth_m + 0.5 * depth_step_m, depth_step_m)
        excess = np.arange(0.0, max_excess_kg + 0.5 * excess_step_kg, excess_step_kg)
        zz, ee = np.meshgrid(depths, excess, indexing="ij")
        stops = model.stop_depths_m(zz, ee, delay_s=delay_s)
        return cls(depths, excess, stops, delay_s)

    @classmethod
    def from_profile(cls, profile: VehicleProfile, calibration: Calibration | None = None,
                     delay_s: float = DEFAULT_DELAY_S, **grid) -> RecoveryEnvelope:
        """Grid to 1.5 x the rated depth and the tank's whole heavy range."""
        max_excess = profile.max_water_mass_kg - profile.neutral_water_mass_kg
        return cls.build(DrainModel.from_profile(profile, calibration),
                         1.5 * profile.limits.rated_depth_m, max(max_excess, 0.1),
                         delay_s, **grid)

    def _cell(self, depth_m: float, excess_kg: float) -> tuple[int, int]:
        i = int(np.searchsorted(self.depths_m, depth_m, side="right"))
        j = int(np.searchsorted(self.excess_kg, excess_kg, side="left"))
        return min(i, len(self.depths_m) - 1), min(j, len(self.excess_kg) - 1)

    def stop_depth_m(self, depth_m: float, excess_kg: float) -> float:
        """Conservative look-up: the grid point at or beyond (deeper, heavier) the state,
        plus the depth between it and the state; inf when that point is lost or the state
        is beyond the grid."""
        if excess_kg <= 0.0:
            return max(depth_m, 0.0)
        if depth_m > self.depths_m[-1] or excess_kg > self.excess_kg[-1]:
            return math.inf
        i, j = self._cell(max(depth_m, 0.0), excess_kg)
        stop = float(self.stops_m[i, j])
        return stop + max(0.0, depth_m - float(self.depths_m[i]))

    def no_return_depth_m(self, excess_kg: float) -> float:
        """Shallowest grid start depth from which a drain cannot stop ``excess_kg`` [m];
        inf when the drain stops it from every depth of the grid."""
        if excess_kg <= 0.0:
            return math.inf
        if excess_kg > self.excess_kg[-1]:
            return 0.0
        j = int(np.searchsorted(self.excess_kg, excess_kg, side="left"))
        lost = np.isinf(self.stops_m[:, j])
        return float(self.depths_m[np.argmax(lost)]) if lost.any() else math.inf

    def max_excess_kg(self, depth_m: float, stop_limit_m: float) -> float:
        """Largest excess (grid) whose drain from ``depth_m`` stops at or above
        ``stop_limit_m`` [kg] (0 when even the smallest step is too much)."""
        best = 0.0
        for excess in self.excess_kg[1:]:
            if self.stop_depth_m(depth_m, float(excess)) > stop_limit_m:
                break
            best = float(excess)
        return best

    def margin_m(self, depth_m: float, excess_kg: float) -> float:
        """No-return depth of the present excess minus the present depth [m] (inf when
        light or never lost)."""
        return self.no_return_depth_m(excess_kg) - depth_m
