# The 3.0 m x 0.426 m AUV of the paper's section 2 (Fig. 2, 3), carrying the paper's VBS
# module (same tank, pumps, valves, sensors: "directly installed to medium size UVs").
# Keys not given here come from the profile named in `extends` (deep merge).
name: auv_3m
extends: standalone_vbs
description: >-
  3.0 m long, 0.426 m diameter AUV of section 2 (C_D 0.8, A_p 1.28 m^2) with the standalone
  VBS module installed; heave is transverse motion of the horizontal hull.

hull:
  displaced_volume_m3: 0.28506      # derived: prolate ellipsoid pi/6 L D^2 (L 3.0 m, D 0.426 m)
  dry_mass_kg: 289.69               # derived: 1025 * 0.28506 - 2.5 kg (neutral water mid-range)
  projected_area_m2: 1.28           # paper section 2: A_p = 1.28 m^2 (= L x D)
  drag_coefficient: 0.8             # paper section 2
  added_mass_kg: null               # Lamb's k2 for the prolate ellipsoid (transverse heave)
  ellipsoid_length_m: 3.0           # paper section 2
  ellipsoid_diameter_m: 0.426       # paper section 2
  axis_orientation: horizontal      # AUV cruises level: heave is transverse to its axis

design:
  range_energies_kj: [15.0, 20.0, 25.0]          # paper Fig. 2a, 3
  paper_range_at_025_mps_m: [560.0, 740.0, 930.0] # paper section 2 text, U = 0.25 m/s
  range_hotel_energy_kj: 70.0                    # paper section 2 text (Fig. 2b)
  range_hotel_load_w: 13.76                      # derived: max range 800 m with 70 kJ (text); not printed
  range_fig2b_energies_kj: [40.0, 55.0, 70.0]    # assumed: Fig. 2b's other curves are not given
  range_fig3_hotel_loads_w: [5.0, 10.0, 13.76, 20.0]  # assumed: Fig. 3's loads are not given
