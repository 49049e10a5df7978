"""Compensated baselines (monitor.baseline, the ``baseline`` verb): the fit against known
truths and many seeds, the prior, refusals, predictions and extrapolation, condition
averaging, the ratio test, E(T) in the model."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_clean_error, run_cli

from wheelset_monitor.config.params import ModelParams, WheelsetParams, with_changes
from wheelset_monitor.errors import InputError
from wheelset_monitor.model import FiniteElementModel
from wheelset_monitor.model.simulate import youngs_modulus_at
from wheelset_monitor.monitor import DetectorConfig, ModeEstimate
from wheelset_monitor.monitor.baseline import (
    FREQUENCY_TEMPERATURE_COEFFICIENT,
    CommissioningReport,
    CompensatedBaseline,
    fit_baseline,
)
from wheelset_monitor.monitor.conditions import ConditionAverager, OperatingConditions
from wheelset_monitor.monitor.report import load_baseline, read_report
from wheelset_monitor.monitor.tracker import Baseline

F20 = (89.534, 191.331)
SIG = (0.015, 0.020)
C = FREQUENCY_TEMPERATURE_COEFFICIENT


def truth(f20: float, t: float) -> float:
    """The model's f(T): sqrt(E(T)), E given at 20 C."""
    return f20 * math.sqrt(youngs_modulus_at(1.0, t))


def reports(temps: list[float], rng: np.random.Generator, ws: str = "axle-1") -> list:
    out = []
    for i, t in enumerate(temps):
        modes = {
            n: (truth(f, t) + rng.normal(0.0, s), s, t, None)
            for n, f, s in zip(("mode_1", "mode_2"), F20, SIG, strict=True)
        }
        out.append(CommissioningReport(f"r{i}.json", ws, "frf", modes))
    return out


def write_report(path: Path, temp: float | None, f: tuple[float, float], **extra: object) -> Path:
    modes = []
    for n, fi, s in zip(("mode_1", "mode_2"), f, SIG, strict=True):
        m: dict[str, object] = {"name": n, "frequency_hz": fi, "sigma_hz": s, "status": "OK"}
        if temp is not None:
            m["temperature_c"] = temp
        modes.append(m | dict(extra.get("mode", {})))  # type: ignore[arg-type]
    doc = {"status": "OK", "wheelset": {"id": extra.get("id", "axle-1")}, "modes": modes}
    path.write_text(json.dumps(doc))
    return path


def test_fit_recovers_beta_and_its_sigma_over_seeds() -> None:
    """Six reports over -15..35 C: beta unbiased, its sigma right (pull sd ~ 1 over 400 seeds),
    the prediction at 40 C within its sigma as often as a Gaussian says."""
    pulls, pred_pulls = [], []
    temps = [-15.0, -5.0, 5.0, 15.0, 25.0, 35.0]
    for seed in range(400):
        b = fit_baseline(reports(temps, np.random.default_rng(seed)), temperature_sigma_k=0.0)
        f = b.fits["mode_1"]
        beta_true = truth(F20[0], 10.5) - truth(F20[0], 9.5)
        pulls.append((f.beta - beta_true) / f.sigma_of("beta"))
        e = b.expected("mode_1", 40.0)
        pred_pulls.append((e.value - truth(F20[0], 40.0)) / e.sigma)
    pulls_a, pred_a = np.array(pulls), np.array(pred_pulls)
    assert abs(pulls_a.mean()) < 0.15
    # Birge scaling only inflates: the sd of the pulls is at most 1 (and not far below).
    assert 0.75 < pulls_a.std() < 1.1, pulls_a.std()
    assert 0.75 < pred_a.std() < 1.1, pred_a.std()
    assert np.mean(np.abs(pred_a) > 3.0) < 0.01


def test_two_reports_at_one_temperature_take_the_prior() -> None:
    b = fit_baseline(reports([20.0, 20.0], np.random.default_rng(1)), temperature_sigma_k=0.0)
    f = b.fits["mode_1"]
    assert f.beta == pytest.approx(C * f.coefficients[0], rel=1e-3)
    assert f.sigma_of("beta") == pytest.approx(0.5 * abs(C) * f.coefficients[0], rel=2e-2)
    # 20 K away the prior's 50 % gives a usable, honest prediction: true value within 1 sigma.
    e = b.expected("mode_1", 0.0)
    assert abs(e.value - truth(F20[0], 0.0)) < e.sigma
    assert e.sigma < 0.002 * F20[0]  # usable: below the 0.2 % WARN floor
    assert "extrapolated 20.0 K below" in e.note


def test_more_reports_refine_the_fit() -> None:
    """sigma_beta is the closed form 1 / sqrt(Sxx / s^2 + 1 / s_prior^2) (times the Birge
    ratio's root): two reports at 0 and 30 C already beat the prior, six refine it."""
    rng = np.random.default_rng(3)
    sp = 0.5 * abs(C) * F20[1]
    for temps in ([0.0, 30.0], [0.0, 6.0, 12.0, 18.0, 24.0, 30.0], [0.0] * 3 + [30.0] * 3):
        f = fit_baseline(reports(temps, rng), 0.0).fits["mode_2"]
        t = np.array(temps)
        sxx = float(np.sum((t - t.mean()) ** 2))
        # the prior's mean tracks ybar; its weight on q0 is nil when T_ref is the mean T
        expect = 1.0 / math.sqrt(sxx / SIG[1] ** 2 + 1.0 / sp**2)
        assert f.sigma_of("beta") / math.sqrt(f.birge) == pytest.approx(expect, rel=2e-3)
        assert expect < 0.1 * sp


def test_prediction_inside_and_outside_the_range() -> None:
    b = fit_baseline(reports([-15.0, 35.0, 10.0], np.random.default_rng(5)))
    inside, outside = b.expected("mode_1", 10.0), b.expected("mode_1", 40.0)
    assert inside.note == ""
    assert not inside.extrapolated
    assert outside.extrapolated
    assert "5.0 K above the commissioning range -15.0..35.0 C" in (outside.note)
    assert outside.sigma > inside.sigma
    # Without a temperature: the middle of the range, with the whole range's spread.
    blind = b.expected("mode_1", None)
    assert "no temperature" in blind.note
    assert blind.sigma > abs(b.fits["mode_1"].beta) * 50.0 / math.sqrt(12.0) * 0.99
    # The temperature reading's uncertainty is in the prediction.
    b0 = fit_baseline(reports([-15.0, 35.0, 10.0], np.random.default_rng(5)), 0.0)
    assert b.expected("mode_1", 10.0).sigma > b0.expected("mode_1", 10.0).sigma


def test_json_round_trip_and_load(tmp_path: Path) -> None:
    b = fit_baseline(reports([-10.0, 5.0, 30.0], np.random.default_rng(7)))
    b.save(tmp_path / "b.json")
    back = load_baseline(tmp_path / "b.json")
    assert isinstance(back, CompensatedBaseline)
    for name in ("mode_1", "mode_2", "ratio"):
        for t in (-20.0, 12.0, 40.0):
            assert back.expected(name, t) == b.expected(name, t)
    single = load_baseline(write_report(tmp_path / "r.json", 20.0, F20))
    assert isinstance(single, dict)
    assert single["mode_1"] == Baseline(F20[0], SIG[0], "report")
    doc = json.loads((tmp_path / "b.json").read_text())
    doc["quantities"]["mode_1"]["covariance"] = [[1.0, 2.0], [2.0, 1.0]]  # not PSD
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"quantities\.mode_1\.covariance"):
        load_baseline(tmp_path / "bad.json")


def test_refusals(tmp_path: Path) -> None:
    a = write_report(tmp_path / "a.json", 0.0, F20)
    b = write_report(tmp_path / "b.json", 20.0, F20, id="axle-2")
    c = write_report(tmp_path / "c.json", 20.0, F20, mode={"method": "ssi"})
    d = write_report(tmp_path / "d.json", None, F20)
    with pytest.raises(InputError, match=r"wheelset\.id 'axle-2' differs"):
        fit_baseline([read_report(a), read_report(b)])
    with pytest.raises(InputError, match="method 'ssi' differs"):
        fit_baseline([read_report(a), read_report(c)])
    with pytest.raises(InputError, match=r"temperature_c missing"):
        read_report(d)
    with pytest.raises(InputError, match="at least two"):
        fit_baseline([read_report(a)])
    doc = json.loads(a.read_text())
    del doc["wheelset"]
    (tmp_path / "e.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"wheelset\.id"):
        read_report(tmp_path / "e.json")


def test_cli_table_plot_and_errors(tmp_path: Path) -> None:
    paths = [
        write_report(tmp_path / f"r{i}.json", t, (truth(F20[0], t), truth(F20[1], t)))
        for i, t in enumerate((-10.0, 10.0, 30.0))
    ]
    out = tmp_path / "base.json"
    proc = run_cli("baseline", *paths, "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert out.is_file()
    assert out.with_suffix(".png").stat().st_size > 10_000
    lines = proc.stdout.splitlines()
    assert any(ln.startswith("mode_1") and "%/K" in ln for ln in lines)
    assert sum("r" in ln and ".json" in ln for ln in lines) >= 3  # residual rows
    doc = json.loads(out.read_text())
    assert doc["range"]["temperature_c"] == [-10.0, 30.0]
    beta = (
        doc["quantities"]["mode_1"]["coefficients"][1]
        / doc["quantities"]["mode_1"]["coefficients"][0]
    )
    assert beta == pytest.approx(C, rel=0.01)
    other = write_report(tmp_path / "o.json", 0.0, F20, id="axle-9")
    assert_clean_error(run_cli("baseline", paths[0], other, "-o", out), "o.json", "axle-9")
    assert_clean_error(run_cli("baseline", paths[0], tmp_path / "x.json", "-o", out), "x.json")


def test_condition_averager_weights_like_the_segments() -> None:
    lin = ConditionAverager("temperature", 4.0, 1.0)
    t = np.arange(0.0, 20.0, 1.0)
    assert lin.push(t, 10.0 + t) == 0
    assert lin.push([1.5, 2.5, 3.5], [math.nan, 500.0, -300.0]) == 3
    assert lin.rejected == {"nonfinite": 1, "out_of_range": 2}
    for t_end in (4.0, 6.0, 8.0):
        lin.segment(t_end)
    # segment means over (t_end - 4, t_end]: 12.5, 14.5, 16.5
    assert lin.value == pytest.approx(14.5)
    ex = ConditionAverager("temperature", 4.0, 0.5)
    ex.push(t, 10.0 + t)
    for t_end in (4.0, 6.0):
        ex.segment(t_end)
    assert ex.value == pytest.approx((0.5 * 0.5 * 12.5 + 0.5 * 14.5) / (0.25 + 0.5))
    # A slow sensor: a segment without a sample takes the newest within MAX_AGE_S.
    slow = ConditionAverager("temperature", 4.0, 1.0)
    slow.push([0.0], [5.0])
    slow.segment(30.0)
    slow.segment(100.0)
    assert slow.value == 5.0
    assert slow.missing_segments == 1
    never = ConditionAverager("speed", 4.0, 1.0)
    never.segment(4.0)
    assert math.isnan(never.value)
    assert not never.present
    assert never.missing_segments == 0


def _estimates(f1: float, f2: float) -> list[ModeEstimate]:
    return [
        ModeEstimate(n, f, s, 0.02, 1e-3, 0.95, "mimo", (0.0, 0.0), 20, 1.0, 60.0, 100.0, True)
        for n, f, s in zip(("mode_1", "mode_2"), (f1, f2), SIG, strict=True)
    ]


def test_ratio_unchanged_by_uniform_e_changed_by_local_loss() -> None:
    """The FE model: a uniform change of E scales both frequencies alike (ratio to 1e-9);
    a local loss of EI near the wheel seat does not. The ratio verdict sees the difference."""
    ws, mp = WheelsetParams(), ModelParams(elastic_modes=4)
    base = FiniteElementModel(ws, mp, elements=60).natural_frequencies_hz[:2]
    cold = FiniteElementModel(
        with_changes(ws, youngs_modulus=youngs_modulus_at(ws.youngs_modulus, -20.0)), mp, 60
    ).natural_frequencies_hz[:2]
    local = FiniteElementModel(
        ws, mp, elements=60, stiffness_loss=[(0.30, 0.40, 0.7)]
    ).natural_frequencies_hz[:2]
    assert cold[1] / cold[0] == pytest.approx(base[1] / base[0], rel=1e-9)
    assert cold[0] / base[0] - 1.0 == pytest.approx(0.0052, abs=2e-4)
    change = (local[1] / local[0]) / (base[1] / base[0]) - 1.0
    assert abs(change) > 0.004, change
    baselines = {
        n: Baseline(f, s, "report")
        for n, f, s in zip(("mode_1", "mode_2"), base, SIG, strict=True)
    }
    oc = OperatingConditions(4.0, 1.0, DetectorConfig(), baselines)
    oc.after_verdicts(_estimates(*cold))
    assert oc.ratio_verdict is not None
    assert oc.ratio_verdict.level == 0
    oc.after_verdicts(_estimates(*local))
    assert oc.ratio_verdict.level == 2, oc.ratio_verdict
    assert oc.ratio_report()["status"] == "ERROR"


def test_speed_term_only_where_the_reports_support_it() -> None:
    """A speed effect of +0.002 Hz per m/s on mode_1 is fitted when four or more reports with
    speeds spanning 5 m/s exist; with three, or speeds all alike, there is no speed term."""
    rng = np.random.default_rng(11)
    kappa = 0.002

    def with_speed(temps: list[float], speeds: list[float]) -> list[CommissioningReport]:
        out = []
        for i, (t, v) in enumerate(zip(temps, speeds, strict=True)):
            modes = {
                n: (
                    truth(f, t) + (kappa * v if n == "mode_1" else 0.0) + rng.normal(0, s),
                    s,
                    t,
                    v,
                )
                for n, f, s in zip(("mode_1", "mode_2"), F20, SIG, strict=True)
            }
            out.append(CommissioningReport(f"s{i}", "axle-1", "frf", modes))
        return out

    temps = [-10.0, 0.0, 10.0, 20.0, 30.0, 5.0]
    b = fit_baseline(with_speed(temps, [0.0, 20.0, 40.0, 10.0, 30.0, 25.0]), 0.0)
    f1 = b.fits["mode_1"]
    assert f1.terms == ("q0", "beta", "kappa")
    assert abs(f1.coefficients[2] - kappa) < 3.0 * f1.sigma_of("kappa")
    assert f1.sigma_of("kappa") < 0.35 * kappa  # the data determine it (> 2.8 sigma)
    assert b.speed_range_mps == (0.0, 40.0)
    e = b.expected("mode_1", 10.0, 20.0)
    assert abs(e.value - (truth(F20[0], 10.0) + kappa * 20.0)) < 3.0 * e.sigma
    assert "no speed" in b.expected("mode_1", 10.0, None).note
    assert "extrapolated beyond" in b.expected("mode_1", 10.0, 60.0).note
    few = fit_baseline(with_speed(temps[:3], [0.0, 20.0, 40.0]), 0.0)
    assert few.fits["mode_1"].terms == ("q0", "beta")
    alike = fit_baseline(with_speed(temps, [20.0, 21.0, 22.0, 20.0, 21.0, 22.0]), 0.0)
    assert alike.fits["mode_1"].terms == ("q0", "beta")
