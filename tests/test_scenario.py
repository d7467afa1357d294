"""Scenario files: the bundled scenarios, every validation error path, and --set overrides."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from teleop.errors import UserError
from teleop.inputs import NoInput, Sine, Step
from teleop.scenario import (
    SCENARIOS,
    Bounds,
    list_scenarios,
    load_scenario,
    model_ports,
    validate,
)

BUNDLED = {
    # name: (expect, {port: dof}, law)
    "triple-user-ve": ("marginal", {"h1": 1, "h2": 1, "h3": 1}, "virtual_environment"),
    "triple-user-ve-b": ("marginal", {"h1": 1, "h2": 1, "h3": 1}, "virtual_environment"),
    "dual-user-peb": ("marginal", {"h1": 1, "h2": 1, "e": 1}, "peb"),
    "dual-user-peb-b": ("unstable", {"h1": 1, "h2": 1, "e": 1}, "peb"),
    "dual-user-experiment": (None, {"m1.yaw": 1, "m2.yaw": 1, "base": 1}, "peb"),
    "two-handed-3dof": ("unstable", {"m1": 1, "m2": 2, "slave": 3}, "position_position"),
    "two-handed-3dof-b": ("unstable", {"m1": 1, "m2": 2, "slave": 3}, "position_position"),
    "two-handed-3dof-fixed": ("stable", {"m1": 1, "m2": 2, "slave": 3}, "position_position"),
    "peg-in-hole": (None, {"m1": 1, "m2": 2, "slave": 3}, "position_position"),
}
LAW_KEYS = {
    "virtual_environment": {"law", "M0", "Km", "bm", "K0", "b0", "Kij", "bij"},
    "peb": {"law", "alpha", "Kp", "Kv"},
    "position_position": {"law", "Kp_m", "Kv_m", "Kp_s", "Kv_s", "Kp_1", "Kv_1", "Kp_4", "Kv_4"},
}

MODEL = """<mujoco model="three sliders">
  <worldbody>
    <body name="b1"><joint name="j1" type="slide" axis="1 0 0"/><geom size="0.1" mass="1"/></body>
    <body name="b2"><joint name="j2" type="slide" axis="1 0 0"/><geom size="0.1" mass="1"/></body>
    <body name="b3"><joint name="j3" type="slide" axis="1 0 0"/><geom size="0.1" mass="1"/>
      <site name="tip"/></body>
  </worldbody>
  <custom>
    <text name="port:h1" data="joint j1"/>
    <text name="port:h2" data="joint j2"/>
    <text name="port:e" data="joint j3"/>
    <text name="port:pair" data="joint j1 j2"/>
    <text name="port:tip" data="site tip x z"/>
  </custom>
</mujoco>
"""

TOML = """name = "{name}"
description = "three sliders"
duration = 2.0

[[devices]]
name = "robot"
model = "{model}"
ports = ["h1", "h2", "e"]

[controller]
law = "peb"
alpha = 0.5
Kp = [5.0, 5.0, 5.0]

[ports.h1]
termination = {{ type = "tf", num = [1.0], den = [1.0, 1.0] }}
input = {{ type = "sine", amplitude = 1.0, omega = 1.0 }}

[ports.h2]
termination = {{ type = "msd", m = 0.5, b = 5.0, k = 200.0 }}

[ports.e]
termination = {{ type = "spring_wall", k = 1000.0 }}
"""


@pytest.fixture
def model(tmp_path: Path) -> Path:
    p = tmp_path / "sliders.xml"
    p.write_text(MODEL)
    return p


@pytest.fixture
def base(model: Path) -> dict:
    return {
        "name": "base",
        "description": "three sliders",
        "duration": 2.0,
        "devices": [{"name": "robot", "model": str(model), "ports": ["h1", "h2", "e"]}],
        "controller": {"law": "peb", "alpha": 0.5},
        "ports": {
            "h1": {
                "termination": {"type": "tf", "num": [1.0], "den": [1.0, 1.0]},
                "input": {"type": "sine", "amplitude": 1.0, "omega": 1.0},
            },
            "h2": {"termination": {"type": "msd", "m": 0.5, "b": 5.0, "k": 200.0}},
            "e": {"termination": {"type": "spring_wall", "k": 1000.0}},
        },
    }


@pytest.fixture
def scenario_file(tmp_path: Path, model: Path) -> Path:
    p = tmp_path / "sliders.toml"
    p.write_text(TOML.format(name="sliders", model=model))
    return p


# ---------------------------------------------------------------------- bundled scenarios
def test_every_bundled_scenario_is_listed_and_loads_against_its_models() -> None:
    listed = dict(list_scenarios())
    assert set(listed) == set(BUNDLED)
    for name, (expect, dofs, law) in BUNDLED.items():
        sc = load_scenario(name)
        assert sc.name == name == sc.path.stem and sc.description == listed[name] and sc.description
        assert sc.expect == expect
        assert {k: p.dof for k, p in sc.ports.items()} == dofs
        assert list(sc.ports) == list(dofs)  # device order, then port order
        assert all(d.checked for d in sc.devices)
        assert sc.controller["law"] == law and set(sc.controller) == LAW_KEYS[law]
        assert sc.dt == 0.001 and sc.duration > 0
        assert sc.input_series().shape == (sc.n_steps, sum(dofs.values()))


def test_bundled_scenarios_also_load_without_reading_the_models() -> None:
    for name in BUNDLED:
        sc = load_scenario(name, check_models=False)
        assert not any(d.checked for d in sc.devices)


def test_bundled_numbers_are_the_papers() -> None:
    ve_a, ve_b = load_scenario("triple-user-ve").controller, load_scenario("triple-user-ve-b").controller
    assert ve_a["Km"] == [260.0] * 3 and ve_a["K0"] == [15.0] * 3 and ve_a["Kij"] == [6.0] * 3
    assert ve_b["Km"] == [2.0, 1.0, 3.0] and ve_b["K0"] == [6.0] * 3 and ve_b["Kij"] == [3.0] * 3
    assert ve_a["M0"] == [0.4] * 3
    peb_b = load_scenario("dual-user-peb-b")
    assert peb_b.controller["Kp"] == [5.0, 100.0, 5.0] and peb_b.controller["Kv"] == [10.0] * 3
    for p in peb_b.ports.values():  # 1/(1 + s) everywhere
        np.testing.assert_allclose(p.termination.freqresp([2.0])[0, 0, 0], 1 / (1 + 2j))
    exp = load_scenario("dual-user-experiment")
    assert exp.controller["Kp"] == [6.0] * 3 and exp.controller["Kv"] == [8.0] * 3
    # hand at r = 0.215 m: J = 0.5 r^2 kg m^2
    np.testing.assert_allclose(exp.ports["m1.yaw"].termination.improper_part(), [[0.5 * 0.215**2]])
    pp, pp_b, fixed = (
        load_scenario(n).controller for n in ("two-handed-3dof", "two-handed-3dof-b", "two-handed-3dof-fixed")
    )
    assert (
        pp["Kp_s"][0][2] == 15.0 and pp["Kv_s"][0][2] == 20.0 and pp["Kp_m"][1][2] == pp["Kp_m"][2][1] == 30.0
    )
    assert pp_b["Kp_m"][1][2] == pp_b["Kp_m"][2][1] == 300.0 and pp_b["Kp_4"][1][2] == 30.0
    assert fixed["Kp_s"][0][2] == fixed["Kv_s"][0][2] == 0.0
    # Table 1: C4 = 2 C1 (the symmetrizing ratio of ERRATA 002)
    for c in (pp, fixed):
        np.testing.assert_array_equal(np.array(c["Kp_4"]), 2 * np.array(c["Kp_1"]))
        np.testing.assert_array_equal(np.array(c["Kv_4"]), 2 * np.array(c["Kv_1"]))
        assert all(
            np.array_equal(np.array(c[k]), np.array(c[k]).T) for k in LAW_KEYS["position_position"] - {"law"}
        )
    slave = load_scenario("two-handed-3dof").ports["slave"].termination
    np.testing.assert_allclose(slave.freqresp([1.0])[0], np.eye(3) / (1 + 1j))


# ---------------------------------------------------------------------- a scenario end to end
def test_valid_scenario_values(scenario_file: Path, model: Path) -> None:
    sc = load_scenario(str(scenario_file))
    assert (sc.name, sc.dt, sc.seed, sc.bounds) == ("sliders", 0.001, 0, Bounds())
    (dev,) = sc.devices
    assert dev.model_path == model and dev.ports == ("h1", "h2", "e") and dev.lock == () and dev.qpos is None
    assert dev.dofs == (1, 1, 1) and dev.checked
    assert isinstance(sc.ports["h1"].input, Sine) and isinstance(sc.ports["e"].input, NoInput)
    np.testing.assert_allclose(sc.ports["h2"].termination.freqresp([4.0])[0, 0, 0], 0.5 * 4j + 5 + 200 / 4j)
    assert sc.n_steps == 2000
    series = sc.input_series()
    np.testing.assert_allclose(series[:, 0], np.sin(np.arange(2000) * 1e-3), atol=1e-15)
    assert not np.any(series[:, 1:])


def test_model_ports_are_read_from_the_custom_block(model: Path) -> None:
    ports, joints = model_ports(model)
    assert ports == {"h1": 1, "h2": 1, "e": 1, "pair": 2, "tip": 2}
    assert joints == {"j1", "j2", "j3"}


def test_port_sizes_come_from_the_model(base: dict) -> None:
    d = copy.deepcopy(base)
    d["devices"][0]["ports"] = ["pair", "tip"]
    d["ports"] = {
        "pair": {"termination": {"type": "msd", "b": 1.0}, "input": {"type": "step", "amplitude": 2.0}},
        "tip": {"termination": {"type": "force_source"}},
    }
    sc = validate(d)
    assert sc.ports["pair"].dof == 2 and sc.ports["tip"].dof == 2
    np.testing.assert_array_equal(sc.ports["pair"].input.signal(np.array([0.0])), [[2.0, 2.0]])
    # without the model the scalar tables say 1 DOF each, an explicit list says its length
    d["ports"]["pair"]["termination"]["b"] = [1.0, 2.0]
    sc = validate(d, check_models=False)
    assert sc.ports["pair"].dof == 2 and sc.ports["tip"].dof == 1


def test_two_copies_of_a_model_address_their_ports_through_the_device(base: dict) -> None:
    d = copy.deepcopy(base)
    d["devices"] = [
        {"name": "m1", "model": d["devices"][0]["model"], "ports": ["h1"]},
        {"name": "m2", "model": d["devices"][0]["model"], "ports": ["h1", "e"]},
    ]
    tf = {"type": "tf", "num": [1.0], "den": [1.0, 1.0]}
    d["ports"] = {
        "m1": {"h1": {"termination": tf}},
        "m2": {"h1": {"termination": tf}},
        "e": {"termination": tf},
    }
    sc = validate(d)
    assert list(sc.ports) == ["m1.h1", "m2.h1", "e"]
    assert (sc.ports["m2.h1"].device, sc.ports["m2.h1"].port) == ("m2", "h1")
    d["ports"] = {"h1": {"termination": tf}, "e": {"termination": tf}}
    with pytest.raises(UserError, match=r"^ports\.h1: port 'h1' belongs to devices m1, m2"):
        validate(d)


# ---------------------------------------------------------------------- validation errors
def _drop(path: str):
    def f(d: dict) -> None:
        *head, last = path.split(".")
        node = d
        for k in head:
            node = node[int(k)] if isinstance(node, list) else node[k]
        del node[last]

    return f


def _put(path: str, value: object):
    def f(d: dict) -> None:
        *head, last = path.split(".")
        node = d
        for k in head:
            node = node[int(k)] if isinstance(node, list) else node[k]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value

    return f


def _second_device(d: dict) -> None:
    d["devices"].append(dict(d["devices"][0], ports=["pair"]))


ERRORS = [
    # unknown keys at every level
    (_put("colour", 1), "colour: unknown key"),
    (_put("devices.0.colour", 1), "devices.0.colour: unknown key"),
    (_put("ports.h1.colour", 1), "ports.h1.colour: unknown key"),
    (_put("ports.h1.termination.colour", 1), "ports.h1.termination.colour: unknown key"),
    (_put("ports.h1.input.colour", 1), "ports.h1.input.colour: unknown key"),
    (_put("bounds", {"colour": 1}), "bounds.colour: unknown key"),
    # missing fields
    (_drop("duration"), "duration: missing"),
    (_drop("description"), "description: missing"),
    (_drop("devices"), "devices: missing"),
    (_drop("controller"), "controller: missing"),
    (_drop("controller.law"), "controller.law: missing"),
    (_drop("devices.0.model"), "devices.0.model: missing"),
    (_drop("devices.0.ports"), "devices.0.ports: missing"),
    (_drop("ports.h2"), "ports.h2: missing"),
    (_drop("ports.h1.termination"), "ports.h1.termination: missing"),
    (_drop("ports.h1.input.amplitude"), "ports.h1.input.amplitude: missing"),
    (_drop("ports.h1.termination.den"), "ports.h1.termination.den: missing"),
    # wrong types and values
    (_put("duration", "20"), "duration: must be a number"),
    (_put("duration", True), "duration: must be a number"),
    (_put("duration", float("inf")), "duration: must be finite"),
    (_put("duration", float("nan")), "duration: must be finite"),
    (_put("duration", 0.0), "duration: must be > 0"),
    (_put("dt", -0.001), "dt: must be > 0"),
    (_put("dt", 5.0), "dt: must not exceed the duration"),
    (_put("seed", 1.5), "seed: must be an integer"),
    (_put("seed", -1), "seed: must be >= 0"),
    (_put("expect", "great"), "expect: must be one of"),
    (_put("name", ""), "name: must be a non-empty string"),
    (_put("source", 3), "source: must be a non-empty string"),
    (_put("devices", []), "devices: must be a non-empty array of tables"),
    (_put("devices.0.ports", "h1"), "devices.0.ports: must be a list of non-empty strings"),
    (_put("devices.0.ports", ["h1", "h1"]), "devices.0.ports: duplicate entry 'h1'"),
    (_put("devices.0.lock", ["j9"]), "devices.0.lock: no joint 'j9'"),
    (_put("devices.0.qpos", ["a"]), "devices.0.qpos: must be a list of numbers"),
    (_put("devices.0.qpos", [float("inf")]), "devices.0.qpos: must contain finite numbers only"),
    (_put("devices.0.model", "/no/such/model.xml"), "devices.0.model: no such file"),
    (_put("devices.0.ports", ["h1", "h2", "e", "hx"]), "devices.0.ports: port 'hx' is not declared"),
    (_second_device, "devices.1.name: duplicate device name 'robot'"),
    (_put("controller", 3), "controller: must be a table"),
    (_put("ports.zz", {"termination": {"type": "force_source"}}), "ports.zz: not a port of any device"),
    (_put("ports.h1.termination.den", []), "ports.h1.termination.den: must be a non-empty list of numbers"),
    (
        _put("ports.h1.termination.den", [1.0, "x"]),
        "ports.h1.termination.den: must be a non-empty list of numbers",
    ),
    (
        _put("ports.h1.termination.num", [float("inf")]),
        "ports.h1.termination.num: must contain finite numbers only",
    ),
    (_put("ports.h1.termination.type", "wire"), "ports.h1.termination.type: unknown termination type 'wire'"),
    (_put("ports.h1.termination.den", [1.0, -1.0]), "ports.h1.termination: termination is not passive"),
    (_put("ports.h2.termination.k", -200.0), "ports.h2.termination: termination is not passive"),
    (_put("ports.h1.input.type", "square"), "ports.h1.input.type: unknown input type 'square'"),
    (_put("ports.h1.input.amplitude", [1.0, 2.0]), "ports.h1.input.amplitude: must be a number"),
    (_put("ports.h1.input.omega", float("nan")), "ports.h1.input.omega: must be"),
    (_put("bounds", {"max_abs_energy": -1.0}), "bounds.max_abs_energy: must be > 0"),
]


@pytest.mark.parametrize("mutate, message", ERRORS)
def test_every_validation_error_is_one_line_naming_the_dotted_key(base: dict, mutate, message: str) -> None:
    d = copy.deepcopy(base)
    mutate(d)
    with pytest.raises(UserError) as e:
        validate(d)
    assert str(e.value).startswith(message), str(e.value)
    assert "\n" not in str(e.value)


def test_the_name_must_equal_the_file_stem(tmp_path: Path, model: Path) -> None:
    p = tmp_path / "other.toml"
    p.write_text(TOML.format(name="sliders", model=model))
    with pytest.raises(UserError, match=r"^name: must equal the file stem 'other'"):
        load_scenario(str(p))


def test_unknown_scenario_and_bad_toml_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(UserError, match=r"unknown scenario 'nope' \(bundled: "):
        load_scenario("nope")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(UserError, match="invalid TOML"):
        load_scenario(str(bad))
    assert (SCENARIOS / "dual-user-peb.toml").is_file()


# ---------------------------------------------------------------------- --set overrides
def test_overrides_apply_before_validation(scenario_file: Path) -> None:
    sc = load_scenario(
        str(scenario_file),
        [
            "controller.Kp=[5,100,5]",
            "ports.h1.input.omega=3",
            "duration=2.5",
            "devices.0.lock=['j2']",
            "bounds.max_abs_position=5",
            "ports.e.input={type = 'step', amplitude = 2.0, t0 = 0.5}",
            "description=hello world",
            "controller.newgain=1e3",
        ],
    )
    assert sc.controller["Kp"] == [5, 100, 5] and sc.controller["newgain"] == 1000.0
    assert isinstance(sc.ports["h1"].input, Sine) and sc.ports["h1"].input.omega[0] == 3.0
    assert sc.duration == 2.5 and sc.n_steps == 2500
    assert sc.devices[0].lock == ("j2",)
    assert sc.bounds == Bounds(max_abs_position=5.0)
    assert isinstance(sc.ports["e"].input, Step) and sc.ports["e"].input.t0 == 0.5
    assert sc.description == "hello world"
    assert sc.raw["controller"]["Kp"] == [5, 100, 5]


def test_overrides_do_not_touch_the_file_or_the_next_load(scenario_file: Path) -> None:
    text = scenario_file.read_text()
    load_scenario(str(scenario_file), ["duration=7"])
    assert load_scenario(str(scenario_file)).duration == 2.0 and scenario_file.read_text() == text


def test_bundled_scenario_override_of_a_matrix_entry() -> None:
    sc = load_scenario("two-handed-3dof", ["controller.Kp_m.1.2=300", "controller.Kp_m.2.1=300"])
    assert sc.controller["Kp_m"][1] == [0.0, 300.0, 300] and sc.controller["Kp_m"][2][1] == 300


@pytest.mark.parametrize(
    "override, message",
    [
        (
            "ports.h1.input.omegaa=3",
            r"^ports\.h1\.input\.omegaa: unknown key .*\(set by --set ports\.h1\.input\.omegaa=3\)$",
        ),
        ("colour=1", r"^colour: unknown key .*--set colour"),
        ("devices.0.colour=1", r"^devices\.0\.colour: unknown key"),
        ("ports.zz.input.omega=1", r"^ports\.zz: not a port of any device .*--set ports\.zz\.input\.omega"),
        ("devices.3.lock=[]", r"^devices\.3: no entry '3' in a list of 1"),
        ("devices.x.lock=[]", r"^devices\.x: no entry 'x'"),
        ("duration.x=1", r"^duration: is a value, not a table"),
        ("dt=-1", r"^dt: must be > 0 \(set by --set dt=-1\)"),
        ("ports.h1.termination.den=[]", r"^ports\.h1\.termination\.den: must be a non-empty list of numbers"),
        ("noequals", r"^--set noequals: expected KEY=VALUE"),
        ("a..b=1", r"^--set a\.\.b=1: expected KEY=VALUE"),
    ],
)
def test_bad_overrides_name_the_key(scenario_file: Path, override: str, message: str) -> None:
    with pytest.raises(UserError, match=message):
        load_scenario(str(scenario_file), [override])
