"""Gains for --output attitude (config/controllers/*.yaml `attitude_output`) and PTTSMM's boundary layer."""
import math

import pytest

from quadfo_mav.config import ConfigError, load_vehicle
from quadfo_mav.controllers import build_controller, load_gains
from quadfo_mav.controllers.pttsmm import PTTSMMChannel


@pytest.mark.parametrize("name", ["ptfsmc", "pttsmm"])
def test_attitude_output_replaces_only_the_position_values_it_names(name):
    torque, att = load_gains(name), load_gains(name, output="attitude")
    assert att["attitude"] == torque["attitude"]          # the controller's attitude law is not flown anyway
    changed = {k for k in att["position"] if att["position"][k] != torque["position"][k]}
    want = {"ptfsmc": {"gamma", "Tc", "Td"}, "pttsmm": {"Tc", "Td", "eps", "sign_boundary"}}[name]
    assert changed == want
    assert {k: v for k, v in att.items() if k != "position"} == {k: v for k, v in torque.items() if k != "position"}
    build_controller(name, load_vehicle(), 0.004, gains=att)  # valid gains


def test_attitude_output_values_and_switch():
    p = load_gains("ptfsmc", output="attitude")["position"]
    assert (p["gamma"], p["Tc"], p["Td"]) == (2.0, 4.0, 8.0)
    off = load_gains("ptfsmc", {"attitude_output": {"use": False}}, output="attitude")
    assert off["position"] == load_gains("ptfsmc")["position"]
    mine = load_gains("ptfsmc", {"attitude_output": {"position": {"gamma": 3.0}}}, output="attitude")
    assert mine["position"]["gamma"] == 3.0 and mine["position"]["Tc"] == 4.0
    assert load_gains("pid", output="attitude") == load_gains("pid")
    with pytest.raises(ConfigError, match="attitude_output.position.gamma"):
        load_gains("ptfsmc", {"attitude_output": {"position": {"gamma": -1}}}, output="attitude")
    with pytest.raises(ConfigError, match="unknown key 'attitude_output.position.k"):
        load_gains("ptfsmc", {"attitude_output": {"position": {"k": 1}}})
    with pytest.raises(ConfigError, match="output"):
        load_gains("ptfsmc", output="rates")


def test_pttsmm_on_a_real_autopilot_adds_the_unmodelled_bound_and_widens_the_boundary_layer():
    """attitude_output.autopilot goes over the position loop only with autopilot=True (--connect, not the bundled
    SITL, whose only disturbance is the scenario's profile); its own use: false turns it off."""
    bundled, real = load_gains("pttsmm", output="attitude"), load_gains("pttsmm", output="attitude", autopilot=True)
    assert bundled["position"]["k_unmodelled_m_s2"] == (0.0, 0.0, 0.0)
    changed = {k for k in real["position"] if real["position"][k] != bundled["position"][k]}
    assert changed == {"k_unmodelled_m_s2", "sign_boundary"}
    assert real["position"]["sign_boundary"] > bundled["position"]["sign_boundary"]
    assert {k: v for k, v in real.items() if k != "position"} == {k: v for k, v in bundled.items() if k != "position"}
    assert load_gains("pttsmm", autopilot=True) == load_gains("pttsmm")  # torque output: no attitude_output at all
    off = load_gains("pttsmm", {"attitude_output": {"autopilot": {"use": False}}}, output="attitude", autopilot=True)
    assert off == bundled
    mine = load_gains("pttsmm", {"attitude_output": {"autopilot": {"position": {"k_unmodelled_m_s2": [1, 1, 2]}}}},
                      output="attitude", autopilot=True)
    assert mine["position"]["k_unmodelled_m_s2"] == (1.0, 1.0, 2.0)
    assert mine["position"]["sign_boundary"] == real["position"]["sign_boundary"]
    build_controller("pttsmm", load_vehicle(), 0.004, gains=real)  # valid gains


def test_pttsmm_boundary_layer_saturates_the_relay():
    loop = dict(load_gains("pttsmm")["position"], eps=0.05)
    k = 0.4
    relay = PTTSMMChannel(dict(loop, sign_boundary=0.0), k)
    layer = PTTSMMChannel(dict(loop, sign_boundary=0.1), k)
    # far from the manifold (|s| >= boundary) both are the same law
    assert layer.update(0.0, 0.3, 0.0) == relay.update(0.0, 0.3, 0.0)
    # inside: k s / boundary instead of k sign s; continuous through s = 0
    u_relay, s = relay.update(0.0, 0.02, 0.0)
    u_layer, s2 = layer.update(0.0, 0.02, 0.0)
    assert s == s2 == pytest.approx(0.02)
    assert u_relay - u_layer == pytest.approx(-k * (1 - 0.02 / 0.1))
    assert abs(layer.update(0.0, 1e-9, 0.0)[0]) < 1e-3 and layer.update(0.0, 0.0, 0.0)[0] == 0.0
    assert math.isfinite(layer.update(0.0, -0.05, 0.0)[0])


@pytest.mark.parametrize("key", ["position.k_unmodelled_m_s2", "attitude_output.position.k_unmodelled_m_s2",
                                 "attitude_output.autopilot.position.k_unmodelled_m_s2"])
@pytest.mark.parametrize("value, allowed", [([-0.1, 0.0, 0.0], "each a number in [0, 100] m/s²"),
                                            ([0.5, 0.5], "a list of 3 numbers"), ([0.5, "x", 0.5], "a list of 3"),
                                            (0.5, "a list of 3 numbers")])
def test_pttsmm_k_unmodelled_is_validated_naming_file_key_value_and_range(key, value, allowed):
    override = value
    for part in reversed(key.split(".")):
        override = {part: override}
    with pytest.raises(ConfigError) as e:
        load_gains("pttsmm", override, output="attitude", autopilot=True)
    msg = str(e.value)
    assert "pttsmm.yaml" in msg and f"key '{key}' = {value!r}" in msg and allowed in msg, msg


def test_pttsmm_k_unmodelled_is_a_position_loop_key_only():
    with pytest.raises(ConfigError, match="unknown key 'attitude.k_unmodelled_m_s2'"):
        load_gains("pttsmm", {"attitude": {"k_unmodelled_m_s2": [0.0, 0.0, 0.0]}})
    with pytest.raises(ConfigError, match="unknown key 'attitude_output.position.k_unmodelled_m_s2'"):
        load_gains("ptfsmc", {"attitude_output": {"position": {"k_unmodelled_m_s2": [0.0, 0.0, 0.0]}}})
    with pytest.raises(ConfigError, match="unknown key 'attitude_output.autopilot'"):
        load_gains("ptfsmc", {"attitude_output": {"autopilot": {"use": True}}})


def test_the_flight_plan_adds_the_unmodelled_bound_only_on_a_real_autopilot():
    from quadfo_mav.offboard.flight import plan_from_options

    def k(**kw):
        return plan_from_options(controller="pttsmm", output="attitude", **kw).build_controller().switching_gain

    profile = k(connect=None)  # the bundled SITL: the scenario's profile alone, as before
    assert profile == k(connect="udpin:127.0.0.1:14540", lockstep=True)
    real = k(connect="udpin:127.0.0.1:14540")
    extra = load_gains("pttsmm", output="attitude", autopilot=True)["position"]["k_unmodelled_m_s2"]
    assert real[:3] == pytest.approx([a + b for a, b in zip(profile[:3], extra)]) and real[3:] == profile[3:]
