"""A replay's report and summary explain themselves (issue 20): a STALE mode's reason in the
summary, z / baseline sigma / thresholds per mode and the provenance in report.json, a duration
of 20.0 s written as 20.0, "no verdict" in modes.png, and the README's 30 s. Real command line on
a real synthetic bag (20 s: too short for a verdict) and the repository's bags."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from helpers import REPO, run_cli

BAGS = REPO / "bags"


@pytest.fixture(scope="module")
def short(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("explain")
    proc = run_cli("synth", "-o", d / "short", "--duration", "20", "--namespace", "axle_1")
    assert proc.returncode == 0, proc.stderr
    return d / "short"


def test_summary_names_the_method_and_why_a_mode_is_stale(short: Path, tmp_path: Path) -> None:
    proc = run_cli("replay", short, "-o", tmp_path / "out", "--no-plots")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == "status STALE (method frf)"
    assert sum("no verdict: averaging 20.0 of 30.0 s" in ln for ln in lines) == 2, proc.stdout
    text = (tmp_path / "out" / "report.json").read_text()
    assert '"duration_s": 20.0,' in text


def test_report_gives_the_numbers_of_each_verdict_and_its_provenance(tmp_path: Path) -> None:
    base = tmp_path / "c"
    assert run_cli("replay", BAGS / "commissioning", "-o", base, "--no-plots").returncode == 0
    proc = run_cli("replay", BAGS / "shifted", "-o", tmp_path / "s", "--no-plots", "--baseline",
                   base / "report.json", "--set", "monitor.warn_sigma=5.0")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rep: dict[str, Any] = json.loads((tmp_path / "s" / "report.json").read_text())
    m1 = rep["modes"][0]
    assert m1["status"] == "ERROR"
    combined = (m1["sigma_hz"] ** 2 + m1["baseline_sigma_hz"] ** 2) ** 0.5
    assert m1["z"] == pytest.approx(abs(m1["shift_hz"]) / combined, rel=1e-9)
    c1 = json.loads((base / "report.json").read_text())["modes"][0]
    assert m1["baseline_sigma_hz"] == c1["sigma_hz"]
    assert m1["thresholds"]["warn_sigma"] == 5.0
    assert m1["thresholds"]["error_sigma"] == 7.0
    assert m1["thresholds"]["warn_shift_percent"] == 0.2  # a measured baseline's floor
    assert m1["thresholds"]["error_shift_percent"] == 0.4
    assert 0.9 < m1["coherence"] <= 1.0
    assert rep["input"]["duration_s"] == 36.0
    prov = rep["provenance"]
    assert prov["bag"] == str((BAGS / "shifted").resolve())
    assert prov["baseline_file"] == str((base / "report.json").resolve())
    assert prov["parameter_file"].startswith("default: ")
    assert prov["overrides"] == ["monitor.warn_sigma=5.0"]
    from wheelset_monitor import __version__

    assert prov["package_version"] == __version__
    assert prov["ran_at_utc"].endswith("Z")
    assert prov["command"].startswith("wheelset-monitor replay ")
    # A z above warn_sigma that is OK against the model: the summary says why.
    proc = run_cli("replay", BAGS / "shifted", "-o", tmp_path / "m", "--no-plots")
    assert "below the 10 % floor of a model baseline" in proc.stdout, proc.stdout


def test_modes_png_shows_no_verdict(short: Path, tmp_path: Path, monkeypatch: Any) -> None:
    from wheelset_monitor.bag import plots
    from wheelset_monitor.bag.replay import replay_bag

    texts: list[str] = []
    save = plots._save

    def spy(fig: Any, path: Path) -> Path:  # the real figure, saved as before
        if path.name == "modes.png":
            for ax in fig.axes:
                leg = ax.get_legend()
                texts.extend(t.get_text() for t in (leg.get_texts() if leg else []))
                texts.extend(t.get_text() for t in ax.texts)
        return save(fig, path)

    monkeypatch.setattr(plots, "_save", spy)
    result = replay_bag(short, tmp_path / "out", plots=True)
    assert (tmp_path / "out" / "modes.png").is_file()
    assert texts.count("no verdict") == 2, texts
    assert sum(t.startswith("STALE: no verdict: averaging 20.0") for t in texts) == 2, texts
    assert result.report["status"] == "STALE"


def test_readme_says_a_run_needs_30_s() -> None:
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert "at least 30 s of data" in readme
