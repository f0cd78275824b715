"""Profile loading and validation: clear errors that name the key, its unit and range."""
import pytest
from vbs_sim.profile import load_profile, parameter_table
from vbs_sim.profile_schema import ProfileError


def test_default_profile_is_the_standalone_vbs_of_table2():
    p = load_profile()
    assert p.name == "standalone_vbs"
    assert p.hull.displaced_volume_m3 == 0.026 and p.added_mass_kg == 11.2
    assert p.hull.projected_area_m2 == 0.098 and p.hull.drag_coefficient == 0.8
    assert p.sea.density_kgpm3 == 1025.0 and p.sea.gravity_mps2 == 9.81


def test_auv_profile_extends_the_standalone_vbs():
    p = load_profile("auv_3m")
    assert p.hull.projected_area_m2 == 1.28 and p.hull.ellipsoid_length_m == 3.0
    assert p.tank.inner_volume_m3 == load_profile().tank.inner_volume_m3   # same VBS module
    assert p.hull.added_mass_kg is None and 250.0 < p.added_mass_kg < 300.0


def test_free_form_driver_and_controller_sections_pass_through_as_dicts(tmp_path):
    src = load_profile().source_path
    text = open(src).read().replace("driver: {}", "driver: {max_rate_kg_s: 0.07, x: [1, 2]}")
    f = tmp_path / "custom.yaml"
    f.write_text(text)
    p = load_profile(f)
    assert p["driver"] == {"max_rate_kg_s": 0.07, "x": [1, 2]}
    assert p["controller"] == {}
    assert p["pump"]["rated_flow_lpm"] == 4.5


def test_out_of_range_value_names_key_unit_and_range():
    with pytest.raises(ProfileError, match=r"hull\.drag_coefficient = -0\.1 \[-\] is out of "
                                           r"range; allowed \(0\.0, 5\.0\]"):
        load_profile(overrides={"hull.drag_coefficient": -0.1})


def test_unknown_key_is_reported_with_the_allowed_keys():
    with pytest.raises(ProfileError, match=r"pump: unknown key\(s\) \['rated_flow_lmp'\]"):
        load_profile(overrides={"pump.rated_flow_lmp": 4.5})


def test_wrong_type_is_reported():
    with pytest.raises(ProfileError, match=r"sea\.density_kgpm3 = 'salty': expected a number "
                                           r"\[kg/m\^3\]"):
        load_profile(overrides={"sea.density_kgpm3": "salty"})


def test_bad_choice_is_reported():
    with pytest.raises(ProfileError, match=r"sea\.density_model = 'fancy': allowed one of "
                                           r"constant, gsw"):
        load_profile(overrides={"sea.density_model": "fancy"})


def test_missing_key_is_reported(tmp_path):
    text = open(load_profile().source_path).read().replace(
        "  rated_flow_lpm: 4.5", "  # removed")
    f = tmp_path / "broken.yaml"
    f.write_text(text)
    with pytest.raises(ProfileError, match=r"pump\.rated_flow_lpm is missing \[L/min\]"):
        load_profile(f)


def test_inconsistent_pump_voltages_are_reported():
    with pytest.raises(ProfileError, match="min_voltage_v <= nominal_voltage_v"):
        load_profile(overrides={"pump.min_voltage_v": 13.0})


def test_dry_mass_heavier_than_the_full_tank_allows_is_reported():
    with pytest.raises(ProfileError, match=r"hull\.dry_mass_kg = 27\.0 kg makes the neutral "
                                           r"water mass -0\.350 kg"):
        load_profile(overrides={"hull.dry_mass_kg": 27.0})


def test_unknown_profile_name_lists_the_known_ones():
    with pytest.raises(ProfileError, match=r"known profiles: \['auv_3m', 'standalone_vbs'"):
        load_profile("no_such_vehicle")


def test_profile_error_is_a_value_error():
    assert issubclass(ProfileError, ValueError)


def test_every_parameter_declares_a_unit():
    rows = parameter_table()
    assert len(rows) > 40
    assert all(r["unit"] for r in rows)
