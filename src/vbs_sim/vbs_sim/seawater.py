"""Sea water: density and hydrostatic pressure versus depth.

``constant`` model (the paper's, section 5: rho_f = 1025 kg/m^3 below 100 m): rho(z) = rho_f,
p(z) = p_atm + rho_f g z. ``gsw`` model (the paper's future work, section 6): in-situ density
from TEOS-10 (``gsw``) for the profile's practical salinity and in-situ temperature, tabulated
once on a uniform depth grid; p(z) = p_atm + integral of rho g dz (trapezoid on that grid),
so pressure and density stay consistent with the profile's g. Depth z positive down [m];
pressures absolute [Pa]. Above the surface (z < 0) the values of z = 0 apply.
"""
from __future__ import annotations

import numpy as np

from vbs_sim.profile_schema import ProfileError, SeaParams

DBAR_PER_PA = 1.0e-4


class SeaWater:
    """Density and absolute pressure at a depth. Scalar methods are cheap (plant step)."""

    def __init__(self, sea: SeaParams):
        self.params = sea
        self.g_mps2 = sea.gravity_mps2
        self.p_atm_pa = sea.atmospheric_pressure_pa
        self.model = sea.density_model
        self.rho0_kgpm3 = sea.density_kgpm3
        if self.model == "gsw":
            self._build_table(sea)

    def _build_table(self, sea: SeaParams) -> None:
        try:
            import gsw  # optional dependency: only when sea.density_model is gsw
        except ImportError as exc:  # pragma: no cover - gsw is in the venv
            raise ProfileError("sea.density_model = 'gsw' needs the gsw package "
                               "(pip install gsw)") from exc
        n = int(np.ceil(sea.table_max_depth_m / sea.table_step_m)) + 1
        self._dz = sea.table_step_m
        z = np.arange(n) * self._dz
        p_dbar = gsw.p_from_z(-z, sea.latitude_deg)          # sea pressure for gsw's inputs
        sa = gsw.SA_from_SP(sea.practical_salinity_psu, p_dbar, sea.longitude_deg,
                            sea.latitude_deg)
        ct = gsw.CT_from_t(sa, sea.temperature_c, p_dbar)
        rho = np.asarray(gsw.rho(sa, ct, p_dbar), dtype=float)
        if not np.all(np.isfinite(rho)):
            raise ProfileError("sea: gsw returned non-finite density; check "
                               "practical_salinity_psu, temperature_c, latitude/longitude")
        p = self.p_atm_pa + np.concatenate(
            ([0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * self.g_mps2 * self._dz)))
        self._z_table = z
        self._rho_table = rho
        self._p_table = p
        self._rho_list = rho.tolist()          # python floats: fast scalar lookup
        self._p_list = p.tolist()
        self._n = n
        self.rho0_kgpm3 = float(rho[0])

    # ---- scalar (plant step)
    def density_kgpm3(self, depth_m: float) -> float:
        if self.model == "constant":
            return self.rho0_kgpm3
        return self._lookup(self._rho_list, depth_m, extrapolate_p=False)

    def pressure_pa(self, depth_m: float) -> float:
        """Absolute hydrostatic pressure at depth [Pa]."""
        if depth_m <= 0.0:
            return self.p_atm_pa
        if self.model == "constant":
            return self.p_atm_pa + self.rho0_kgpm3 * self.g_mps2 * depth_m
        return self._lookup(self._p_list, depth_m, extrapolate_p=True)

    def _lookup(self, table: list[float], depth_m: float, extrapolate_p: bool) -> float:
        if depth_m <= 0.0:
            return table[0]
        x = depth_m / self._dz
        i = int(x)
        if i >= self._n - 1:  # beyond the table: hold density, extend pressure linearly
            if extrapolate_p:
                return table[-1] + self._rho_list[-1] * self.g_mps2 * (depth_m - self._z_table[-1])
            return table[-1]
        f = x - i
        return table[i] + f * (table[i + 1] - table[i])

    # ---- vectorised (batch, report)
    def density_array(self, depth_m: np.ndarray) -> np.ndarray:
        z = np.asarray(depth_m, dtype=float)
        if self.model == "constant":
            return np.full_like(z, self.rho0_kgpm3)
        return np.interp(np.maximum(z, 0.0), self._z_table, self._rho_table)

    def pressure_array(self, depth_m: np.ndarray) -> np.ndarray:
        z = np.maximum(np.asarray(depth_m, dtype=float), 0.0)
        if self.model == "constant":
            return self.p_atm_pa + self.rho0_kgpm3 * self.g_mps2 * z
        p = np.interp(z, self._z_table, self._p_table)
        beyond = z > self._z_table[-1]
        p[beyond] = self._p_table[-1] + self._rho_table[-1] * self.g_mps2 * (
            z[beyond] - self._z_table[-1])
        return p
