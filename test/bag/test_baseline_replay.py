"""The compensated baseline end to end on the real command line (issue 12): ``synth
--temperature`` bags, ``replay`` reports with ``temperature_c``, ``baseline`` of two of them,
``replay --baseline BASELINE.json`` of a cold run with a 0.5 % drop of mode_1: ERROR against the
frequency expected at its temperature, the ratio too; a report of another wheelset refused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import assert_clean_error, run_cli


@pytest.fixture(scope="module")
def reports(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("baseline_replay")
    runs = {
        "c1": ("-10", "1", []),
        "c2": ("30", "2", []),
        "t": ("-20", "3", ["--shift", "mode_1=-0.5%"]),
    }
    for name, (temp, seed, extra) in runs.items():
        proc = run_cli("synth", "-o", d / name, "--duration", "30", "--temperature", temp,
                       "--seed", seed, "--namespace", "axle_1", *extra)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    for name in ("c1", "c2"):
        proc = run_cli("replay", d / name, "-o", d / f"r_{name}", "--no-plots", "--quiet")
        assert proc.returncode == 0, proc.stderr
    return d


def test_replay_reports_the_temperature(reports: Path) -> None:
    rep = json.loads((reports / "r_c1" / "report.json").read_text())
    assert rep["wheelset"]["id"] == "060EA-axle-1"
    for m in rep["modes"]:
        assert m["temperature_c"] == pytest.approx(-10.0)
    assert rep["input"]["conditions"]["temperature"] == {
        "topic": "/axle_1/temperature",
        "messages": 30,
    }


def test_baseline_then_compensated_replay(reports: Path) -> None:
    d = reports
    base = d / "base.json"
    proc = run_cli("baseline", d / "r_c1" / "report.json", d / "r_c2" / "report.json", "-o", base)
    assert proc.returncode == 0, proc.stderr
    assert "mode_1" in proc.stdout
    assert base.with_suffix(".png").is_file()
    proc = run_cli("replay", d / "t", "-o", d / "r_t", "--baseline", base)
    assert proc.returncode == 0, proc.stderr
    rep = json.loads((d / "r_t" / "report.json").read_text())
    modes = {m["name"]: m for m in rep["modes"]}
    assert rep["status"] == "ERROR"
    assert modes["mode_1"]["status"] == "ERROR"
    assert modes["mode_2"]["status"] == "OK"
    for m in modes.values():
        assert m["baseline_source"] == "compensated"
        assert m["temperature_c"] == pytest.approx(-20.0)
        assert "extrapolated 10.0 K below" in m["baseline_note"]
    assert modes["mode_1"]["shift_percent"] == pytest.approx(-0.5, abs=0.1)
    assert rep["ratio"]["status"] == "ERROR"
    assert (d / "r_t" / "modes.png").stat().st_size > 10_000
    # The mode statuses in the output bag carry the conditions too.
    from wheelset_monitor.bag.io import BagReader

    with BagReader(d / "r_t" / "bag") as r:
        last = None
        for _topic, _t, msg in r.messages(["/diagnostics"]):
            last = msg
    assert last is not None
    by = {s.name.split(": ")[-1]: {v.key: v.value for v in s.values} for s in last.status}
    assert float(by["mode_1"]["temperature_c"]) == pytest.approx(-20.0)
    assert "ratio" in by


def test_reports_of_two_wheelsets_refused(reports: Path, tmp_path: Path) -> None:
    doc = json.loads((reports / "r_c2" / "report.json").read_text())
    doc["wheelset"]["id"] = "060EA-axle-2"
    other = tmp_path / "other.json"
    other.write_text(json.dumps(doc))
    proc = run_cli("baseline", reports / "r_c1" / "report.json", other, "-o", tmp_path / "b.json")
    assert_clean_error(proc, "other.json", "060EA-axle-2")
