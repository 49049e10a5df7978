"""``wheelset-monitor health`` on the real command line: a CSV and a fleet table in, the files
of the contract out; bad input gives one ``error:`` line; ``fleet``'s hook."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers import assert_clean_error, run_cli

from wheelset_monitor.fleet.table import COLUMNS, write_parquet
from wheelset_monitor.health.output import fleet_health
from wheelset_monitor.health.simulate import simulate_fleet, write_csv


@pytest.fixture(scope="module")
def history(tmp_path_factory: pytest.TempPathFactory) -> Path:
    series, _ = simulate_fleet(n_axles=6, days=200, seed=41, crack_fraction=0.5)
    path = tmp_path_factory.mktemp("health") / "history.csv"
    write_csv(path, series)
    return path


def test_csv_to_advisories_parquet_and_html(history: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = run_cli("health", history, "-o", out, "--html")
    assert proc.returncode == 0, proc.stderr
    assert "health: 6 axles" in proc.stdout
    doc = json.loads((out / "advisories.json").read_text())
    assert doc["format"] == "wheelset_monitor.health"
    assert len(doc["axles"]) == 6
    for ax in doc["axles"]:
        assert set(ax) >= {"axle", "health_index", "advisory", "since", "evidence", "modes"}
        for m in ax["modes"]:
            assert set(m) >= {"mode", "trend_hz_per_day", "trend_interval", "days_to_error",
                              "days_to_error_interval"}  # fmt: skip
    flagged = [ax for ax in doc["axles"] if ax["advisory"] != "NONE"]
    assert flagged, "the simulated cracks raised nothing"
    for ax in flagged:
        assert f"{ax['advisory']:<8} {ax['axle']}:" in proc.stdout
    table = pq.read_table(out / "health.parquet")
    n_csv = sum(1 for _ in history.open()) - 1
    assert table.num_rows == n_csv
    names = set(table.column_names)
    assert names >= {"axle", "mode", "start_time", "residual_hz", "z", "cusum",
                     "inspect_threshold", "advisory", "days_to_error"}  # fmt: skip
    html = (out / "report.html").read_text()
    assert "<svg" in html
    assert "http://" not in html
    assert "https://" not in html
    assert "<script" not in html


def test_fleet_table_gives_the_same_advisories(history: Path, tmp_path: Path) -> None:
    """The CSV's rows as fleet's results.parquet (its schema): the same assessment."""
    import csv

    rows = []
    with history.open() as fh:
        for r in csv.DictReader(fh):
            from datetime import datetime

            t = datetime.fromisoformat(r["start_time"].replace("Z", "+00:00")).timestamp()
            row = dict.fromkeys(COLUMNS)
            row.update({
                "bag": f"bag-{t:.0f}", "axle": r["axle"], "mode": r["mode"], "start_time_s": t,
                "frequency_hz": float(r["frequency_hz"]) if r["frequency_hz"] else None,
                "sigma_hz": float(r["sigma_hz"]) if r["sigma_hz"] else None,
                "temperature_c": float(r["temperature_c"]), "speed_mps": float(r["speed_mps"]),
                "commissioning": r["commissioning"] == "true",
                "status": "STALE" if r["status"] == "STALE" else "OK", "method": "frf",
            })  # fmt: skip
            rows.append(row)
    rows.append({**dict.fromkeys(COLUMNS), "bag": "broken", "status": "FAILED", "error": "x"})
    fleet_out = tmp_path / "fleet"
    fleet_out.mkdir()
    write_parquet(fleet_out / "results.parquet", rows)
    assert fleet_health(fleet_out, html=False) is None
    via_fleet = json.loads((fleet_out / "advisories.json").read_text())
    out = tmp_path / "csv"
    assert run_cli("health", history, "-o", out).returncode == 0
    via_csv = json.loads((out / "advisories.json").read_text())
    key = [(a["axle"], a["advisory"], a["since"], a["health_index"]) for a in via_csv["axles"]]
    assert key == [(a["axle"], a["advisory"], a["since"], a["health_index"])
                   for a in via_fleet["axles"]]  # fmt: skip
    # and a fleet's OUT directory is a TABLE too
    out2 = tmp_path / "dir"
    assert run_cli("health", fleet_out, "-o", out2).returncode == 0
    assert json.loads((out2 / "advisories.json").read_text())["axles"][0]["axle"] == key[0][0]


def test_fleet_hook_notes_an_empty_table(tmp_path: Path) -> None:
    write_parquet(tmp_path / "results.parquet", [])
    note = fleet_health(tmp_path, html=False)
    assert note is not None
    assert "nothing assessed" in note


def test_minimal_csv_without_conditions(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    lines = ["axle,mode,start_time,frequency_hz,sigma_hz"]
    for i in range(120):
        f = 191.3 + rng.normal(0, 0.05) - (0.004 * max(i - 60, 0))
        lines.append(f"A7,mode_2,{1.7e9 + i * 43200:.0f},{f:.5f},0.05")
    p = tmp_path / "min.csv"
    p.write_text("\n".join(lines) + "\n")
    proc = run_cli("health", p, "-o", tmp_path / "o")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "o" / "advisories.json").read_text())
    ax = doc["axles"][0]
    assert ax["advisory"] in ("INSPECT", "URGENT")
    assert ax["modes"][0]["compensation"]["temperature"] is False
    assert ax["modes"][0]["commissioning_runs"] == 20
    assert math.isfinite(ax["modes"][0]["trend_hz_per_day"])


@pytest.mark.parametrize(
    ("text", "needles"),
    [
        ("axle,mode,start_time,sigma_hz\nA,mode_1,0,0.1\n", ["missing column", "frequency_hz"]),
        ("axle,mode,start_time,frequency_hz,sigma_hz\nA,mode_1,0,89.x,0.1\n",
         ["'frequency_hz'", "row 2", "89.x"]),
        ("axle,mode,start_time,frequency_hz,sigma_hz\nA,mode_1,yesterday,89,0.1\n",
         ["'start_time'", "row 2", "yesterday"]),
        ("axle,mode,start_time,frequency_hz,sigma_hz\nA,mode_1,0,89\n", ["row 2", "4 fields"]),
        ("", ["empty file"]),
    ],
)  # fmt: skip
def test_bad_tables_one_error_line(tmp_path: Path, text: str, needles: list[str]) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    assert_clean_error(run_cli("health", p, "-o", tmp_path / "o"), str(p), *needles)


def test_missing_table_and_bad_option(tmp_path: Path) -> None:
    assert_clean_error(run_cli("health", tmp_path / "nope.csv", "-o", tmp_path / "o"),
                       "nope.csv", "no such file")  # fmt: skip
    p = tmp_path / "t.csv"
    p.write_text("axle,mode,start_time,frequency_hz,sigma_hz\nA,mode_1,0,89,0.1\n")
    assert_clean_error(
        run_cli("health", p, "-o", tmp_path / "o", "--runs-per-day", "0"), "runs_per_day", "0"
    )
