"""The Plant (heave + tank + pumps/valves) against the component models and physical bounds."""
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from vbs_sim.disturbance import Disturbance
from vbs_sim.heave import HeaveParams, exact_time_to_depth_s, terminal_velocity_mps
from vbs_sim.plant import ActuatorCommand, Plant, PlantState
from vbs_sim.profile import load_profile
from vbs_sim.pump import Pump
from vbs_sim.tank import boyle_pressure_pa

FILL = ActuatorCommand(12.0, +1, True, False)
DRAIN = ActuatorCommand(12.0, -1, False, True)
IDLE = ActuatorCommand()
RHO, G = 1025.0, 9.81


@pytest.fixture(scope="module")
def profile():
    return load_profile("standalone_vbs")


def run(plant, cmd, seconds, dt=0.01):
    for _ in range(int(round(seconds / dt))):
        s = plant.step(dt, cmd)
    return s


def test_plant_state_has_the_contract_fields(profile):
    s = Plant(profile).state
    assert isinstance(s, PlantState)
    for name in ("t_s depth_m heave_velocity_mps heave_acceleration_mps2 water_mass_kg "
                 "water_volume_m3 fill_fraction tank_air_pressure_pa sea_pressure_pa "
                 "net_buoyancy_kg total_mass_kg water_density_kgpm3 water_flow_kgps "
                 "pump_power_w pump_energy_j valve_energy_j relief_valve_open on_surface "
                 "on_floor flow_pulses").split():
        assert hasattr(s, name), name


def test_neutral_plant_at_the_surface_stays_there(profile):
    plant = Plant(profile, initial_depth_m=0.0)
    assert plant.state.net_buoyancy_kg == pytest.approx(0.0, abs=1e-9)
    s = run(plant, IDLE, 10.0)
    assert abs(s.depth_m) < 1e-6 and s.on_surface and s.pump_energy_j == 0.0


def test_light_plant_floats_with_its_waterline(profile):
    plant = Plant(profile, initial_depth_m=2.0, initial_water_mass_kg=0.5)   # 2 kg light
    s = run(plant, IDLE, 60.0, dt=0.02)
    assert s.on_surface and -profile.vertical_extent_m < s.depth_m < 0.0
    assert s.net_buoyancy_kg == pytest.approx(0.0, abs=0.01)


def test_heavy_plant_reaches_60m_near_the_exact_time(profile):
    # dB = +1 kg from rest at 0 m: the plant's inertia is the real total mass 27.65 kg
    # (the paper's formula uses 26.65 kg): arrival within 0.1 s of the exact solution.
    plant = Plant(profile, initial_water_mass_kg=profile.neutral_water_mass_kg + 1.0)
    hp = HeaveParams.from_profile(profile, mass_kg=profile.neutral_mass_kg + 1.0)
    t_exact = exact_time_to_depth_s(60.0, 1.0, hp)
    while plant.state.depth_m < 60.0:
        plant.step(0.05)
    assert plant.state.t_s == pytest.approx(t_exact, abs=0.1)
    assert plant.state.heave_velocity_mps == pytest.approx(terminal_velocity_mps(1.0, hp),
                                                           rel=1e-4)


def test_fill_at_the_surface_follows_the_pump_curve_and_boyle(profile):
    plant = Plant(profile, initial_water_mass_kg=0.0)
    pump = Pump(profile)
    s = plant.step(0.01, FILL)
    q0 = pump.flow_m3ps(12.0, s.tank_air_pressure_pa - s.sea_pressure_pa)
    assert s.water_flow_kgps == pytest.approx(RHO * q0, rel=0.01)
    s = run(plant, FILL, 30.0)
    assert s.tank_air_pressure_pa == pytest.approx(
        boyle_pressure_pa(s.water_volume_m3, profile.tank.inner_volume_m3, 101325.0), rel=1e-9)
    # pump energy: no-load plus hydraulic work / efficiency, valve energy: one coil for 30 s
    assert s.valve_energy_j == pytest.approx(profile.valves.coil_power_w * 30.01, rel=1e-6)
    assert s.pump_energy_j > 12.0 * profile.pump.no_load_current_a * 30.0


def test_drain_at_60m_is_slowed_by_the_sea_pressure(profile):
    deep = Plant(profile, initial_depth_m=60.0)
    shallow = Plant(profile, initial_depth_m=0.0)
    q_deep = -deep.step(0.01, DRAIN).water_flow_kgps
    q_shallow = -shallow.step(0.01, DRAIN).water_flow_kgps
    p = Pump(profile)
    dp = deep.state.sea_pressure_pa - deep.state.tank_air_pressure_pa
    assert dp == pytest.approx(RHO * G * 60.0 + 101325.0 - deep.state.tank_air_pressure_pa)
    assert q_deep == pytest.approx(RHO * p.flow_m3ps(12.0, dp), rel=0.01)
    assert q_deep < 0.7 * q_shallow


def test_open_fill_valve_at_depth_floods_until_pressures_equalise(profile):
    plant = Plant(profile, initial_depth_m=30.0, initial_water_mass_kg=2.5)
    cmd = ActuatorCommand(0.0, 0, True, False)
    s = run(plant, cmd, 2.0)
    assert s.water_flow_kgps > 0.0 and s.pump_energy_j == 0.0
    plant2 = Plant(profile, initial_depth_m=30.0)
    assert run(plant2, IDLE, 2.0).water_mass_kg == pytest.approx(2.5, abs=1e-12)


def test_open_drain_valve_vents_a_pressurised_tank_at_the_surface(profile):
    plant = Plant(profile, initial_water_mass_kg=4.0)     # 2.3 bar abs in the tank
    assert plant.state.tank_air_pressure_pa > plant.state.sea_pressure_pa
    s = run(plant, ActuatorCommand(0.0, 0, False, True), 1.0)
    assert s.water_mass_kg < 4.0 and s.water_flow_kgps < 0.0


def test_pump_against_a_closed_valve_moves_no_water(profile):
    plant = Plant(profile)
    s = run(plant, ActuatorCommand(12.0, +1, False, False), 1.0)
    assert s.water_mass_kg == pytest.approx(2.5, abs=1e-12) and s.pump_energy_j > 0.0


def test_relief_valve_caps_tank_pressure_and_venting_leaves_suction(profile):
    # a floor at 1 m keeps the filled (heavy) hull shallow, where the relief must open
    p = load_profile("standalone_vbs", overrides={"sea.floor_depth_m": 1.0})
    plant = Plant(p, initial_water_mass_kg=0.0)
    crack = profile.tank.relief_cracking_pressure_pa
    vented = False
    while plant.state.water_mass_kg < 6.0:
        s = plant.step(0.01, FILL)
        vented |= s.relief_valve_open
        assert s.tank_air_pressure_pa <= s.sea_pressure_pa + crack + 1.0
    assert vented and plant.air_content < plant.tank.sealed_air_content
    while plant.state.water_mass_kg > 0.5:
        s = plant.step(0.01, DRAIN)
    # same water level as a sealed tank, but less air: pressure below Boyle's sealed value
    sealed = boyle_pressure_pa(s.water_volume_m3, profile.tank.inner_volume_m3, 101325.0)
    assert s.tank_air_pressure_pa < 0.9 * sealed


def test_flow_pulses_count_litres_at_450_per_litre(profile):
    plant = Plant(profile, initial_water_mass_kg=0.0)
    s = run(plant, FILL, 20.0)
    litres = s.water_volume_m3 * 1000.0
    assert s.flow_pulses == pytest.approx(450.0 * litres, abs=1.0)
    s = run(plant, DRAIN, 5.0)
    litres += (s.water_volume_m3 * -1000.0) + litres   # drained volume adds, not subtracts
    assert s.flow_pulses == pytest.approx(450.0 * litres, abs=2.0)


def test_sea_floor_stops_the_hull(profile):
    p = load_profile("standalone_vbs", overrides={"sea.floor_depth_m": 10.0})
    plant = Plant(p, initial_water_mass_kg=4.5)
    s = run(plant, IDLE, 40.0, dt=0.05)
    assert s.on_floor and s.heave_velocity_mps == 0.0
    assert s.depth_m == pytest.approx(10.0 - p.vertical_extent_m)


def test_gsw_density_makes_deep_water_denser(profile):
    p = load_profile("standalone_vbs", overrides={"sea.density_model": "gsw"})
    plant = Plant(p, initial_depth_m=60.0)
    s = plant.state
    assert s.water_density_kgpm3 > p.surface_density_kgpm3
    assert 1020.0 < s.water_density_kgpm3 < 1030.0
    # hydrostatic pressure consistent with integrating rho g within 0.1 %
    assert s.sea_pressure_pa - 101325.0 == pytest.approx(p.surface_density_kgpm3 * G * 60.0,
                                                         rel=2e-3)


class _Push(Disturbance):
    """A constant downward force and a denser sea from t = 5 s."""

    def __init__(self, force_n: float, extra_density_kgpm3: float):
        self.f, self.d_rho = force_n, extra_density_kgpm3

    def density_kgpm3(self, t_s, depth_m, nominal_kgpm3):
        return nominal_kgpm3 + (self.d_rho if t_s >= 5.0 else 0.0)

    def force_n(self, t_s, depth_m, velocity_mps):
        return self.f


def test_the_calm_disturbance_leaves_the_plant_unchanged(profile):
    """The base Disturbance is the calm sea: the same trajectory as no disturbance."""
    plain = Plant(profile, initial_depth_m=10.0, initial_water_mass_kg=3.5)
    calm = Plant(profile, initial_depth_m=10.0, initial_water_mass_kg=3.5,
                 disturbance=Disturbance())
    assert run(plain, FILL, 20.0) == run(calm, FILL, 20.0)


def test_a_disturbance_force_and_density_act_on_the_heave(profile):
    """Neutral at 10 m: a 2 N push gives a = F / (m + m_a) (eq. 15-17); a +10 kg/m^3 denser sea
    makes it lighter by 10 V_di and enters the state's density."""
    plant = Plant(profile, initial_depth_m=10.0, disturbance=_Push(2.0, 10.0))
    inertia = profile.neutral_mass_kg + profile.added_mass_kg
    assert plant.state.heave_acceleration_mps2 == pytest.approx(2.0 / inertia, rel=1e-9)
    s = run(plant, IDLE, 6.0)
    assert s.water_density_kgpm3 == pytest.approx(RHO + 10.0)
    assert s.net_buoyancy_kg == pytest.approx(-10.0 * profile.hull.displaced_volume_m3,
                                              abs=1e-9)


def test_sensor_voltage_follows_eq10_inverse(profile):
    plant = Plant(load_profile("standalone_vbs",
                               overrides={"sensor.transducer.noise_std_v": 0.0}),
                  initial_depth_m=20.0, seed=3)
    expected = 0.5 + RHO * G * 20.0 / 0.4e6
    assert plant.sensor_voltage_v() == pytest.approx(expected, abs=1e-9)


def test_invalid_commands_and_steps_are_refused(profile):
    with pytest.raises(ValueError, match="pump_direction"):
        ActuatorCommand(12.0, 2, True, False)
    with pytest.raises(ValueError, match="dt_s"):
        Plant(profile).step(0.0, IDLE)
    with pytest.raises(ValueError, match="initial_water_mass_kg"):
        Plant(profile, initial_water_mass_kg=8.0)


commands = st.builds(ActuatorCommand,
                     pump_voltage_v=st.floats(0.0, 16.0),
                     pump_direction=st.sampled_from([-1, 0, 1]),
                     fill_valve_open=st.booleans(), drain_valve_open=st.booleans())


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seq=st.lists(st.tuples(commands, st.integers(1, 200)), min_size=1, max_size=6),
       z0=st.floats(0.0, 80.0), w0=st.floats(0.0, 5.0))
def test_random_command_sequences_keep_the_state_physical(profile, seq, z0, w0):
    plant = Plant(profile, initial_depth_m=z0, initial_water_mass_kg=w0)
    h = profile.vertical_extent_m
    pulses, e_pump, e_valve = 0, 0.0, 0.0
    for cmd, n in seq:
        for _ in range(n):
            s = plant.step(0.05, cmd)
            assert s.depth_m >= -h                          # never leaves the water
            assert 0.0 <= s.water_volume_m3 < profile.tank.inner_volume_m3
            assert 0.0 <= s.fill_fraction < 1.0
            assert s.tank_air_pressure_pa > 0.0 and math.isfinite(s.tank_air_pressure_pa)
            assert s.tank_air_pressure_pa <= (s.sea_pressure_pa
                                              + profile.tank.relief_cracking_pressure_pa + 1.0)
            assert abs(s.heave_velocity_mps) < 2.0
            assert s.flow_pulses >= pulses and s.pump_energy_j >= e_pump
            assert s.valve_energy_j >= e_valve
            pulses, e_pump, e_valve = s.flow_pulses, s.pump_energy_j, s.valve_energy_j


@settings(max_examples=20, deadline=None)
@given(dt=st.floats(0.01, 1.0), n=st.integers(1, 30), z0=st.floats(0.0, 5.0))
def test_a_light_body_released_near_the_surface_never_flies_out(profile, dt, n, z0):
    plant = Plant(profile, initial_depth_m=z0, initial_water_mass_kg=0.0)   # 2.5 kg light
    for _ in range(n):
        s = plant.step(dt)
        assert s.depth_m > -profile.vertical_extent_m * 0.5
