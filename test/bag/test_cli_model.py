"""``wheelset-monitor model``: JSON and table output, options, plots and bad input."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import missing_fixture

from wheelset_monitor import cli

SCRIPT = Path(sys.executable).parent / "wheelset-monitor"


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    assert cli.main(["model", "--json", *argv]) == 0
    out = capsys.readouterr().out
    report: dict[str, Any] = json.loads(out)
    return report


def lists(report: dict[str, Any], load: str, wheel: str) -> tuple[list[float], list[float]]:
    entry = report["receptance"][load][wheel]
    return entry["resonances_hz"], entry["antiresonances_hz"]


def test_json_on_the_papers_config_gives_the_four_dof_column(
    capsys: pytest.CaptureFixture[str],
) -> None:
    rep = run_json(capsys)
    assert set(rep) >= {"natural_frequencies_hz", "receptance"}
    assert set(rep["receptance"]) == {"symmetric", "antisymmetric"}
    for load in ("symmetric", "antisymmetric"):
        assert set(rep["receptance"][load]) == {"left", "right"}
        for wheel in ("left", "right"):
            assert set(rep["receptance"][load][wheel]) == {"resonances_hz", "antiresonances_hz"}
    np.testing.assert_allclose(rep["natural_frequencies_hz"], [89.53, 191.33], atol=0.005)
    res, anti = lists(rep, "symmetric", "left")
    np.testing.assert_allclose(res, [89.53, 191.33], atol=0.005)
    np.testing.assert_allclose(anti, [85.46, 193.29], atol=0.005)
    res, anti = lists(rep, "antisymmetric", "left")
    np.testing.assert_allclose(res, [89.53, 191.33], atol=0.005)
    np.testing.assert_allclose(anti, [89.35, 186.93], atol=0.005)
    # physics.md: the right wheel's antiresonances.
    np.testing.assert_allclose(lists(rep, "symmetric", "right")[1], [86.65, 187.67], atol=0.005)
    np.testing.assert_allclose(
        lists(rep, "antisymmetric", "right")[1], [89.67, 183.04], atol=0.005
    )
    assert rep["model"]["kind"] == "assumed-modes"
    assert rep["model"]["elastic_modes"] == 2
    assert rep["band_hz"] == [10.0, 300.0]


def test_set_gear_position_gives_the_centred_case(capsys: pytest.CaptureFixture[str]) -> None:
    rep = run_json(capsys, "--set", "wheelset.gear_position=1.055")
    res, anti = lists(rep, "symmetric", "left")
    np.testing.assert_allclose(res, [82.92], atol=0.005)
    np.testing.assert_allclose(anti, [76.63], atol=0.005)
    # Decoupled: the antisymmetric load excites only the antisymmetric mode.
    res, _ = lists(rep, "antisymmetric", "left")
    np.testing.assert_allclose(res, [192.07], atol=0.005)
    np.testing.assert_allclose(rep["natural_frequencies_hz"], [82.92, 192.07], atol=0.005)


def test_no_gear_by_overrides(capsys: pytest.CaptureFixture[str]) -> None:
    rep = run_json(capsys, "--set", "wheelset.gear_mass=0", "--set", "wheelset.gear_inertia=0")
    res, anti = lists(rep, "symmetric", "left")
    np.testing.assert_allclose(res, [95.51], atol=0.005)
    np.testing.assert_allclose(anti, [93.97], atol=0.005)
    res, anti = lists(rep, "antisymmetric", "left")
    np.testing.assert_allclose(res, [204.67], atol=0.005)
    np.testing.assert_allclose(anti, [192.50], atol=0.005)


@pytest.mark.parametrize("option", [["--fe", "200"], ["--converged"]])
def test_fe_gives_the_fe_column(capsys: pytest.CaptureFixture[str], option: list[str]) -> None:
    # Against the exact transfer-matrix solution (model/exact.py), not numbers this code printed:
    # 200 elements are within 1e-6 Hz of it; the report rounds to 1e-4 Hz.
    from wheelset_monitor.config.params import WheelsetParams
    from wheelset_monitor.model.exact import ExactBeamModel

    ws = WheelsetParams()
    exact = ExactBeamModel(ws)
    rep = run_json(capsys, *option)
    np.testing.assert_allclose(
        rep["natural_frequencies_hz"], exact.natural_frequencies_hz(300.0), atol=2e-4
    )
    for load in ("symmetric", "antisymmetric"):
        for wheel, x in (("left", ws.left_wheel_x), ("right", ws.right_wheel_x)):
            res, anti = exact.resonances(x, load, 10.0, 300.0)
            np.testing.assert_allclose(lists(rep, load, wheel)[0], res, atol=2e-4)
            np.testing.assert_allclose(lists(rep, load, wheel)[1], anti, atol=2e-4)
    assert rep["model"] == {"kind": "finite-element", "elements": 200, "beam": "euler-bernoulli"}


def test_timoshenko_option(capsys: pytest.CaptureFixture[str]) -> None:
    eb = run_json(capsys, "--converged")["natural_frequencies_hz"]
    tim = run_json(capsys, "--converged", "--timoshenko")
    drop = np.subtract(eb, tim["natural_frequencies_hz"])
    assert 0.25 < drop[0] < 0.35
    assert 3.2 < drop[1] < 3.6
    assert tim["model"]["beam"] == "timoshenko"


def test_elastic_modes_option(capsys: pytest.CaptureFixture[str]) -> None:
    rep = run_json(capsys, "--elastic-modes", "32")
    np.testing.assert_allclose(rep["natural_frequencies_hz"], [87.53, 179.52], atol=0.006)
    assert rep["model"]["elastic_modes"] == 32


def test_band_limits_the_output(capsys: pytest.CaptureFixture[str]) -> None:
    rep = run_json(capsys, "--fmin", "50", "--fmax", "150")
    np.testing.assert_allclose(rep["natural_frequencies_hz"], [89.53], atol=0.005)
    res, anti = lists(rep, "symmetric", "left")
    np.testing.assert_allclose(res, [89.53], atol=0.005)
    np.testing.assert_allclose(anti, [85.46], atol=0.005)
    assert rep["band_hz"] == [50.0, 150.0]


def test_params_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    p = tmp_path / "axle.yaml"
    p.write_text(
        "/**:\n  ros__parameters:\n    wheelset:\n      gear_mass: 0.0\n      gear_inertia: 0.0\n"
        "      youngs_modulus: 2.1e11\n",
        encoding="utf-8",
    )
    rep = run_json(capsys, "--params", str(p))
    np.testing.assert_allclose(lists(rep, "symmetric", "left")[0], [95.51], atol=0.005)
    # --set beats the file.
    rep = run_json(capsys, "--params", str(p), "--set", "wheelset.gear_mass=350.0")
    assert len(lists(rep, "symmetric", "left")[0]) == 2


def test_missing_default_config_falls_back_to_the_built_in_defaults(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import wheelset_monitor.config.params as params_mod

    monkeypatch.setattr(params_mod, "default_config_path", lambda: tmp_path / "absent.yaml")
    rep = run_json(capsys)
    np.testing.assert_allclose(rep["natural_frequencies_hz"], [89.53, 191.33], atol=0.005)


def test_table_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["model"]) == 0
    out = capsys.readouterr().out
    assert "natural frequencies" in out
    assert "89.53, 191.33" in out
    lines = [ln for ln in out.splitlines() if ln.startswith(("symmetric", "antisymmetric"))]
    assert len(lines) == 4
    assert "85.46, 193.29" in lines[0]
    assert "86.65, 187.67" in lines[1]
    assert "89.35, 186.93" in lines[2]
    assert "the paper's model" in out


def test_plot_writes_a_png(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "receptance.png"
    assert cli.main(["model", "--fe", "60", "--plot", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 50_000  # six panels of curves, not an empty canvas
    import matplotlib.image

    img = matplotlib.image.imread(out)
    assert img.shape[0] > 800
    assert img.shape[1] > 800


def _error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ")
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (
            ["--set", "wheelset.axle_length=-2"],
            "wheelset.axle_length: must be >= 0.3 m (shorter than any rail axle), got -2",
        ),
        (["--set", "wheelset.gear_position=3"], "wheelset.gear_position: gear off the axle"),
        (["--set", "wheelset.wheel_position=1.2"], "wheelset.wheel_position: wheels overlap"),
        (["--set", "wheelset.density=heavy"], "wheelset.density: expected a number, got 'heavy'"),
        (["--set", "wheelset.gear_postion=1"], "wheelset.gear_postion: unknown"),
        (["--set", "model.elastic_modes=0"], "model.elastic_modes: expected an integer"),
        (["--set", "frf.window=hann"], "--set frf.window=hann: unknown parameter 'frf.window'"),
        (["--set", "gear_position"], "override 'gear_position': expected KEY=VALUE"),
        (["--elastic-modes", "0"], "model.elastic_modes: expected an integer in 1..200, got 0"),
        (["--fe", "0"], "fe elements: expected an integer in 1..2000, got 0"),
        (["--fe", "100000"], "fe elements: expected an integer in 1..2000, got 100000"),
        (["--fmin", "300", "--fmax", "10"], "--fmin/--fmax: need 0 <= fmin < fmax"),
        (["--fmin", "-5"], "--fmin/--fmax: need 0 <= fmin < fmax (finite), got -5.0"),
        (["--fmax", "nan"], "--fmin/--fmax: need 0 <= fmin < fmax (finite), got 10.0, nan"),
        (["--timoshenko"], "--timoshenko: needs the finite-element model"),
        (["--plot", "/nonexistent-dir/x.png"], "--plot /nonexistent-dir/x.png: directory"),
        (["--plot", "figure.pdf"], "--plot figure.pdf: expected a .png file name"),
    ],
)
def test_bad_input_one_error_line(
    capsys: pytest.CaptureFixture[str], argv: list[str], expected: str
) -> None:
    assert cli.main(["model", *argv]) == 1
    captured = capsys.readouterr()
    assert expected in _error_line(captured.err)
    assert captured.out == ""


def test_unreadable_params_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    missing = tmp_path / "missing.yaml"
    assert cli.main(["model", "--params", str(missing)]) == 1
    assert f"parameter file {missing}: cannot be read" in _error_line(capsys.readouterr().err)
    broken = tmp_path / "broken.yaml"
    broken.write_text("/**: [unclosed\n", encoding="utf-8")
    assert cli.main(["model", "--params", str(broken)]) == 1
    assert f"parameter file {broken}: not valid YAML" in _error_line(capsys.readouterr().err)
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00")
    assert cli.main(["model", "--params", str(binary)]) == 1
    assert f"parameter file {binary}: not UTF-8" in _error_line(capsys.readouterr().err)
    node_only = tmp_path / "node_only.yaml"
    node_only.write_text("frf_monitor:\n  ros__parameters: {}\n", encoding="utf-8")
    assert cli.main(["model", "--params", str(node_only)]) == 1
    assert "no section applies to every node" in _error_line(capsys.readouterr().err)


@pytest.mark.parametrize(
    "argv", [["--fe", "200", "--elastic-modes", "4"], ["--fe", "ten"], ["--bogus"]]
)
def test_bad_usage_exits_2(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["model", *argv])
    assert exc.value.code == 2
    assert "usage:" in capsys.readouterr().err


def _script() -> str:
    found = SCRIPT if SCRIPT.is_file() else shutil.which("wheelset-monitor")
    if not found:
        missing_fixture("the wheelset-monitor console script is not installed (pip install -e .)")
    return str(found)


def _run(*argv: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.run(
        [_script(), "model", *argv], capture_output=True, text=True, timeout=120, env=env
    )


def test_console_script_json() -> None:
    proc = _run("--json", "--set", "wheelset.gear_position=1.055")
    assert proc.returncode == 0, proc.stderr
    rep = json.loads(proc.stdout)
    np.testing.assert_allclose(
        rep["receptance"]["symmetric"]["left"]["resonances_hz"], [82.92], atol=0.005
    )


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (
            ["--set", "wheelset.axle_diameter=0"],
            "wheelset.axle_diameter: must be >= 0.01 m (thinner than any rail axle), got 0",
        ),
        (["--params", "/nonexistent/params.yaml"], "parameter file /nonexistent/params.yaml"),
        (["--fmin", "200", "--fmax", "100"], "--fmin/--fmax"),
    ],
)
def test_console_script_bad_input(argv: list[str], expected: str) -> None:
    proc = _run(*argv)
    assert proc.returncode == 1
    assert expected in _error_line(proc.stderr)
    assert proc.stdout == ""


def test_console_script_into_a_closed_pipe_is_no_traceback() -> None:
    # `wheelset-monitor model --json | head -3`: the reader goes away before the output ends.
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.Popen(
        [_script(), "model", "--json", "--fmax", "2000", "--elastic-modes", "40"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )
    assert proc.stdout is not None
    assert proc.stderr is not None
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert "Traceback" not in err
    assert "BrokenPipeError" not in err
    assert proc.returncode == 1


def test_fmax_beyond_the_assumed_modes_is_a_warning(capsys: pytest.CaptureFixture[str]) -> None:
    # The 2-mode model has no third mode: asked for resonances up to 600 Hz it would silently
    # list two, while the FE reference has a third at 396.4 Hz. One more assumed mode bounds
    # that missing mode from above (Rayleigh-Ritz): 496.5 Hz >= 396.4 Hz.
    rep = run_json(capsys, "--fmax", "600")
    above = rep["model"]["missing_mode_above_hz"]
    fe = run_json(capsys, "--fe", "40", "--fmax", "600")["natural_frequencies_hz"]
    assert len(fe) == 3
    assert fe[2] <= above < 600.0
    assert cli.main(["model", "--fmax", "600"]) == 0
    assert "warning: --fmax 600 Hz reaches beyond this model: it has no mode 3" in (
        capsys.readouterr().out
    )
    assert cli.main(["model"]) == 0  # the paper's band stays below it: no warning
    assert "warning" not in capsys.readouterr().out


def test_table_columns_stay_apart_with_many_resonances(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["model", "--fe", "40", "--fmax", "900"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("symmetric")]
    res, anti = re.split(r" {3,}", lines[0])[-2:]
    assert len(res.split(", ")) == 4
    assert anti.strip().startswith("83.6")
