import pytest

from quadfo_mav.config import ConfigError, load_vehicle, load_overrides


def write(tmp_path, text, name="v.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_bundled_vehicle_loads():
    assert load_vehicle().mass_kg == 2.0


@pytest.mark.parametrize("override, words", [
    ({"mass_kg": -1}, ["mass_kg", "-1", "(0, 1000]"]),
    ({"inertia_kg_m2": [0.1, 0.2]}, ["inertia_kg_m2", "list of 3"]),
    ({"arm_lenght_m": 0.2}, ["unknown key 'arm_lenght_m'"]),
    ({"thrust_coeff_n_s2": "big"}, ["thrust_coeff_n_s2", "'big'"]),
    ({"rotor_speed_min_rad_s": 500.0}, ["rotor_speed_min_rad_s", "hover speed"]),
])
def test_bad_vehicle_values_name_key_value_and_range(override, words):
    with pytest.raises(ConfigError) as e:
        load_vehicle(overrides=override)
    for w in words:
        assert w in str(e.value)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="no such configuration file"):
        load_vehicle(tmp_path / "nope.yaml")
    with pytest.raises(ConfigError, match="not valid YAML at line 2"):
        load_vehicle(write(tmp_path, "mass_kg: [1,\n"))
    with pytest.raises(ConfigError, match="unknown section 'vehicel'"):
        load_overrides(write(tmp_path, "vehicel: {mass_kg: 1}\n"))


def test_unknown_key_with_control_characters_is_named_on_one_line():
    from quadfo_mav.config import Num, validate

    with pytest.raises(ConfigError) as e:
        validate({"b": 1.0, "a\n\t": 2.0}, {"b": Num()}, "f.yaml", "position.")
    assert str(e.value) == "f.yaml: unknown key 'position.a\\n\\t'; allowed keys: position.b"
