"""The fleet's pieces without a cluster: commissioning baselines against closed forms, the
precedence of the parameter layers, the expansion of inputs, the content hash."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest

from wheelset_monitor.config.params import apply_overrides, default_config_path
from wheelset_monitor.errors import ParameterError
from wheelset_monitor.fleet.baseline import commissioning_baseline
from wheelset_monitor.fleet.inputs import ParameterLayers, content_hash, expand_inputs


def _report(f1: float, s1: float, f2: float, s2: float) -> dict[str, object]:
    return {
        "modes": [
            {"name": "mode_1", "frequency_hz": f1, "sigma_hz": s1},
            {"name": "mode_2", "frequency_hz": f2, "sigma_hz": s2},
        ]
    }


def test_commissioning_weighted_mean_and_birge_ratio() -> None:
    # mode_1: consistent runs (scatter below the sigmas): inverse-variance mean, its standard
    # error, no scaling. mode_2: runs 10 sigma apart: the error is scaled by the Birge ratio.
    reps = [_report(90.0, 0.02, 191.0, 0.01), _report(90.01, 0.04, 191.2, 0.01)]
    doc = commissioning_baseline(reps, ["a", "b"], ["mode_1", "mode_2"])
    m1, m2 = doc["modes"]
    w = [1 / 0.02**2, 1 / 0.04**2]
    mean = (w[0] * 90.0 + w[1] * 90.01) / sum(w)
    assert m1["frequency_hz"] == pytest.approx(mean, rel=1e-14)
    chi2 = w[0] * (90.0 - mean) ** 2 + w[1] * (90.01 - mean) ** 2
    assert chi2 < 1.0
    assert m1["sigma_hz"] == pytest.approx(1 / math.sqrt(sum(w)), rel=1e-12)
    assert m1["birge_ratio"] == 1.0
    # equal sigmas: mean 191.1, chi2 = 2 (0.1/0.01)^2 = 200, dof 1
    assert m2["frequency_hz"] == pytest.approx(191.1, rel=1e-14)
    assert m2["birge_ratio"] == pytest.approx(math.sqrt(200.0), rel=1e-9)
    assert m2["sigma_hz"] == pytest.approx(0.01 / math.sqrt(2) * math.sqrt(200.0), rel=1e-9)
    assert doc["runs"] == ["a", "b"]


def test_commissioning_skips_runs_without_estimate() -> None:
    reps: list[Mapping[str, Any]] = [
        _report(90.0, 0.02, 191.0, 0.01),
        {"modes": [{"name": "mode_1", "frequency_hz": None, "sigma_hz": None}]},
    ]
    doc = commissioning_baseline(reps, ["a", "b"], ["mode_1", "mode_2"])
    assert [m["runs"] for m in doc["modes"]] == [1, 1]
    assert doc["modes"][0]["sigma_hz"] == 0.02
    assert commissioning_baseline([], [], ["mode_1"])["modes"] == []


def _yaml(path: Path, body: str) -> str:
    path.write_text("/**:\n  ros__parameters:\n" + body, encoding="utf-8")
    return str(path)


def _final(layers: ParameterLayers, ns: str) -> dict[str, object]:
    ax = layers.for_axle(ns)
    base = str(default_config_path()) if ax.params_file is None else ax.params_file
    from wheelset_monitor.config.params import load_parameter_file

    return apply_overrides(load_parameter_file(base, "frf_monitor"), list(ax.overrides))


def test_parameter_layers_precedence(tmp_path: Path) -> None:
    ns_file = _yaml(
        tmp_path / "ns.yaml",
        "    wheelset:\n      id: LOCO7-A1\n      wheel_mass: 510.0\n"
        "    monitor:\n      warn_sigma: 4.0\n      error_sigma: 8.0\n",
    )
    id_file = _yaml(tmp_path / "id.yaml", "    wheelset:\n      wheel_mass: 520.0\n")
    layers = ParameterLayers.from_args(
        None,
        ["monitor.warn_sigma=5.0"],
        [f"/axle_1={ns_file}", f"LOCO7-A1={id_file}"],
        ["/axle_1:monitor.error_sigma=9.0"],
    )
    a1 = _final(layers, "/axle_1")
    assert a1["wheelset.id"] == "LOCO7-A1"
    assert a1["wheelset.wheel_mass"] == 520.0  # the id's file over the namespace's
    assert a1["monitor.warn_sigma"] == 5.0  # --set over the files
    assert a1["monitor.error_sigma"] == 9.0  # --axle-set over --set and files
    assert layers.for_axle("/axle_1").wheelset_id == "LOCO7-A1"
    a2 = _final(layers, "/axle_2")  # no per-axle layer
    assert a2["wheelset.wheel_mass"] == 500.0
    assert a2["monitor.warn_sigma"] == 5.0
    assert layers.for_axle("/axle_1").digest != layers.for_axle("/axle_2").digest


def test_parameter_layers_refuse_bad_items(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="--axle-params 'x'"):
        ParameterLayers.from_args(None, [], ["x"], [])
    with pytest.raises(ParameterError, match="no such file"):
        ParameterLayers.from_args(None, [], [f"/axle_1={tmp_path / 'none.yaml'}"], [])
    with pytest.raises(ParameterError, match="--axle-set"):
        ParameterLayers.from_args(None, [], [], ["/axle_1"])
    two = tmp_path / "two.yaml"
    two.write_text(
        "/**:\n  ros__parameters: {}\n"
        "deflection:\n  ros__parameters:\n    sample_rate_hz: 1000.0\n"
        "frf_monitor:\n  ros__parameters:\n    sample_rate_hz: 2000.0\n",
        encoding="utf-8",
    )
    layers = ParameterLayers.from_args(None, [], [f"/axle_1={two}"], [])
    with pytest.raises(ParameterError, match="sample_rate_hz differs"):
        layers.for_axle("/axle_1")


def test_expand_inputs_and_content_hash(tmp_path: Path) -> None:
    for name in ("a", "b"):
        (tmp_path / "fleet" / name).mkdir(parents=True)
        (tmp_path / "fleet" / name / "metadata.yaml").write_text(f"bag {name}\n")
        (tmp_path / "fleet" / name / f"{name}.db3").write_bytes(b"x" * 10)
    (tmp_path / "fleet" / "c.mcap").write_bytes(b"mcap")
    (tmp_path / "empty").mkdir()
    found = expand_inputs(
        [
            str(tmp_path / "fleet"),
            str(tmp_path / "fleet" / "a"),
            str(tmp_path / "nope*"),
            str(tmp_path / "empty"),
        ]
    )
    good = [b.path.name for b in found if b.error is None]
    assert good == ["a", "b", "c.mcap"]  # a once; the bag's own .db3 is no bag of its own
    errors = [b.error or "" for b in found if b.error is not None]
    assert any("no file or directory matches" in e for e in errors)
    assert any("no bag in this directory" in e for e in errors)
    # the hash is of the content: a copy elsewhere has the same, a changed byte another
    a, b = tmp_path / "fleet" / "a", tmp_path / "copy"
    import shutil

    shutil.copytree(a, b)
    assert content_hash(a.resolve()) == content_hash(b.resolve())
    (b / "a.db3").write_bytes(b"x" * 9 + b"y")
    assert content_hash(a.resolve()) != content_hash(b.resolve())


def _treport(path: Path, f1: float, f2: float, temp: float) -> Path:
    modes = [
        {"name": n, "frequency_hz": f, "sigma_hz": 0.02, "temperature_c": temp, "method": "frf"}
        for n, f in (("mode_1", f1), ("mode_2", f2))
    ]
    path.write_text(json.dumps({"wheelset": {"id": "W1"}, "modes": modes}), encoding="utf-8")
    return path


def test_commissioning_with_temperatures_is_compensated(tmp_path: Path) -> None:
    """Two or more commissioning runs that recorded the temperature: the compensated baseline
    of wheelset-monitor baseline; the baseline sigma of a run is its prediction sigma there."""
    from wheelset_monitor.fleet.baseline import (
        compensated_commissioning,
        is_compensated,
        mode_sigmas,
    )
    from wheelset_monitor.monitor.baseline import CompensatedBaseline

    # frequencies falling 0.013 %/K, as steel's E(T) makes them
    paths = [
        _treport(
            tmp_path / f"r{i}.json",
            89.5 * (1 - 1.3e-4 * (t - 20)),
            191.3 * (1 - 1.3e-4 * (t - 20)),
            t,
        )
        for i, t in enumerate((0.0, 20.0, 30.0))
    ]
    doc = compensated_commissioning(paths, ["a", "b", "c"])
    assert doc is not None
    assert doc["runs"] == ["a", "b", "c"]
    text = json.dumps(doc)
    assert is_compensated(text)
    cb = CompensatedBaseline.from_dict(doc)
    assert cb.expected("mode_1", 20.0).value == pytest.approx(89.5, abs=0.01)
    run = {"modes": [{"name": "mode_1", "temperature_c": -5.0}, {"name": "mode_2"}]}
    sig = mode_sigmas(text, run)
    assert sig["mode_1"] == cb.expected("mode_1", -5.0).sigma
    assert sig["mode_2"] == cb.expected("mode_2", None).sigma
    # one run, or a run without a temperature: no compensated baseline
    assert compensated_commissioning(paths[:1], ["a"]) is None
    bare = tmp_path / "bare.json"
    bare.write_text(
        json.dumps(
            {
                "wheelset": {"id": "W1"},
                "modes": [
                    {"name": n, "frequency_hz": 90.0, "sigma_hz": 0.02}
                    for n in ("mode_1", "mode_2")
                ],
            }
        ),
        encoding="utf-8",
    )
    assert compensated_commissioning([paths[0], bare], ["a", "x"]) is None


def test_baseline_file_per_wheelset_id(tmp_path: Path) -> None:
    from wheelset_monitor.fleet.baseline import baseline_file_for

    one = _treport(tmp_path / "one.json", 90.0, 191.0, 20.0)
    assert baseline_file_for(one, "any") == (one, None)
    d = tmp_path / "dir"
    d.mkdir()
    mine = _treport(d / "LOCO7-A1.json", 90.0, 191.0, 20.0)
    assert baseline_file_for(d, "LOCO7-A1") == (mine, None)
    path, note = baseline_file_for(d, "LOCO7-A2")
    assert path is None
    assert note is not None
    assert "LOCO7-A2.json" in note
    assert baseline_file_for(None, "x") == (None, None)
