"""Ballast tank: sizing (eq. 3) and the air cushion (eq. 4, Boyle; polytropic option).

The tank is rigid and holds water below an air cushion. The air obeys p V_air^n = K with
n = 1 (isothermal, the paper's Boyle's law) or 1 < n <= 1.4 (fast, adiabatic-like fills).
K is the "air content" of the cushion: fixed while the tank is sealed, reduced when the
relief valve vents air.

Relief valve (paper section 3: a pressure relief valve "open to the fluid medium"): it sits
on the air side and opens when p_tank - p_sea exceeds its cracking pressure, venting AIR to
the sea until the difference is back at the cracking pressure. Venting is irreversible: the
cushion then holds less air, so (i) later fills need less pump head, and (ii) when the water
is pumped back out, the air expands below its original pressure: p < P_a at the same water
level, the suction the paper warns may buckle the tank (section 3). Water never enters
through the relief valve (it is one-way, tank -> sea).
"""
from __future__ import annotations

from dataclasses import dataclass

from vbs_sim.profile_schema import ProfileError, TankParams


def inner_volume_for_buoyancy_m3(delta_b_kg: float, volumetric_efficiency: float,
                                 density_kgpm3: float) -> float:
    """Eq. 3: V_inner = dB / (eta_v rho_f)."""
    if not 0.0 < volumetric_efficiency <= 1.0:
        raise ValueError(f"volumetric_efficiency = {volumetric_efficiency}: allowed (0, 1]")
    return delta_b_kg / (volumetric_efficiency * density_kgpm3)


def boyle_pressure_pa(water_volume_m3: float, inner_volume_m3: float,
                      reference_pressure_pa: float, reference_water_volume_m3: float = 0.0,
                      polytropic_index: float = 1.0) -> float:
    """Eq. 4 generalised: P_2 = P_a (V_air,ref / V_air)^n, V_air = V_inner - V_ff.

    With V_ff,ref = 0 and n = 1 this is the paper's P_a / (1 - V_ff / V_inner).
    """
    v_air = inner_volume_m3 - water_volume_m3
    if v_air <= 0.0:
        raise ValueError(f"water_volume_m3 = {water_volume_m3} fills the tank "
                         f"(inner_volume_m3 = {inner_volume_m3}): no air left")
    v_ref = inner_volume_m3 - reference_water_volume_m3
    return reference_pressure_pa * (v_ref / v_air) ** polytropic_index  # eq. 4


@dataclass(frozen=True)
class BallastTank:
    """Air cushion relations for one tank; the plant keeps the state (water volume, K)."""
    inner_volume_m3: float
    polytropic_index: float
    reference_pressure_pa: float
    reference_water_volume_m3: float
    relief_cracking_pressure_pa: float
    min_air_volume_m3: float

    @classmethod
    def from_params(cls, tank: TankParams) -> BallastTank:
        if tank.air_reference_water_volume_m3 >= tank.inner_volume_m3:
            raise ProfileError("tank.air_reference_water_volume_m3 must be below "
                               "tank.inner_volume_m3 [m^3]")
        return cls(inner_volume_m3=tank.inner_volume_m3,
                   polytropic_index=tank.polytropic_index,
                   reference_pressure_pa=tank.air_reference_pressure_pa,
                   reference_water_volume_m3=tank.air_reference_water_volume_m3,
                   relief_cracking_pressure_pa=tank.relief_cracking_pressure_pa,
                   min_air_volume_m3=tank.min_air_volume_fraction * tank.inner_volume_m3)

    @property
    def sealed_air_content(self) -> float:
        """K = p V_air^n of the cushion as sealed (no venting yet) [Pa m^(3n)]."""
        v_air = self.inner_volume_m3 - self.reference_water_volume_m3
        return self.reference_pressure_pa * v_air ** self.polytropic_index

    @property
    def max_water_volume_m3(self) -> float:
        """Physical maximum: the tank full but for the numerical air floor."""
        return self.inner_volume_m3 - self.min_air_volume_m3

    def air_volume_m3(self, water_volume_m3: float) -> float:
        v = self.inner_volume_m3 - water_volume_m3
        return v if v > self.min_air_volume_m3 else self.min_air_volume_m3

    def air_pressure_pa(self, water_volume_m3: float, air_content: float) -> float:
        """p = K / V_air^n (eq. 4)."""
        v = self.air_volume_m3(water_volume_m3)
        if self.polytropic_index == 1.0:
            return air_content / v
        return air_content / v ** self.polytropic_index

    def relief_limit_pa(self, sea_pressure_pa: float) -> float:
        return sea_pressure_pa + self.relief_cracking_pressure_pa

    def vent(self, water_volume_m3: float, air_content: float,
             sea_pressure_pa: float) -> tuple[float, bool]:
        """Relief valve: returns (new K, vented?). Vents air down to p_sea + cracking."""
        p = self.air_pressure_pa(water_volume_m3, air_content)
        p_max = self.relief_limit_pa(sea_pressure_pa)
        if p <= p_max:
            return air_content, False
        v = self.air_volume_m3(water_volume_m3)
        return p_max * v ** self.polytropic_index, True

    def water_volume_at_pressure_m3(self, pressure_pa: float, air_content: float) -> float:
        """Inverse of eq. 4: the water volume at which the cushion reaches a pressure."""
        v_air = (air_content / pressure_pa) ** (1.0 / self.polytropic_index)
        return self.inner_volume_m3 - v_air
