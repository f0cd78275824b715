# The paper's standalone VBS (Table 2; section 3-5). The default profile.
# Every number: unit in the key name, source in the comment. "paper" = the studied paper;
# "derived" = computed from paper numbers (formula given); "assumed" = not in the paper,
# a typical value for the named part (see src/vbs_sim/README.md, "Decisions").
name: standalone_vbs
description: >-
  Standalone VBS of the paper (Table 2): hemispherical GFRP ballast tank of 7.24 kg water
  capacity, 12 V diaphragm pumps, solenoid valves, 0.4 MPa/V pressure transducer, Arduino Uno.

hull:
  displaced_volume_m3: 0.026        # paper Table 2 V_di; rho*V_di = 26.65 kg = Table 2 m
  dry_mass_kg: 24.15                # derived: 26.65 kg - 2.5 kg, so neutral water = middle of the 5 kg usable range
  projected_area_m2: 0.098          # paper Table 2 A_p
  drag_coefficient: 0.8             # paper Table 2 C_D
  added_mass_kg: 11.2               # paper Table 2 m_a (null: prolate-ellipsoid value, 11.53 kg)
  ellipsoid_length_m: 0.3980        # derived: 6 V_di / (pi D^2), equivalent prolate ellipsoid
  ellipsoid_diameter_m: 0.3532      # derived: sqrt(4 A_p / pi), so pi D^2/4 = A_p
  axis_orientation: vertical        # assumed: short body moving along its axis (heave = axial)
  awash_tolerance_m: 0.01           # assumed: on_surface when the top is within 1 cm of the surface
  surface_damping_ratio: 0.1        # assumed: heave wave-radiation damping while piercing the surface

tank:
  inner_volume_m3: 0.0070634        # derived: 7.24 kg / 1025 kg/m^3 (Fig. 5b; text rounds to 0.0071)
  volumetric_efficiency: 0.6906     # derived: 5 kg / 7.24 kg, eq. 3 with dB = 5 kg
  initial_water_mass_kg: null       # null: the neutral water mass (dB = 0)
  air_reference_pressure_pa: 101325 # paper eq. 4: P_a, tank sealed at the surface
  air_reference_water_volume_m3: 0.0  # paper eq. 4: sealed empty (V_ff = 0 at P_a)
  polytropic_index: 1.0             # paper eq. 4: isothermal Boyle
  relief_cracking_pressure_pa: 3.0e5  # assumed: above the 2.77 bar gauge of Fig. 5b's 5.3 kg point
  min_air_volume_fraction: 1.0e-4   # numerical floor of the air volume
  shell_mean_radius_m: 0.156        # paper section 3: R_m
  shell_thickness_m: 0.006          # paper section 3: t
  shell_material: GFRP              # paper section 3: chosen material

pump:
  rated_flow_lpm: 4.5               # paper section 4.2: 4.5 L/min at 12 V
  nominal_voltage_v: 12.0           # paper section 4.2
  min_voltage_v: 9.0                # paper section 4.2: 9-14 V sets the flow
  max_voltage_v: 14.0               # paper section 4.2
  shutoff_pressure_pa: 6.8e5        # paper section 4.2: operable up to 6.8 bar (pressure switch)
  flow_fraction_at_shutoff: 0.0     # assumed, conservative: linear to zero at the switch (0.5 is typical of demand pumps; report: sensitivity)
  no_load_current_a: 0.8            # assumed: typical 12 V 4.5 L/min diaphragm pump, open flow
  hydraulic_efficiency: 0.35        # assumed: diaphragm pump, ~3.2 A at 5 bar

valves:
  orifice_diameter_m: 0.0025        # assumed: 1/4" 12 V solenoid valve (A3-7IRU-ZZN0 class)
  discharge_coefficient: 0.61       # assumed: sharp-edged orifice
  laminar_transition_pa: 1000.0     # assumed: smooths the sqrt(dp) law near dp = 0
  coil_power_w: 4.8                 # assumed: 12 V x 0.4 A coil, per open valve

sea:
  density_model: constant           # paper section 5: density constant below 100 m
  density_kgpm3: 1025.0             # paper Table 2 rho_f
  gravity_mps2: 9.81                # paper Table 2 g
  atmospheric_pressure_pa: 101325.0 # standard atmosphere
  floor_depth_m: null               # no sea floor
  practical_salinity_psu: 35.0      # gsw model only: open ocean
  temperature_c: 15.0               # gsw model only
  latitude_deg: 0.0                 # gsw model only
  longitude_deg: 0.0                # gsw model only

sensor:
  transducer:
    slope_mpa_per_v: 0.4            # paper eq. 10
    offset_v: 0.5                   # assumed: 0.5-4.5 V ratiometric transducer (0-1.6 MPa)
    noise_std_v: 0.002              # assumed: ~0.4 LSB of the 10-bit ADC
    supply_v: 5.0                   # paper eq. 9: 0-5 V
  adc:
    bits: 10                        # paper eq. 8: analogRead 0-1023
    vref_v: 5.0                     # paper eq. 9
    eq9_counts_max: 1023            # paper eq. 9 denominator (ATmega328P datasheet: 1024)
    oversample: 1                   # one analogRead per reading
  flow:
    pulses_per_litre: 450.0         # assumed: YF-S201 hall sensor (datasheet F = 7.5 Q[L/min] Hz)
    min_flow_lpm: 0.0               # ideal; the YF-S201 datasheet range starts at 1 L/min

limits:
  rated_depth_m: 60.0               # paper abstract / section 6
  pump_max_pressure_pa: 6.8e5       # paper section 4.2
  max_fill_fraction: 0.6906         # = tank.volumetric_efficiency: 5 kg usable
  min_fill_fraction: 0.0            # derived: 0..5 kg gives dB = -2.5..+2.5 kg
  sensor_max_depth_m: 150.0         # paper section 4.1: transducer up to 15 bar
  # the Uno firmware's own depth guard (vbs_sim.uno_guard; built into firmware/guard_gen.h).
  # Close to the rated depth on purpose: from 65 m even +0.25 kg cannot be stopped.
  guard_fill_floor_depth_m: 60.5    # assumed: fills refused by the firmware from here down
  guard_warning_depth_m: 61.0       # assumed: guard WARNING
  guard_critical_depth_m: 62.0      # assumed: guard CRITICAL: the firmware drains on its own
  guard_surface_depth_m: 0.3        # assumed: a link-loss drain has surfaced above this
  guard_persist_s: 2.0              # assumed: persistence of each level (ArduSub's ~2 s)
  guard_dry_run_s: 3.0              # assumed: drain pump this long with no flow pulse: stop
  guard_release_depth_m: 65.0       # assumed: the firmware drops the weight past this (from 65 m the pump cannot stop +0.25 kg)
  guard_release_drain_s: 20.0       # assumed: ... or when its guard drain ran 20 s and the reading is not shallower

# The drop weight (vbs_sim.drop_weight): part of hull.dry_mass_kg and displaced_volume_m3
# while attached. Sized so the released vehicle rises with the tank flooded (7.24 kg, a fill
# valve stuck open) down to limits.sensor_max_depth_m: net 6.4 - 1025 x 5.644e-4 = 5.82 kg
# against the flooded excess 7.24 - 2.50 = 4.74 kg: 1.08 kg margin (flooded_margin_kg).
drop_weight:
  mass_kg: 6.4                      # assumed: lead (11340 kg/m^3) on an electromagnet/burn-wire latch
  volume_m3: 5.644e-4               # derived: 6.4 kg / 11340 kg/m^3

design:
  buoyancy_changes_kg: [1.0, 1.5, 2.0]          # paper Fig. 8, 9
  paper_terminal_velocities_mps: [0.49, 0.60, 0.71]  # paper section 5
  paper_arrival_depth_m: 60.0                   # paper section 5
  paper_arrival_times_s: {"1.0": 122.0, "2.0": 85.0}  # paper section 5
  propeller_no_load_energy_j: 40.0              # paper eq. 20 E_0
  propeller_efficiency: 0.8                     # paper eq. 20 eta_prop
  paper_tank_fill_kg: 5.3                       # paper Fig. 5b text
  paper_tank_capacity_kg: 7.24                  # paper Fig. 5b text
  paper_tank_pressure_pa: 3.77e5                # paper Fig. 5b text
  paper_cg_below_centre_m: 0.05                 # paper section 4.3
  materials:                                    # paper Table 1 (MatWeb)
    - {name: "ASTM A36 steel", density_kgpm3: 7850, elastic_modulus_pa: 200.0e9, poisson_ratio: 0.26, compressive_yield_pa: 152.0e6, paper_critical_pressure_pa: 353.8e6}
    - {name: "Ti-6Al-4V", density_kgpm3: 4430, elastic_modulus_pa: 113.8e9, poisson_ratio: 0.34, compressive_yield_pa: 970.0e6, paper_critical_pressure_pa: 206.7e6}
    - {name: "Al 7178-T6", density_kgpm3: 2830, elastic_modulus_pa: 71.7e9, poisson_ratio: 0.33, compressive_yield_pa: 530.0e6, paper_critical_pressure_pa: 129.7e6}
    - {name: "GFRP", density_kgpm3: 1830, elastic_modulus_pa: 73.1e9, poisson_ratio: 0.22, compressive_yield_pa: 1200.0e6, paper_critical_pressure_pa: 128.0e6}
  stability_components:                         # assumed (the paper lists none); z down from the centre
    - {name: "GFRP tank shell + PVC disk", mass_kg: 2.80, z_m: 0.12}
    - {name: "ballast water (neutral)", mass_kg: 2.50, z_m: 0.16}
    - {name: "Li-ion battery", mass_kg: 3.00, z_m: 0.00}
    - {name: "pumps, valves, flow sensor", mass_kg: 2.00, z_m: 0.02}
    - {name: "Uno and drivers", mass_kg: 0.50, z_m: -0.05}
    - {name: "upper enclosure", mass_kg: 4.00, z_m: -0.12}
    - {name: "middle housing", mass_kg: 5.00, z_m: 0.00}
    - {name: "bottom iron ring", mass_kg: 5.60, z_m: 0.21}
    - {name: "top iron ring", mass_kg: 0.75, z_m: -0.20}
    - {name: "vertical rods", mass_kg: 0.50, z_m: 0.00}
  level_sensor:                                 # assumed geometry for eq. 6-7
    tank_inner_radius_m: 0.153                  # R_m - t/2
    datum_radius_m: 0.153                       # R_2 = R_t: h_0 = 0, levels from the bowl bottom
    sensor_height_m: 0.0                        # h_1
    rod_radius_m: 0.004                         # R_is
    float_volume_m3: 0.0                        # V_0

driver: {}        # free-form: DriverLimits overrides (vbs_drivers.limits), validated there
controller: {}    # free-form: controller parameter overrides (vbs_control.controllers.make_controller)
