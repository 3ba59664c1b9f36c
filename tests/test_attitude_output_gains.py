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
