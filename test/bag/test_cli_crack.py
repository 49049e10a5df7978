"""The crack on the real command line: ``model --crack``, ``model --crack-map``, ``synth
--crack`` (forces or accelerations alone, at rest or at speed), ``replay --baseline`` writing
the diagnosis and diagnosis.png, and ``diagnose`` on that report; bad input exits 1."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wheelset_monitor import cli as cli_main
from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model.crack import CrackedAssumedModesModel, CrackedFiniteElementModel
from wheelset_monitor.model.fe import FiniteElementModel

SCRIPT = Path(sys.executable).parent / "wheelset-monitor"
WS = WheelsetParams()


def cli(*argv: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """The real command line, in a child process."""
    return subprocess.run(
        [str(SCRIPT), *argv], capture_output=True, text=True, timeout=300, cwd=cwd, check=False
    )


def inproc(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    """The same entry point in this process (exit status, stdout, stderr)."""
    status = cli_main.main(list(argv))
    out = capsys.readouterr()
    return status, out.out, out.err


def test_model_crack_json_and_crack_map(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    res = cli("model", "--crack", "0.4:0.2", "--crack", "1.6:0.1", "--json")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert set(doc) >= {"natural_frequencies_hz", "receptance", "intact_natural_frequencies_hz",
                        "shift_percent"}  # fmt: skip
    model = CrackedAssumedModesModel(WS, None, [(0.4, 0.2), (1.6, 0.1)])
    assert np.allclose(doc["natural_frequencies_hz"], model.natural_frequencies_hz[:2], atol=1e-3)
    assert all(s < 0 for s in doc["shift_percent"])
    png = tmp_path / "map.png"
    res = cli("model", "--crack-map", "--json", "--plot", str(png))
    assert res.returncode == 0, res.stderr
    cmap = json.loads(res.stdout)["crack_map"]
    assert png.stat().st_size > 10_000
    assert cmap["depths"] == [0.1, 0.2, 0.3]
    x = np.array(cmap["positions_m"])
    curves = {(c["mode"], c["depth_ratio"]): np.array(c["shift_percent"]) for c in cmap["curves"]}
    mid = int(np.argmin(np.abs(x - WS.axle_length / 2)))
    # mode_2 has a node of curvature at the centre; mode_1 loses most there
    assert abs(curves["mode_2", 0.2][mid]) < 0.05 * abs(curves["mode_1", 0.2][mid])
    assert np.all(curves["mode_1", 0.3] <= curves["mode_1", 0.1] + 1e-9)
    status, text, _ = inproc(capsys, "model", "--crack-map")
    assert status == 0
    assert "mode_1 0.1" in text


def test_bad_cracks_exit_1_with_one_error_line(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    res = cli("synth", "-o", str(tmp_path / "never"), "--crack", "x:y")
    assert res.returncode == 1
    assert res.stderr.startswith("error: --crack 'x:y'")
    assert not (tmp_path / "never").exists()
    for argv in (
        ("model", "--crack", "0.4"),
        ("model", "--crack", "5:0.2"),
        ("model", "--crack", "0.4:0.7", "--fe", "20"),
        ("model", "--crack", "0.4:0.2", "--fe", "20", "--timoshenko"),
        ("model", "--crack-map", "--crack", "0.4:0.2"),
    ):
        status, _, err = inproc(capsys, *argv)
        assert status == 1, (argv, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1, lines
        assert lines[0].startswith("error:")
        assert "--crack" in lines[0]


def test_synth_crack_with_accelerations_alone_at_speed(tmp_path: Path) -> None:
    res = cli("synth", "-o", str(tmp_path / "b"), "--crack", "0.7:0.25", "--fe", "30",
              "--duration", "1", "--no-forces", "--speed", "27.78")  # fmt: skip
    assert res.returncode == 0, res.stderr
    found = re.search(r"elastic modes ([\d.]+), ([\d.]+) at rest", res.stderr)
    assert found is not None, res.stderr
    got = [float(v) for v in found.groups()]
    want = CrackedFiniteElementModel(WS, None, 30, [(0.7, 0.25)]).natural_frequencies_hz[:2]
    assert np.allclose(got, want, atol=2e-3)
    assert "at speed" in res.stderr


def test_replay_with_baseline_writes_the_diagnosis_and_diagnose_prints_it(  # type: ignore[no-untyped-def]
    tmp_path: Path, capsys
) -> None:
    f0 = FiniteElementModel(WS, elements=30).natural_frequencies_hz[:2]
    base = tmp_path / "commissioning.json"
    base.write_text(json.dumps({"modes": [
        {"name": "mode_1", "frequency_hz": f0[0], "sigma_hz": 0.017, "method": "frf"},
        {"name": "mode_2", "frequency_hz": f0[1], "sigma_hz": 0.019, "method": "frf"},
    ]}))  # fmt: skip
    bag = tmp_path / "cracked"
    res = cli("synth", "-o", str(bag), "--fe", "30", "--crack", "1.06:0.22", "--duration", "35",
              "--seed", "4")  # fmt: skip
    assert res.returncode == 0, res.stderr
    out = tmp_path / "out"
    # a WARN floor other than the default: diagnose must take the run's rule from the report
    res = cli("replay", str(bag), "-o", str(out), "--baseline", str(base), "--quiet",
              "--set", "monitor.min_shift_percent=0.25")  # fmt: skip
    assert res.returncode == 0, res.stderr
    report = json.loads((out / "report.json").read_text())
    diag = report["diagnosis"]
    assert [m["baseline_sigma_hz"] for m in report["modes"][:2]] == [0.017, 0.019]
    assert diag["verdict"] == "crack", diag["reason"]
    first = diag["candidates"][0]
    lo, hi = first["position_interval_m"]
    assert lo <= 1.06 <= hi, first
    assert first["depth_interval"][0] - 0.01 <= 0.22 <= first["depth_interval"][1] + 0.01
    assert "inspect" in diag["reason"]
    assert len(diag["detectable_depth_ratio"]["position_m"]) == len(
        diag["detectable_depth_ratio"]["depth_ratio"]
    )
    assert (out / "diagnosis.png").stat().st_size > 10_000
    res = cli("diagnose", str(out / "report.json"), "--json")
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""
    # the report's own baselines (baseline_hz, baseline_sigma_hz) and thresholds: the replay's
    # diagnosis exactly, intervals and smallest detectable depths included
    assert json.loads(res.stdout) == diag
    # with the default WARN floor the smallest detectable depths differ: the rule mattered
    default_rule = json.loads(json.dumps(report))
    for m in default_rule["modes"]:
        m.pop("thresholds")
    (tmp_path / "default_rule.json").write_text(json.dumps(default_rule))
    status, text, _ = inproc(capsys, "diagnose", str(tmp_path / "default_rule.json"), "--json")
    assert status == 0
    other = json.loads(text)
    assert other["candidates"] == diag["candidates"]
    assert other["detectable_depth_ratio"] != diag["detectable_depth_ratio"]
    # a report without baseline_sigma_hz (older): exact baselines, narrower intervals, a warning
    older = json.loads(json.dumps(report))
    for m in older["modes"]:
        m.pop("baseline_sigma_hz")
    (tmp_path / "older.json").write_text(json.dumps(older))
    status, text, err = inproc(capsys, "diagnose", str(tmp_path / "older.json"), "--json")
    assert status == 0
    assert err.startswith("warning:")
    assert "baseline_sigma_hz" in err
    assert "--baseline" in err
    narrow = json.loads(text)["candidates"][0]
    assert np.ptp(narrow["depth_interval"]) < np.ptp(first["depth_interval"])
    status, text, _ = inproc(capsys, "diagnose", str(out / "report.json"), "--baseline", str(base))
    assert status == 0
    assert text.startswith("verdict: crack")
    status, text, _ = inproc(
        capsys, "diagnose", str(out / "report.json"), "--baseline", str(base), "--json"
    )
    assert json.loads(text) == diag  # the replay's sigmas are the baseline file's
    # a report against the model's baselines: no diagnosis, and diagnose says why
    model_only = tmp_path / "model_only.json"
    for m in report["modes"]:
        m["baseline_source"] = "model"
    model_only.write_text(json.dumps(report))
    res = cli("diagnose", str(model_only))
    assert res.returncode == 1
    assert res.stderr.startswith("error:")
    assert "--baseline" in res.stderr
    res = cli("diagnose", str(tmp_path / "missing.json"))
    assert res.returncode == 1
    assert res.stderr.startswith("error:")
