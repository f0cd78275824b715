"""The economy brake as ONE mass step: where to send it and how large, from eq. 17.

A slow economy cruise rides a few grams of net buoyancy (0.05 m/s: ~10 g). Braking it with
rate commands at depth costs pump runs of the 9 V flow and its trims (measured at 60 m: two
drains of 9.5 + 7 g for a cruise of 8.2 g, twice the water, ~2100 J/kg there). A timed
pulse (BallastCommand.MODE_MASS_STEP, the hold's gram-level steps) moves the water once.

After a step that leaves the vehicle light by eps (the travel direction's sign), eq. 17
with the valves closed (constant water mass, no compressibility in the model) is

    (m + m_a) dw/dt = -g eps - k w^2        (k = 1/2 rho C_D A_p, eq. 13)

and from the speed w_0 it stops after (integrate w dw / (dw/dt))

    D = (m + m_a) / (2 k) ln(1 + k w_0^2 / (g eps)),  i.e.  eps = k w_0^2 / (g (e^(2kD/(m+m_a)) - 1)).

With eps a fraction f of the cruise's drag k w_0^2 / g, D = (m + m_a) / (2 k) ln(1 + 1/f):
the same distance at every speed (the standalone VBS: 0.47 m x ln 5 = 0.76 m for f = 0.25).
The step is the cruise's net buoyancy plus eps (the drain at depth is the energy: a small f
drains less and stops later); the hold then moves eps back (a fill at depth: the open valve).
"""
from __future__ import annotations

import math

from .model import VehicleModel


def stop_distance_m(model: VehicleModel, lightness_fraction: float) -> float:
    """D at which a step leaving the vehicle ``lightness_fraction`` x its drag light stops
    it (module docstring) [m]; independent of the speed."""
    return model.inertia_kg / (2.0 * model.drag_k_kgpm) * math.log1p(1.0 / lightness_fraction)


def lightness_to_stop_kg(model: VehicleModel, speed_mps: float, distance_m: float) -> float:
    """eps: the net lightness [kg] that stops the vehicle from ``speed_mps`` within
    ``distance_m`` (module docstring); inf for no distance."""
    if distance_m <= 0.0:
        return math.inf
    drag_kg = model.drag_k_kgpm * speed_mps * speed_mps / model.gravity_mps2
    return drag_kg / math.expm1(2.0 * model.drag_k_kgpm * distance_m / model.inertia_kg)
