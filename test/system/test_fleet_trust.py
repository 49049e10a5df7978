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
