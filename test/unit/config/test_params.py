"""Parameter validation and ROS 2 parameter YAML loading."""

from __future__ import annotations

import math
import re

import pytest

from wheelset_monitor.config.params import (
    ModelParams,
    WheelsetParams,
    apply_overrides,
    default_config_path,
    load_parameter_file,
    parse_override,
    split_sections,
    with_changes,
)
from wheelset_monitor.errors import ParameterError


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        (
            {"axle_length": 0.0},
            r"wheelset\.axle_length: must be >= 0\.3 m \(shorter than any rail axle\), got 0\.0",
        ),
        ({"axle_length": -2.11}, r"wheelset\.axle_length: must be >= 0\.3 m .*, got -2\.11"),
        ({"axle_diameter": 0.0}, r"wheelset\.axle_diameter: must be >= 0\.01 m .*, got 0\.0"),
        ({"axle_diameter": -0.2}, r"wheelset\.axle_diameter: must be >= 0\.01 m .*, got -0\.2"),
        ({"youngs_modulus": 0.0}, r"wheelset\.youngs_modulus: must be >= 1e\+09 Pa .*, got 0\.0"),
        ({"youngs_modulus": -2.1e11}, r"wheelset\.youngs_modulus: must be >= 1e\+09 Pa"),
        ({"density": 0.0}, r"wheelset\.density: must be >= 100 kg/m\^3 .*, got 0\.0"),
        ({"wheel_mass": 0.0}, r"wheelset\.wheel_mass: must be > 0, got 0\.0"),
        ({"wheel_mass": -500.0}, r"wheelset\.wheel_mass: must be > 0, got -500\.0"),
        ({"wheel_inertia": -1.0}, r"wheelset\.wheel_inertia: must be >= 0, got -1\.0"),
        ({"gear_inertia": -17.0}, r"wheelset\.gear_inertia: must be >= 0, got -17\.0"),
        ({"gear_mass": -350.0}, r"wheelset\.gear_mass: must be >= 0, got -350\.0"),
        (
            {"wheel_position": -0.1},
            r"wheelset\.wheel_position: must be >= 0 m \(wheel off the axle\), got -0\.1",
        ),
        ({"wheel_position": 2.5}, r"wheelset\.wheel_position: wheel off the axle.*2\.5"),
        ({"wheel_position": 1.055}, r"wheelset\.wheel_position: wheels overlap.*1\.055"),
        ({"wheel_position": 1.5}, r"wheelset\.wheel_position: wheels overlap.*1\.5"),
        (
            {"gear_position": -0.01},
            r"wheelset\.gear_position: must be >= 0 m \(gear off the axle\), got -0\.01",
        ),
        ({"gear_position": 2.2}, r"wheelset\.gear_position: gear off the axle.*2\.2"),
        ({"axle_length": math.nan}, r"wheelset\.axle_length: must be finite, got nan"),
        ({"density": math.inf}, r"wheelset\.density: must be finite, got inf"),
        ({"density": "7850"}, r"wheelset\.density: expected a number, got '7850'"),
        ({"wheel_mass": True}, r"wheelset\.wheel_mass: expected a number, got True"),
        ({"id": ""}, r"wheelset\.id: expected a non-empty string, got ''"),
    ],
)
def test_invalid_wheelset_parameter(changes, match):
    with pytest.raises(ParameterError, match=match):
        WheelsetParams(**changes)
    # The same through with_changes (replace) on a valid object.
    with pytest.raises(ParameterError, match=match):
        with_changes(WheelsetParams(), **changes)


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"elastic_modes": 0}, r"model\.elastic_modes: expected an integer in 1\.\.200, got 0"),
        ({"elastic_modes": -2}, r"model\.elastic_modes: .* got -2"),
        ({"elastic_modes": 201}, r"model\.elastic_modes: .* got 201"),
        ({"elastic_modes": 2.5}, r"model\.elastic_modes: .* got 2\.5"),
        ({"elastic_modes": True}, r"model\.elastic_modes: .* got True"),
        ({"elastic_modes": "2"}, r"model\.elastic_modes: .* got '2'"),
        ({"damping_ratio": -0.01}, r"model\.damping_ratio: must be >= 0, got -0\.01"),
        (
            {"damping_ratio": 0.5},
            r"model\.damping_ratio: must be < 0\.5 \(the tracker.*, got 0\.5",
        ),
        ({"damping_ratio": math.nan}, r"model\.damping_ratio: must be finite"),
        ({"damping_ratio": "low"}, r"model\.damping_ratio: expected a number, got 'low'"),
    ],
)
def test_invalid_model_parameter(changes, match):
    with pytest.raises(ParameterError, match=match):
        ModelParams(**changes)


def test_valid_edge_cases():
    # No gear, and the gear at either end or at a wheel, are all legal layouts.
    assert WheelsetParams(gear_mass=0.0, gear_inertia=0.0).bodies()[-1][0] == pytest.approx(1.805)
    assert len(WheelsetParams(gear_mass=0.0, gear_inertia=0.0).bodies()) == 2
    for c in (0.0, 0.305, 2.11):
        assert WheelsetParams(gear_position=c).gear_position == c
    assert WheelsetParams(wheel_inertia=0.0).wheel_inertia == 0.0
    # Integers are accepted and stored as floats.
    ws = WheelsetParams(density=7850)
    assert isinstance(ws.density, float)


def test_derived_section_properties():
    ws = WheelsetParams()
    assert ws.area == pytest.approx(math.pi * 0.1991**2 / 4)
    assert ws.second_moment == pytest.approx(math.pi * 0.1991**4 / 64)
    assert ws.bending_stiffness == pytest.approx(2.1e11 * math.pi * 0.1991**4 / 64)
    assert ws.mass_per_length == pytest.approx(7850 * math.pi * 0.1991**2 / 4)
    assert (ws.left_wheel_x, ws.right_wheel_x) == pytest.approx((0.305, 1.805))


def test_shipped_config_is_the_papers_wheelset():
    path = default_config_path()
    assert path.is_file()
    ws, model = split_sections(load_parameter_file(path))
    assert ws == WheelsetParams()
    assert model == ModelParams()


def _write(tmp_path, text, name="params.yaml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_wildcard_and_node_specific_sections(tmp_path):
    p = _write(
        tmp_path,
        """
/**:
  ros__parameters:
    wheelset:
      gear_position: 0.6
      wheel_mass: 480.0
    model:
      elastic_modes: 4
/**/frf_monitor:
  ros__parameters:
    model:
      elastic_modes: 8
deflection_node:
  ros__parameters:
    wheelset:
      gear_position: 0.7
""",
    )
    every = load_parameter_file(p)
    assert every == {
        "wheelset.gear_position": 0.6,
        "wheelset.wheel_mass": 480.0,
        "model.elastic_modes": 4,
    }
    frf = load_parameter_file(p, node_name="/axle_1/frf_monitor")
    assert frf["model.elastic_modes"] == 8
    assert frf["wheelset.gear_position"] == 0.6
    defl = load_parameter_file(p, node_name="deflection_node")
    assert defl["wheelset.gear_position"] == 0.7
    assert defl["model.elastic_modes"] == 4
    ws, model = split_sections(frf)
    assert (ws.gear_position, ws.wheel_mass, model.elastic_modes) == (0.6, 480.0, 8)


def test_exponent_without_sign_is_read_as_a_float(tmp_path):
    # PyYAML alone reads 2.1e11 as the string '2.1e11'; ROS 2's parser reads a double. Our
    # loader follows ROS (documented choice), and quoted values stay strings.
    p = _write(
        tmp_path,
        """
/**:
  ros__parameters:
    wheelset:
      id: "2e5"
      youngs_modulus: 2.1e11
      density: 7.85e3
""",
    )
    flat = load_parameter_file(p)
    assert flat["wheelset.youngs_modulus"] == 2.1e11
    assert isinstance(flat["wheelset.youngs_modulus"], float)
    assert flat["wheelset.density"] == 7850.0
    assert flat["wheelset.id"] == "2e5"
    ws, _ = split_sections(flat)
    assert ws.youngs_modulus == 2.1e11


def test_a_quoted_number_is_a_clear_error(tmp_path):
    p = _write(tmp_path, '/**:\n  ros__parameters:\n    wheelset:\n      density: "7850"\n')
    with pytest.raises(ParameterError, match=r"wheelset\.density: expected a number, got '7850'"):
        split_sections(load_parameter_file(p))


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("/**:\n  ros__parameters:\n    wheelset: {a: [1\n", r"not valid YAML"),
        ("- just\n- a list\n", r"expected a mapping of node sections"),
        ("/**:\n  parameters:\n    wheelset: {}\n", r"section '/\*\*' has no ros__parameters"),
        ("/**:\n  ros__parameters: 3\n", r"/\*\*\.ros__parameters is not a mapping"),
    ],
)
def test_bad_parameter_file(tmp_path, text, match):
    p = _write(tmp_path, text)
    with pytest.raises(ParameterError, match=rf"parameter file {re.escape(str(p))}: .*{match}"):
        load_parameter_file(p)


def test_file_that_is_not_utf8_is_a_clear_error(tmp_path):
    p = tmp_path / "binary.yaml"
    p.write_bytes(b"\xff\xfe/**:\n")
    with pytest.raises(ParameterError, match=rf"parameter file {re.escape(str(p))}: not UTF-8"):
        load_parameter_file(p)


def test_only_node_sections_read_for_every_node_is_an_error(tmp_path):
    # The command line reads '/**' only: a file with node sections alone must not silently
    # give the built-in defaults.
    p = _write(tmp_path, "frf_monitor:\n  ros__parameters:\n    wheelset: {gear_position: 1.0}\n")
    with pytest.raises(ParameterError, match=r"no section applies to every node.*frf_monitor"):
        load_parameter_file(p)
    assert load_parameter_file(p, node_name="/axle_1/frf_monitor") == {
        "wheelset.gear_position": 1.0
    }


@pytest.mark.parametrize("section", ["wheelset", "model"])
def test_a_section_that_is_not_a_mapping_is_an_error(tmp_path, section):
    p = _write(tmp_path, f"/**:\n  ros__parameters:\n    {section}: 5\n")
    with pytest.raises(ParameterError, match=rf"parameter {section}: expected a mapping.*got 5"):
        split_sections(load_parameter_file(p))


def test_missing_parameter_file(tmp_path):
    p = tmp_path / "nope.yaml"
    with pytest.raises(
        ParameterError, match=rf"parameter file {re.escape(str(p))}: cannot be read"
    ):
        load_parameter_file(p)


def test_unknown_key_is_named(tmp_path):
    p = _write(tmp_path, "/**:\n  ros__parameters:\n    wheelset:\n      gear_postion: 1.0\n")
    with pytest.raises(ParameterError, match=r"parameter wheelset\.gear_postion: unknown"):
        split_sections(load_parameter_file(p))
    with pytest.raises(ParameterError, match=r"parameter model\.modes: unknown"):
        split_sections({"model.modes": 3})


def test_overrides():
    flat = apply_overrides(
        {"wheelset.gear_position": 0.52},
        [
            "wheelset.gear_position=1.055",
            "wheelset.youngs_modulus=2.0e11",
            "model.elastic_modes=8",
        ],
    )
    ws, model = split_sections(flat)
    assert ws.gear_position == 1.055
    assert ws.youngs_modulus == 2.0e11
    assert model.elastic_modes == 8
    assert parse_override("wheelset.youngs_modulus=2.1e11") == ("wheelset.youngs_modulus", 2.1e11)
    assert parse_override('wheelset.id="axle 7"') == ("wheelset.id", "axle 7")
    for bad, match in [
        ("wheelset.gear_position", "expected KEY=VALUE"),
        ("=3", "empty KEY"),
        ("wheelset.gear_position=[1,", r"wheelset\.gear_position: value '\[1,' is not valid YAML"),
    ]:
        with pytest.raises(ParameterError, match=match):
            parse_override(bad)
    with pytest.raises(ParameterError, match=r"wheelset\.gear_position: expected a number"):
        split_sections(apply_overrides({}, ["wheelset.gear_position=near"]))


# --- the schema: physical ranges, every accepted value builds, the doc page ----------------------


@pytest.mark.parametrize(
    ("name", "value", "reason"),
    [
        ("wheelset.gear_mass", 1e300, "heavier than a locomotive"),
        ("wheelset.axle_diameter", 1e100, "thicker than any rail axle"),
        ("wheelset.axle_length", 1e300, "longer than any rail axle"),
        ("wheelset.youngs_modulus", 1e-300, "softer than any axle material"),
        ("rigid_highpass_hz", 1e-300, "hours to settle"),
        ("diagnostics_period_s", 1e-6, "costs a core"),
        ("frf.segment_s", 1e9, "memory"),
        ("frf.memory_s", 1e9, "longer than a day"),
    ],
)
def test_values_that_broke_the_pipeline_build_are_refused_with_the_reason(name, value, reason):
    """Issue 9: these passed validation and then crashed the build (LinAlgError, OverflowError,
    MemoryError, ZeroDivisionError); the nodes' and the replay's settings refuse them."""
    from wheelset_monitor.deflection.params import deflection_settings
    from wheelset_monitor.monitor.params import monitor_settings

    for settings in (deflection_settings, monitor_settings):
        try:
            settings({})  # the defaults build
        except ParameterError as err:  # pragma: no cover - the defaults must build
            pytest.fail(str(err))
    build = deflection_settings if name in _deflection_names() else monitor_settings
    with pytest.raises(ParameterError, match=re.escape(f"parameter {name}: ")) as info:
        build({name: value})
    assert reason in str(info.value)


def test_a_segment_beyond_the_memory_bound_is_refused():
    from wheelset_monitor.monitor.params import monitor_settings

    with pytest.raises(ParameterError, match=r"frf\.segment_s: .* samples per segment.*memory"):
        monitor_settings({"frf.segment_s": 500.0, "frf.memory_s": 600.0, "sample_rate_hz": 5000})


def _deflection_names() -> set[str]:
    from wheelset_monitor.deflection.params import SCHEMA

    return set(SCHEMA.names)


def _corners():
    from wheelset_monitor.config.params import MODEL_PARAMETERS, WHEELSET_PARAMETERS

    for schema in (WHEELSET_PARAMETERS, MODEL_PARAMETERS):
        for p in schema:
            if p.kind not in ("number", "integer") or p.name == "model.elastic_modes":
                continue
            lo = p.default * 1e-6 if p.lo == 0.0 and p.lo_open else p.lo * (1 + 1e-9)
            yield p.name, lo
            if math.isfinite(p.hi):
                yield p.name, p.hi * (1 - 1e-9)


@pytest.mark.parametrize(("name", "value"), list(_corners()))
def test_every_accepted_corner_builds_a_working_deflection_pipeline(name, value):
    """At each end of each wheelset/model range the pipeline builds and gives finite outputs
    (or the value is refused by a rule between parameters, naming it)."""
    import numpy as np

    from wheelset_monitor.deflection.params import build_deflection, deflection_settings

    if name == "wheelset.axle_length" and value < 1.0:  # the 0.305 m wheels fall off
        with pytest.raises(ParameterError, match=r"parameter wheelset\.wheel_position"):
            deflection_settings({name: value})
        return
    settings = deflection_settings({name: value})
    pipe = build_deflection(settings)
    t = np.arange(400) / 2000.0
    out = pipe.process(t, np.full(t.size, 1e5), np.full(t.size, 1e5))
    assert len(out) == t.size
    assert np.all(np.isfinite(out.columns()))


def test_unknown_names_get_a_did_you_mean():
    from wheelset_monitor.config.schema import refuse_unknown

    with pytest.raises(
        ParameterError, match=r"wheelset\.gear_mas .*did you mean wheelset\.gear_mass"
    ):
        refuse_unknown(["wheelset.gear_mas"], WHEELSET_PARAMETERS_NAMES, "in f.yaml")


WHEELSET_PARAMETERS_NAMES = (
    "wheelset.gear_mass",
    "wheelset.gear_inertia",
    "wheelset.wheel_mass",
)


def test_errors_show_values_not_python_reprs():
    from wheelset_monitor.config.schema import numbers

    with pytest.raises(ParameterError, match=r"expected 2 numbers >= 0, got \[1\.0, 'a'\]"):
        numbers("tracker.prior_hz", (1.0, "a"), 2, 0.0)
    with pytest.raises(ParameterError, match=r"expected a number, got a dict"):
        WheelsetParams(density={"a": 1})


def test_a_billion_laughs_file_is_refused_at_once(tmp_path):
    lines = ["a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for i in range(1, 9):
        lines.append(f"{chr(97 + i)}: &{chr(97 + i)} [{', '.join([f'*{chr(96 + i)}'] * 9)}]")
    p = _write(tmp_path, "/**:\n  ros__parameters:\n" + "".join(f"    {x}\n" for x in lines))
    with pytest.raises(
        ParameterError, match=r"not valid YAML at line 4, .*alias \*a: aliases are not supported"
    ):
        load_parameter_file(p)


def test_the_parameters_page_equals_the_schema():
    from helpers import REPO

    from wheelset_monitor.cli.params_doc import render

    page = (REPO / "docs" / "parameters.md").read_text(encoding="utf-8")
    assert page == render(), "docs/parameters.md: run python -m wheelset_monitor.cli.params_doc"


def test_the_shipped_file_sets_every_wheelset_and_model_parameter_to_its_default():
    from wheelset_monitor.config.params import MODEL_PARAMETERS, WHEELSET_PARAMETERS

    flat = load_parameter_file(default_config_path())
    want = {p.name: p.default for s in (WHEELSET_PARAMETERS, MODEL_PARAMETERS) for p in s}
    assert flat == want


def test_the_page_generator_has_a_command_line(tmp_path, capsys):
    """``--help`` prints usage (it once wrote the page to a file named '--help'); a file
    argument gets the page; an unwritable one is one error line, exit 1."""
    from wheelset_monitor.cli.params_doc import main, render

    with pytest.raises(SystemExit) as stop:
        main(["--help"])
    assert stop.value.code == 0
    assert "usage: python -m wheelset_monitor.cli.params_doc" in capsys.readouterr().out
    assert main([str(tmp_path / "p.md")]) == 0
    assert (tmp_path / "p.md").read_text(encoding="utf-8") == render()
    assert main([str(tmp_path / "no" / "p.md")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("error: cannot write "), err
