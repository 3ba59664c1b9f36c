"""Property tests: every bundled config file, broken in generated ways, fails with a clear ConfigError.

For each YAML file under ``config/`` the test finds its loader by kind (``vehicle.yaml`` →
``load_vehicle``, ``scenarios/`` → ``load_scenario``, ``controllers/`` and ``offboard.yaml`` → their loaders
once they exist; a kind without a loader yet is skipped, visibly, with ``-rs``). Hypothesis then takes the
file's own data and breaks it at a generated place:

- an unknown key added to any mapping              → ConfigError naming the new key
- a value of the wrong type (any leaf, list or map) → ConfigError naming the key
- NaN / ±inf in any number                          → ConfigError naming the key
- a huge or negative number, a deleted key, a list one item longer or shorter, an arbitrary value
                                                    → loads, or a ConfigError naming the key
and in every case: never another exception, and the message is one line that names the file.

Semantic inconsistencies (times that do not increase, Td ≤ 0, q outside (0, 1), ...) have their own
targeted properties below, per kind.
"""
from __future__ import annotations

import copy
import importlib
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Callable

import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from quadfo_mav.config import CONFIG_DIR, ConfigError, load_vehicle, load_yaml

# examples per (property, file); QUADFO_PROPERTY_EXAMPLES=2000 for a long run
EXAMPLES = int(os.environ.get("QUADFO_PROPERTY_EXAMPLES", "25"))
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
_TMP = Path(tempfile.mkdtemp(prefix="quadfo-cfgprop-"))


def _by_overrides(module: str, fn: str):
    """Loaders that take a bundled name plus a ``--config`` section: the mutated file is passed as the
    overrides (deep-merged over the bundled file, so a deleted key is not deleted)."""

    def make(bundled: Path):
        f = getattr(importlib.import_module(module), fn)
        return lambda tmp: f(bundled.stem, overrides=load_yaml(tmp))

    return make


def _by_section(module: str, fn: str):
    """Loaders of a single bundled file that take only a ``--config`` section (the mutated file)."""

    def make(bundled: Path):
        f = getattr(importlib.import_module(module), fn)
        return lambda tmp: f(overrides=load_yaml(tmp))

    return make


def _by_path(module: str, fn: str):
    def make(bundled: Path):
        return getattr(importlib.import_module(module), fn)

    return make


# kind -> candidate loader factories (bundled path -> callable(tmp path)); the first importable is used
LOADERS: dict[str, list[tuple[str, str, Callable]]] = {
    "vehicle": [("quadfo_mav.config", "load_vehicle", _by_path)],
    "vehicles": [("quadfo_mav.config", "load_vehicle", _by_path)],
    "tuning": [("quadfo_mav.tuning.settings", "load_tuning", _by_path)],
    "presets": [("quadfo_mav.tuning.preset", "load_preset", _by_path)],
    "scenarios": [("quadfo_mav.scenario", "load_scenario", _by_path)],
    "controllers": [("quadfo_mav.controllers", "load_gains", _by_overrides)],
    "offboard": [("quadfo_mav.offboard.settings", "load_offboard", _by_path)],
    "land_detector": [("quadfo_mav.land_detector", "load_land_detector", _by_section)],
    "sensors": [("quadfo_mav.sensing", "load_sensors", _by_section)],
}


def kind_of(path: Path) -> str:
    rel = path.relative_to(CONFIG_DIR)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def loader_for(bundled: Path) -> Callable[[Path], Any] | None:
    for mod, fn, make in LOADERS.get(kind_of(bundled), []):
        try:
            m = importlib.import_module(mod)
        except ImportError:
            continue
        if getattr(m, fn, None) is not None:
            return make(mod, fn)(bundled)
    return None


BUNDLED = sorted(CONFIG_DIR.rglob("*.yaml"))
IDS = [str(p.relative_to(CONFIG_DIR)) for p in BUNDLED]


def _load_fn(path: Path):
    f = loader_for(path)
    if f is None:
        tried = [f"{m}.{fn}" for m, fn, _ in LOADERS.get(kind_of(path), [])]
        pytest.skip(f"no loader for config kind '{kind_of(path)}' yet (tried {tried or 'nothing: add it to LOADERS'})")
    return f


# ---------------------------------------------------------------------------------------------- tree walking
def paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path into the tree (mapping keys and list indices), the root excluded."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append(prefix + (k,))
            out += paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.append(prefix + (i,))
            out += paths(v, prefix + (i,))
    return out


def mapping_paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix] if isinstance(node, dict) else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += mapping_paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += mapping_paths(v, prefix + (i,))
    return out


def get(node, path):
    for p in path:
        node = node[p]
    return node


def put(node, path, value):
    get(node, path[:-1])[path[-1]] = value


def key_name(path: tuple) -> str:
    """The innermost mapping key on a path: what the error message must name."""
    for p in reversed(path):
        if isinstance(p, str):
            return p
    raise AssertionError(f"path {path} has no mapping key")


def numeric_paths(data) -> list[tuple]:
    return [p for p in paths(data) if isinstance(get(data, p), (int, float)) and not isinstance(get(data, p), bool)]


_n = [0]


def write(data: Any, name: str) -> Path:
    _n[0] += 1
    p = _TMP / f"{_n[0]}_{Path(name).name}"
    p.write_text(yaml.safe_dump(data, allow_unicode=True, sort_keys=False), encoding="utf-8")
    return p


def outcome(load, data, name, bundled: Path | None = None):
    """None if the file loads, else the ConfigError's message. Any other exception fails the test."""
    p = write(data, name)
    try:
        load(p)
    except ConfigError as e:
        msg = str(e)
        assert "\n" not in msg, f"ConfigError spans several lines: {msg!r}"
        assert p.name in msg or (bundled is not None and str(bundled) in msg), \
            f"ConfigError does not name the file {p}: {msg!r}"
        return msg
    except Exception as e:  # pragma: no cover - this is the failure being looked for
        raise AssertionError(f"{name}: {type(e).__name__} instead of ConfigError: {e!r}") from e
    finally:
        p.unlink(missing_ok=True)
    return None


def original(path: Path):
    return load_yaml(path)


# ---------------------------------------------------------------------------------------------- values
finite_numbers = st.one_of(st.integers(-10**6, 10**6), st.floats(-1e6, 1e6, allow_nan=False))
scalars = st.one_of(st.none(), st.booleans(), finite_numbers, st.text(max_size=12),
                    st.sampled_from([float("nan"), float("inf"), -float("inf"), 1e300, -1e300, 0, -1]))
any_value = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                          st.dictionaries(st.text(min_size=1, max_size=8), inner, max_size=3)),
                         max_leaves=8)
# keys nobody will ever define
unknown_keys = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_0123456789", min_size=1, max_size=10).map(lambda s: "zz_" + s)


def wrong_type_for(value):
    """Values whose YAML type differs from ``value``'s (None excluded: see test_null_values)."""
    if isinstance(value, bool):
        return st.one_of(st.integers(2, 9), st.text(alphabet="abcdefghijklmnopqrstuvwxyz", min_size=1, max_size=5)
                         .filter(lambda s: yaml.safe_load(s) == s),
                         st.just([1]), st.just({"a": 1}))
    if isinstance(value, (int, float)):
        return st.one_of(st.booleans(), st.sampled_from(["abc", "1.0e", "fast", ""]), st.just([value]),
                         st.just({"value": value}))
    if isinstance(value, str):
        return st.one_of(st.booleans(), finite_numbers, st.just([value]), st.just({"value": value}))
    if isinstance(value, list):
        return st.one_of(st.booleans(), finite_numbers, st.just("a list"), st.just({"value": 1}))
    if isinstance(value, dict):
        return st.one_of(st.booleans(), finite_numbers, st.just("a mapping"), st.just([1, 2, 3]))
    raise AssertionError(type(value))


# ---------------------------------------------------------------------------------------------- properties
@pytest.mark.parametrize("path", BUNDLED, ids=IDS)
def test_bundled_file_loads(path):
    _load_fn(path)(path)


@pytest.mark.parametrize("path", BUNDLED, ids=IDS)
@SETTINGS
@given(data=st.data())
def test_unknown_key_is_named(path, data):
    load = _load_fn(path)
    cfg = original(path)
    where = data.draw(st.sampled_from(mapping_paths(cfg)), label="mapping")
    key = data.draw(unknown_keys, label="key")
    bad = copy.deepcopy(cfg)
    get(bad, where)[key] = data.draw(any_value, label="value")
    msg = outcome(load, bad, path.name, path)
    assert msg is not None, f"unknown key {key!r} at {where} was accepted"
    assert key in msg and "unknown key" in msg, msg


@pytest.mark.parametrize("path", BUNDLED, ids=IDS)
@SETTINGS
@given(data=st.data())
def test_wrong_type_is_named(path, data):
    load = _load_fn(path)
    cfg = original(path)
    where = data.draw(st.sampled_from(paths(cfg)), label="path")
    old = get(cfg, where)
    new = data.draw(wrong_type_for(old), label="value")
    bad = copy.deepcopy(cfg)
    put(bad, where, new)
    msg = outcome(load, bad, path.name, path)
    assert msg is not None, f"{where}: {old!r} -> {new!r} was accepted"
    assert key_name(where) in msg, f"{where}: message does not name '{key_name(where)}': {msg}"


@pytest.mark.parametrize("path", BUNDLED, ids=IDS)
@SETTINGS
@given(data=st.data())
def test_non_finite_numbers_are_refused(path, data):
    load = _load_fn(path)
    cfg = original(path)
    nums = numeric_paths(cfg)
    assume(nums)
    where = data.draw(st.sampled_from(nums), label="path")
    new = data.draw(st.sampled_from([float("nan"), float("inf"), -float("inf")]), label="value")
    bad = copy.deepcopy(cfg)
    put(bad, where, new)
    msg = outcome(load, bad, path.name, path)
    if math.isnan(new):
        assert msg is not None, f"{where} = nan was accepted"
        assert key_name(where) in msg, msg
    elif msg is not None:
        # ±inf: an unbounded key may take it (e.g. a disturbance that never ends); if refused, a key is named
        assert "key '" in msg, msg


@pytest.mark.parametrize("path", BUNDLED, ids=IDS)
@SETTINGS
@given(data=st.data())
def test_any_other_change_loads_or_names_the_key(path, data):
    """Huge/negative numbers, deleted keys, lists resized, arbitrary values: never a traceback."""
    load = _load_fn(path)
    cfg = original(path)
    bad = copy.deepcopy(cfg)
    kind = data.draw(st.sampled_from(["number", "delete", "resize", "any"]), label="kind")
    if kind == "number":
        nums = numeric_paths(cfg)
        assume(nums)
        where = data.draw(st.sampled_from(nums), label="path")
        put(bad, where, data.draw(st.sampled_from([1e300, -1e300, -1, -1e-9, 0, 1e9, 2**63, -(2**63)]) | finite_numbers))
    elif kind == "delete":
        keys = [p for p in paths(cfg) if isinstance(p[-1], str)]
        where = data.draw(st.sampled_from(keys), label="path")
        del get(bad, where[:-1])[where[-1]]
    elif kind == "resize":
        lists = [p for p in paths(cfg) if isinstance(get(cfg, p), list)]
        assume(lists)
        where = data.draw(st.sampled_from(lists), label="path")
        lst = get(bad, where)
        if lst and data.draw(st.booleans(), label="shrink"):
            lst.pop(data.draw(st.integers(0, len(lst) - 1)))
        else:
            lst.append(copy.deepcopy(lst[-1]) if lst else 0.0)
    else:
        where = data.draw(st.sampled_from(paths(cfg)), label="path")
        put(bad, where, data.draw(any_value, label="value"))
    msg = outcome(load, bad, path.name, path)
    if msg is not None and kind != "resize":
        # the error is about this key, or (a changed time/size) about a key that now disagrees with it
        assert "key '" in msg or "section '" in msg or "must be a mapping" in msg or "'base'" in msg, msg


@pytest.mark.parametrize("path", BUNDLED, ids=IDS)
def test_null_values_never_traceback(path):
    load = _load_fn(path)
    cfg = original(path)
    for where in paths(cfg):
        bad = copy.deepcopy(cfg)
        put(bad, where, None)
        msg = outcome(load, bad, path.name, path)
        if msg is not None:
            # refused naming the key, or read as "absent" and then reported missing (e.g. base: null)
            assert key_name(where) in msg or "must be a mapping" in msg or "missing key" in msg, (where, msg)


@pytest.mark.parametrize("path", BUNDLED, ids=IDS)
@settings(max_examples=150, deadline=None, database=None)
@given(raw=st.one_of(
    # printable text (control characters and non-UTF-8 bytes: see the pinned bugs below)
    st.text(st.characters(blacklist_categories=("Cc", "Cs"), whitelist_characters="\n\t"), max_size=300),
    st.lists(st.sampled_from(["a:", " b", ": ", "- ", "[", "]", "{", "}", "\n", "  ", "&x ", "*x", "!!str ", "? ",
                              "mass_kg", "1e9", ".nan", "---", "#", "'", '"', ","]), max_size=60).map("".join)))
def test_arbitrary_file_contents_never_traceback(path, raw):
    load = _load_fn(path)
    p = _TMP / f"raw_{path.name}"
    try:
        if isinstance(raw, bytes):
            p.write_bytes(raw)
        else:
            p.write_text(raw, encoding="utf-8")
        try:
            load(p)
        except ConfigError as e:
            assert "\n" not in str(e)
    finally:
        p.unlink(missing_ok=True)


# ---------------------------------------------------------------------------------------------- YAML edge cases
VEHICLE = CONFIG_DIR / "vehicle.yaml"


def _vehicle_text_error(tmp_path, data: bytes) -> str:
    p = tmp_path / "v.yaml"
    p.write_bytes(data)
    with pytest.raises(ConfigError) as e:
        load_vehicle(p)
    assert "\n" not in str(e.value)
    return str(e.value)


def test_non_string_keys_are_named(tmp_path):
    assert "unknown key '1'" in _vehicle_text_error(tmp_path, VEHICLE.read_bytes() + b"\n1: 2\n")


def test_unknown_keys_of_mixed_types(tmp_path):
    msg = _vehicle_text_error(tmp_path, VEHICLE.read_bytes() + b"\n1: 2\nfoo: 3\n")
    assert "unknown key" in msg


def test_not_utf8(tmp_path):
    _vehicle_text_error(tmp_path, b"\xff\xfe" + VEHICLE.read_bytes())


def test_control_character_one_line(tmp_path):
    _vehicle_text_error(tmp_path, b"mass_kg: 2\x00\n")


def test_deep_nesting(tmp_path):
    _vehicle_text_error(tmp_path, b"[" * 100_000)


def test_duplicate_key_is_named(tmp_path):
    text = VEHICLE.read_text().replace("mass_kg: 2.0", "mass_kg: 2.0\nmass_kg: 3.0")
    msg = _vehicle_text_error(tmp_path, text.encode())
    assert "mass_kg" in msg


def test_yaml_tags_and_aliases_refused_cleanly(tmp_path):
    assert "not valid YAML" in _vehicle_text_error(tmp_path, b"x: !!python/object:os.system ls\n")
    _vehicle_text_error(tmp_path, b"a: &a [*a]\n")  # a self-referencing alias: error, no recursion


def test_directory_and_unreadable_file(tmp_path):
    with pytest.raises(ConfigError):
        load_vehicle(tmp_path)
    p = tmp_path / "v.yaml"
    p.write_bytes(VEHICLE.read_bytes())
    os.chmod(p, 0)
    try:
        if os.access(p, os.R_OK):  # root reads anything
            pytest.skip("running as root: permissions are not enforced")
        with pytest.raises(ConfigError, match="cannot read"):
            load_vehicle(p)
    finally:
        os.chmod(p, 0o600)


# ---------------------------------------------------------------------------------------------- semantic combos
def test_vehicle_min_rotor_speed_above_hover():
    with pytest.raises(ConfigError, match="rotor_speed_min_rad_s"):
        load_vehicle(overrides={"rotor_speed_min_rad_s": 9000.0})


SCENARIOS = [p for p in BUNDLED if kind_of(p) == "scenarios"]


def _full_scenario(path: Path) -> dict:
    """The scenario's data with its base merged in (so that every key is present)."""
    from quadfo_mav.config import deep_merge

    data = load_yaml(path)
    if "base" in data:
        from quadfo_mav.config import config_path

        base = _full_scenario(config_path("scenarios", data["base"]))
        data = deep_merge(base, {k: v for k, v in data.items() if k != "base"})
    return data


@pytest.mark.skipif(not SCENARIOS, reason="no bundled scenarios")
@pytest.mark.parametrize("path", SCENARIOS, ids=[p.name for p in SCENARIOS])
@SETTINGS
@given(data=st.data())
def test_scenario_waypoint_times_must_increase(path, data):
    load = _load_fn(path)
    cfg = _full_scenario(path)
    wps = cfg["reference"]["waypoints"]
    assume(len(wps) >= 2)
    i = data.draw(st.integers(1, len(wps) - 1), label="waypoint")
    bad = copy.deepcopy(cfg)
    choice = data.draw(st.sampled_from(["not_increasing", "negative"]))
    if choice == "not_increasing":
        bad["reference"]["waypoints"][i]["t_s"] = data.draw(st.floats(0.0, wps[i - 1]["t_s"]), label="t")
    else:  # (a waypoint at or after duration_s is allowed: it is never reached)
        bad["reference"]["waypoints"][i]["t_s"] = -data.draw(st.floats(1e-9, 1e3), label="t")
    msg = outcome(load, bad, path.name, path)
    assert msg is not None and "t_s" in msg, msg


@pytest.mark.skipif(not SCENARIOS, reason="no bundled scenarios")
@pytest.mark.parametrize("path", SCENARIOS, ids=[p.name for p in SCENARIOS])
@SETTINGS
@given(data=st.data())
def test_scenario_disturbance_segments_must_be_ordered(path, data):
    load = _load_fn(path)
    cfg = _full_scenario(path)
    chans = [c for c, segs in cfg.get("disturbance", {}).items() if segs]
    assume(chans)
    ch = data.draw(st.sampled_from(chans), label="channel")
    bad = copy.deepcopy(cfg)
    seg = bad["disturbance"][ch][data.draw(st.integers(0, len(bad["disturbance"][ch]) - 1), label="segment")]
    seg["to_s"] = data.draw(st.floats(0.0, seg["from_s"]), label="to_s")  # to_s <= from_s
    msg = outcome(load, bad, path.name, path)
    assert msg is not None and ("to_s" in msg or "from_s" in msg), msg


@pytest.mark.skipif(not SCENARIOS, reason="no bundled scenarios")
@pytest.mark.parametrize("value", [False, 0, ""])
def test_scenario_falsy_disturbance_channel(value):
    from quadfo_mav.scenario import load_scenario

    path = CONFIG_DIR / "scenarios" / "paper.yaml"
    bad = load_yaml(path)
    bad["disturbance"]["y"] = value
    with pytest.raises(ConfigError, match="disturbance.y"):
        load_scenario(write(bad, "paper.yaml"))


CONTROLLER_FILES = [p for p in BUNDLED if kind_of(p) == "controllers"]


def _loops(cfg: dict) -> list[tuple]:
    """Paths of every loop section (a mapping holding Td) of a controller file."""
    return [p for p in mapping_paths(cfg) if isinstance(get(cfg, p), dict) and "Td" in get(cfg, p)]


@pytest.mark.skipif(not CONTROLLER_FILES, reason="no bundled controller files")
@pytest.mark.parametrize("path", CONTROLLER_FILES, ids=[p.name for p in CONTROLLER_FILES])
@SETTINGS
@given(data=st.data())
def test_controller_times_and_exponents_out_of_range(path, data):
    """Td ≤ 0, Tc ≤ 0, and q, qs, alpha outside (0, 1) are refused naming the key, through a --config
    override as a user would give them."""
    load = _load_fn(path)
    cfg = load_yaml(path)
    loops = _loops(cfg)
    if not loops:
        pytest.skip(f"{path.name} has no loop with a Td (not a sliding-mode controller)")
    loop = data.draw(st.sampled_from(loops), label="loop")
    section = get(cfg, loop)
    times = [k for k in ("Tc", "Td") if k in section]
    exps = [k for k in ("q", "qs", "alpha") if k in section]
    key = data.draw(st.sampled_from(times + exps), label="key")
    if key in times:
        value = data.draw(st.one_of(st.just(0), st.just(0.0), st.floats(-1e6, 0.0), st.integers(-100, 0)), label="value")
    else:
        value = data.draw(st.one_of(st.sampled_from([0, 0.0, 1, 1.0, -0.5, 1.5, 1e9]),
                                    st.floats(1.0, 1e6), st.floats(-1e6, 0.0)), label="value")
    bad = copy.deepcopy(cfg)
    get(bad, loop)[key] = value
    msg = outcome(load, bad, path.name, path)
    assert msg is not None, f"{loop}.{key} = {value!r} was accepted"
    assert key in msg, msg


OFFBOARD_FILES = [p for p in BUNDLED if kind_of(p) == "offboard"]


@pytest.mark.skipif(not OFFBOARD_FILES, reason="no bundled offboard.yaml")
@SETTINGS
@given(lo=st.floats(0.0, 1.0), hi=st.floats(0.0, 1.0), hover=st.floats(0.001, 0.999), hmin=st.floats(0.001, 0.999),
       hmax=st.floats(0.001, 0.999))
def test_offboard_thrust_model_combinations(lo, hi, hover, hmin, hmax):
    """thrust_min < thrust_max, hover_min <= hover_thrust <= hover_max and thrust_min < hover_thrust < thrust_max,
    else a ConfigError naming the key."""
    path = OFFBOARD_FILES[0]
    load = _load_fn(path)
    bad = load_yaml(path)
    bad["thrust_model"].update(thrust_min=lo, thrust_max=hi, hover_thrust=hover, hover_min=hmin, hover_max=hmax)
    msg = outcome(load, bad, path.name, path)
    ok = lo < hi and hmin <= hover <= hmax and lo < hover < hi
    if ok:
        assert msg is None, msg
    else:
        assert msg is not None
        assert ("thrust_min" in msg) if lo >= hi else ("hover_thrust" in msg), msg
