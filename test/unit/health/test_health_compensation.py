"""The health assessment's compensation: the compensated baseline's model and constants, the
reading-error correction, the fleet-pooled prior."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wheelset_monitor.health import compensation as hc
from wheelset_monitor.monitor import baseline as mb


def test_constants_are_the_compensated_baselines() -> None:
    assert hc.FREQUENCY_TEMPERATURE_COEFFICIENT == mb.FREQUENCY_TEMPERATURE_COEFFICIENT
    assert hc.PRIOR_RELATIVE_SIGMA == mb.PRIOR_RELATIVE_SIGMA
    assert hc.SPEED_PRIOR_SIGMA_PER_MPS == mb.SPEED_PRIOR_SIGMA_PER_MPS
    assert hc.DEFAULT_TEMPERATURE_SIGMA_K == mb.DEFAULT_TEMPERATURE_SIGMA_K
    assert (hc.SPEED_MIN_REPORTS, hc.SPEED_MIN_SPAN_MPS) == (
        mb.SPEED_MIN_REPORTS,
        mb.SPEED_MIN_SPAN_MPS,
    )


def _runs(rng: np.random.Generator, n: int, beta: float, sigma_t: float) -> tuple[
        np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    t_true = rng.normal(0.0, 3.5, n)
    f = 89.5 + beta * (t_true - 0.0) + rng.normal(0.0, 0.02, n)
    return f, np.full(n, 0.02), t_true + rng.normal(0.0, sigma_t, n)


def test_same_fit_as_the_baseline_verb_without_reading_error() -> None:
    """With temperature_sigma_k 0 and the physics prior, fit_series is fit_baseline's
    weighted least squares (the same q0 and beta to 1e-9)."""
    rng = np.random.default_rng(1)
    f, s, t = _runs(rng, 12, -0.0116, 0.0)
    fit = hc.fit_series(f, s, t, np.full(12, math.nan), temperature_sigma_k=0.0)
    t_ref = round(float(np.mean(t)), 1)
    beta0 = mb.FREQUENCY_TEMPERATURE_COEFFICIENT * float(np.mean(f))
    ref = mb._fit_quantity("mode_1", "Hz", f, s, t - t_ref, None,
                           (beta0, 0.5 * abs(beta0)), (0.0, 1.0), 0.0)  # fmt: skip
    assert fit.coef[0] == pytest.approx(ref.coefficients[0], abs=1e-9)
    assert fit.coef[1] == pytest.approx(ref.coefficients[1], abs=1e-9)


def test_reading_error_correction_removes_the_attenuation() -> None:
    """A 1 K reading error on 3.5 K of spread biases beta 7.5 % toward zero; corrected, the
    mean over 400 commissioning sets is within 1.5 % of the truth."""
    rng = np.random.default_rng(2)
    beta = -0.0116
    plain, corrected = [], []
    for _ in range(400):
        f, s, t = _runs(rng, 60, beta, 1.0)
        v = np.full(60, math.nan)
        plain.append(hc.fit_series(f, s, t, v, temperature_sigma_k=1e-6).coef[1])
        corrected.append(hc.fit_series(f, s, t, v, temperature_sigma_k=1.0).coef[1])
    assert float(np.mean(plain)) / beta == pytest.approx(1 / (1 + 1 / 3.5**2), abs=0.02)
    assert float(np.mean(corrected)) / beta == pytest.approx(1.0, abs=0.015)


def test_pooled_prior_tightens_an_output_only_axle() -> None:
    """Nine FRF axles and one output-only axle (sigma 0.2 Hz, its 60 runs barely tell beta):
    pooled, its beta is within 5 % of the fleet's; alone (the 50 % physics prior), not
    necessarily."""
    rng = np.random.default_rng(3)
    beta = -0.0120  # 3 % off the physics prior's -0.0116
    fs, ss, ts, sid = [], [], [], []
    for i in range(10):
        f, s, t = _runs(rng, 60, beta, 0.0)
        if i == 9:
            f = f + rng.normal(0.0, 0.2, 60)
            s = np.full(60, 0.2)
        fs.append(f)
        ss.append(s)
        ts.append(t)
        sid.append(np.full(60, i))
    f, s, t = np.concatenate(fs), np.concatenate(ss), np.concatenate(ts)
    ids = np.concatenate(sid).astype(np.int64)
    v = np.full(f.size, math.nan)
    comm = np.ones(f.size, bool)
    pooled = hc.compensate(ids, 10, f, s, t, v, comm, 1e-6, np.zeros(10, np.int64), True)
    fit = pooled.fits[9]
    assert fit is not None
    assert fit.coef[1] == pytest.approx(beta, rel=0.05)
    assert fit.beta_prior_sigma < 0.1
    alone = hc.compensate(ids, 10, f, s, t, v, comm, 1e-6, np.zeros(10, np.int64), False)
    assert alone.fits[9] is not None
    assert alone.fits[9].beta_prior_sigma == 0.5


def test_core_imports_neither_ros_nor_bags_nor_parquet() -> None:
    """The numerical core (and the verb's module) loads without rclpy, rosbags, pyarrow or
    the monitor's pipelines; pyarrow only where parquet is read or written."""
    import subprocess
    import sys

    code = (
        "import sys, wheelset_monitor.health, wheelset_monitor.health.engine, "
        "wheelset_monitor.health.simulate, wheelset_monitor.health.html, "
        "wheelset_monitor.health.output, wheelset_monitor.cli.health; "
        "print(sorted(m for m in ('rclpy', 'rosbags', 'pyarrow', 'scipy', "
        "'wheelset_monitor.monitor') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)  # fmt: skip
    assert out.stdout.strip() == "[]", out.stdout
