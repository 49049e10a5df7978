"""One out-of-range value, one error naming that parameter and its allowed range, whichever way
it arrives: a parameter YAML file, ``replay --set``, the settings builders of the nodes (what
``-p`` and a runtime change call; their ROS paths: test/ros/test_parameter_refusal.py), or a
dataclass constructed in Python. And the descriptors of the schema rows."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from helpers import assert_clean_error, run_cli

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.config.schema import Param, ParamDescriptor, Schema
from wheelset_monitor.deflection import DeflectionOptions, IntegratorOptions
from wheelset_monitor.deflection.params import SCHEMA as DEFLECTION_SCHEMA
from wheelset_monitor.deflection.params import deflection_settings
from wheelset_monitor.errors import ParameterError
from wheelset_monitor.monitor.params import SCHEMA as MONITOR_SCHEMA
from wheelset_monitor.monitor.params import monitor_settings
from wheelset_monitor.signals.guard import SignalLimits

#: (parameter, value, what the one error says after "parameter NAME: ")
MONITOR_CASES = [
    ("monitor.warn_sigma", 0.0, "must be > monitor.hysteresis_sigma (1), got 0.0"),
    ("monitor.warn_sigma", 9.0, "must be <= monitor.error_sigma (7), got 9.0"),
    ("monitor.error_sigma", 3.0, "must be >= monitor.warn_sigma (4.7), got 3.0"),
    ("monitor.hysteresis_sigma", 5.0, "must be < monitor.warn_sigma (4.7), got 5.0"),
    ("frf.memory_s", 2.0, "must be >= frf.segment_s (4), got 2.0"),
    ("frf.fmin_hz", 600.0, "must be < frf.fmax_hz (500), got 600.0"),
    ("frf.overlap", 0.99, "must be in [0, 0.95], got 0.99"),
]
DEFLECTION_CASES = [
    ("gap_limit_s", 1e-5, "must be > limits.min_interval_s (2e-05), got 1e-05"),
    ("pair_tolerance_s", 0.0, "must be in (0, 1], got 0.0"),
    ("wheelset.axle_length", 0.1, "must be >= 0.3 m (shorter than any rail axle), got 0.1"),
]


def _only(err: pytest.ExceptionInfo[ParameterError], name: str, says: str) -> None:
    assert str(err.value) == f"parameter {name}: {says}"


@pytest.mark.parametrize(("name", "value", "says"), MONITOR_CASES)
def test_the_monitor_settings_name_the_parameter_and_its_range(
    name: str, value: float, says: str
) -> None:
    with pytest.raises(ParameterError) as err:
        monitor_settings({name: value})
    _only(err, name, says)


@pytest.mark.parametrize(("name", "value", "says"), DEFLECTION_CASES)
def test_the_deflection_settings_name_the_parameter_and_its_range(
    name: str, value: float, says: str
) -> None:
    with pytest.raises(ParameterError) as err:
        deflection_settings({name: value})
    _only(err, name, says)


def test_both_changed_names_the_upper_one() -> None:
    """Both ends of an order moved: the error names the upper one with the lower's value."""
    with pytest.raises(ParameterError) as err:
        monitor_settings({"monitor.warn_sigma": 8.0, "monitor.error_sigma": 6.0})
    _only(err, "monitor.error_sigma", "must be >= monitor.warn_sigma (8), got 6.0")


def test_a_python_constructor_names_the_parameter_and_its_range() -> None:
    """The options dataclasses check with the same rows (and relations) as the settings."""
    with pytest.raises(ParameterError) as err:
        WheelsetParams(axle_length=0.1)
    _only(err, "wheelset.axle_length", DEFLECTION_CASES[2][2])
    with pytest.raises(ParameterError) as err:
        IntegratorOptions(gap_limit_s=1e-5)
    _only(err, "gap_limit_s", DEFLECTION_CASES[0][2])
    with pytest.raises(ParameterError) as err:
        DeflectionOptions(pair_tolerance_s=0.0)
    _only(err, "pair_tolerance_s", DEFLECTION_CASES[1][2])
    for name, value in (("min_interval_s", 0.0), ("stamp_max_s", -1.0)):
        with pytest.raises(ParameterError) as err:
            SignalLimits(**{name: value})
        with pytest.raises(ParameterError) as same:
            deflection_settings({f"limits.{name}": value})
        assert str(err.value) == str(same.value)
        assert str(err.value).startswith(f"parameter limits.{name}: must be ")
    with pytest.raises(ParameterError) as err:
        DeflectionOptions(pair_horizon_s=1e-5)
    _only(err, "pair_horizon_s", "must be > pair_tolerance_s (0.0001), got 1e-05")


@pytest.mark.parametrize("how", ["file", "set"])
def test_replay_refuses_with_one_error_line(tmp_path: Path, how: str) -> None:
    """A YAML file and --set: exit 1, one ``error:`` line, the refused name and its range
    (before any bag is read: the bag here does not exist)."""
    name, value, says = MONITOR_CASES[0]
    if how == "file":
        cfg = tmp_path / "params.yaml"
        cfg.write_text(f"/**:\n  ros__parameters:\n    {name}: {value}\n")
        extra = ["--params", str(cfg)]
    else:
        extra = ["--set", f"{name}={value}"]
    proc = run_cli("replay", tmp_path / "no_bag", "-o", tmp_path / "out", *extra)
    line = assert_clean_error(proc, name)
    assert line == f"error: parameter {name}: {says}"


def test_descriptors_carry_type_unit_bounds_and_read_only() -> None:
    d = MONITOR_SCHEMA["frf.overlap"].descriptor
    assert d == ParamDescriptor(
        name="frf.overlap",
        type="double",
        description=MONITOR_SCHEMA["frf.overlap"].help,
        unit="1",
        minimum=0.0,
        maximum=0.95,
        min_inclusive=True,
        max_inclusive=True,
        choices=(),
        count=None,
        read_only=False,
    )
    tol = DEFLECTION_SCHEMA["pair_tolerance_s"].descriptor
    assert (tol.minimum, tol.min_inclusive, tol.maximum, tol.max_inclusive) == (
        0.0,
        False,
        1.0,
        True,
    )
    assert "[s]" in tol.description
    qos = MONITOR_SCHEMA["qos_depth"].descriptor
    assert (qos.type, qos.minimum, qos.maximum, qos.read_only) == ("integer", 1, 1e6, True)
    text = MONITOR_SCHEMA["frf.averaging"].descriptor
    assert (text.type, text.choices, text.minimum) == ("string", ("exponential", "linear"), None)
    assert MONITOR_SCHEMA["monitor.state_file"].descriptor.read_only
    arr = MONITOR_SCHEMA["tracker.prior_hz"].descriptor
    assert arr.type == "double_array"
    assert len(MONITOR_SCHEMA.descriptors()) == len(MONITOR_SCHEMA)


@pytest.mark.parametrize("schema", [MONITOR_SCHEMA, DEFLECTION_SCHEMA])
def test_a_value_just_outside_each_bound_is_refused_naming_the_bound(schema: Schema) -> None:
    """Every number row: its descriptor's bounds are the ones its check applies."""
    for p in schema:
        d = p.descriptor
        if d.type != "double":
            continue
        for bound, inclusive, side in (
            (d.minimum, d.min_inclusive, -1),
            (d.maximum, d.max_inclusive, 1),
        ):
            if bound is None:
                continue
            assert p.check(bound) == bound if inclusive else _refused(p, bound)
            outside = bound + side * max(1e-9, abs(bound) * 1e-9)
            if math.isfinite(outside) and outside != bound:
                _refused(p, outside)


def _refused(p: Param, value: float) -> bool:
    with pytest.raises(ParameterError, match=rf"^parameter {p.name}: must be "):
        p.check(value)
    return True
