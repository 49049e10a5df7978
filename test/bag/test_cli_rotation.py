"""``wheelset-monitor model --speed / --campbell``: the whirls in the table, JSON and plot."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from wheelset_monitor import cli


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    assert cli.main(["model", "--json", *argv]) == 0
    out: dict[str, Any] = json.loads(capsys.readouterr().out)
    return out


def test_speed_lists_both_whirls(capsys: pytest.CaptureFixture[str]) -> None:
    rep = run_json(capsys, "--converged", "--speed", str(100 / 3.6))
    nf = rep["natural_frequencies_hz"]
    assert nf == sorted(nf)
    assert nf == pytest.approx([84.76, 90.01, 175.12, 180.60], abs=0.01)
    rot = rep["rotation"]
    assert rot["spin_rad_s"] == pytest.approx(100 / 3.6 / 0.625, rel=1e-4)
    assert [m["name"] for m in rot["modes"]] == ["mode_1", "mode_2"]
    assert rot["modes"][0]["at_rest_hz"] == pytest.approx(87.35, abs=0.01)


def test_speed_zero_is_the_at_rest_list(capsys: pytest.CaptureFixture[str]) -> None:
    at_rest = run_json(capsys)["natural_frequencies_hz"]
    assert run_json(capsys, "--speed", "0")["natural_frequencies_hz"] == at_rest


def test_campbell_table_and_plot(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    png = tmp_path / "campbell.png"
    assert cli.main(["model", "--campbell", "80", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "Campbell diagram" in out
    assert png.stat().st_size > 10_000
    rep = run_json(capsys, "--campbell", "80")
    camp = rep["campbell"]
    assert camp["speeds_mps"][0] == 0.0
    assert camp["speeds_mps"][-1] == pytest.approx(80.0)
    m1 = camp["modes"][0]
    assert m1["backward_hz"][0] == m1["forward_hz"][0]
    assert m1["forward_hz"][-1] - m1["backward_hz"][-1] > 10.0  # 4-DOF model: 15 Hz at 80 m/s


@pytest.mark.parametrize(
    ("argv", "what"),
    [(["--speed", "-3"], "--speed"), (["--campbell", "0"], "--campbell"),
     (["--speed", "nan"], "--speed")],
)  # fmt: skip
def test_bad_speed_exits_1_with_one_line(
    capsys: pytest.CaptureFixture[str], argv: list[str], what: str
) -> None:
    assert cli.main(["model", *argv]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith(f"error: {what}")
