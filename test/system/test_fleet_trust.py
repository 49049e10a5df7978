"""Fleet runs that a hostile or unlucky layout broke (issue 20), on the real command line with a
real Dask cluster and synthetic bags: two axles whose namespaces differ only by ``/`` vs ``_``
(``/loco_7/axle_1`` and ``/loco_7_axle_1``) keep their own commissioning baselines.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from helpers import run_cli

DURATION = "36"


def _synth(out: Path, ns: str, start: str, seed: str, *extra: str) -> Path:
    proc = run_cli("synth", "-o", out, "--duration", DURATION, "--namespace", ns,
                   "--start-time", start, "--seed", seed, *extra)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return out


def _rows(out: Path) -> list[dict[str, Any]]:
    from wheelset_monitor.fleet.table import read_parquet

    return read_parquet(out / "results.parquet")


@pytest.fixture(scope="module")
def look_alike(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Axle A healthy, axle B (namespace differs by one character) 1 % lower: two runs each."""
    d = tmp_path_factory.mktemp("fleet_look_alike") / "bags"
    _synth(d / "a_c", "loco_7/axle_1", "100", "1")
    _synth(d / "a_l", "loco_7/axle_1", "1000", "2")
    _synth(d / "b_c", "loco_7_axle_1", "100", "3", "--shift", "mode_1=-1%")
    _synth(d / "b_l", "loco_7_axle_1", "1000", "4", "--shift", "mode_1=-1%")
    return d


def test_look_alike_namespaces_keep_their_own_commissioning_baselines(
    look_alike: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    proc = run_cli("fleet", look_alike, "-o", out, "--commissioning", "1", "--workers", "1",
                   "--no-plots", timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    files = sorted(p.name for p in (out / "baselines").iterdir() if p.suffix == ".json")
    assert len(files) == 2, files
    later = [r for r in _rows(out) if not r["commissioning"]]
    assert {r["axle"] for r in later} == {"/loco_7/axle_1", "/loco_7_axle_1"}
    for r in later:
        assert r["status"] == "OK", (r["axle"], r["mode"], r["shift_percent"], r["baseline_hz"])
    base = {r["axle"]: r["baseline_hz"] for r in later if r["mode"] == "mode_1"}
    assert base["/loco_7_axle_1"] < 0.995 * base["/loco_7/axle_1"]  # each its own
    for f in files:
        json.loads((out / "baselines" / f).read_text())


def test_bags_of_the_same_start_are_told_apart_and_ordered_by_a_rule(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The repository's three bags start at the same stamp (100.0995 s): the commissioning run
    is chosen by bag path (``commissioning`` < ``later`` < ``shifted``) whatever their order on
    the command line, the summary names each row's bag and the tie, the trend plot spans
    minutes around 100 s (it spanned 1968-1972)."""
    from helpers import REPO

    bags = REPO / "bags"
    out = tmp_path / "out"
    proc = run_cli("fleet", bags / "shifted", bags / "later", bags / "commissioning", "-o", out,
                   "--commissioning", "1", "--workers", "1", timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    comm = {Path(r["bag"]).name for r in _rows(out) if r["commissioning"]}
    assert comm == {"commissioning"}
    shifted = [r for r in _rows(out) if Path(r["bag"]).name == "shifted"]
    assert {r["mode"]: r["status"] for r in shifted} == {"mode_1": "ERROR", "mode_2": "OK"}
    summary = (out / "summary.md").read_text()
    assert "| axle | wheelset id | bag |" in summary
    for name in ("bags/commissioning", "bags/later", "bags/shifted"):
        assert f"| {name} |" in summary, summary
    assert "start at the same data time" in summary
    assert "then bag path: commissioning" in summary

    from matplotlib.figure import Figure

    from wheelset_monitor.fleet.report import write_trends

    spans: list[float] = []
    save = Figure.savefig

    def spy(fig: Figure, *args: Any, **kw: Any) -> Any:  # the real figure, saved as before
        lo, hi = fig.axes[-1].get_xlim()
        spans.append((hi - lo) * 86400.0)  # matplotlib dates are days
        assert 0.0 <= lo * 86400.0 <= 200.0  # days since 1970: around the runs at 100 s
        return save(fig, *args, **kw)

    monkeypatch.setattr(Figure, "savefig", spy)
    assert len(write_trends(tmp_path / "trend", _rows(out))) == 1
    assert len(spans) == 1
    assert 60.0 <= spans[0] <= 600.0, spans
