"""Output-only (operational) modal tracking: the bending modes from the two wheel accelerations.

Method (``method = "output_only"``): a streaming Welch estimate of the 2 x 2 output spectral
matrix G(f) = E[Y Y^H] of (a_left, a_right), then, per mode, a weighted nonlinear
least-squares fit of a single-mode model to the *modal-filtered* spectrum near the mode,
with the lines of narrow-band excitation (wheel orders, gear mesh) excluded bin by bin.

Estimation of G (:class:`OutputSpectrumEstimator`): segments of ``segment_s`` (hop
``segment_s (1 - overlap)``), detrended, windowed, rfft; one-sided densities. Averaging is
linear (offline) or exponential (live), *per frequency line*: a line that a segment marks as
contaminated by a wheel-order line (from the vehicle speed, below) is left out of that
segment's contribution, so every line carries its own weight, its own number of independent
averages n_d(f) (overlap-corrected, Welch 1967) and its clean fraction. Memory is bounded
(the averages, one segment and at most ``speed_horizon_s`` of pending segments), and the
result is bit-identical however the stream is chunked.

Wheel-order lines from the speed: with ``wheel_radius_m`` > 0 and speed samples
(``push_speed``: vehicle speed [m/s], e.g. ``vehicle/twist`` ``twist.linear.x``), the wheel's
rotation frequency over a segment is f_rot = |v| / (2 pi r); for orders k = 1 ..
``max_order`` the lines between k min(f_rot) and k max(f_rot) (the sweep inside the segment),
widened by ``line_guard_lines`` lines each side (the window's main lobe: 2 for Hann), are
left out of that segment. A completed segment waits until a speed sample at or after its end
arrived, or until the data ran ``speed_horizon_s`` past it (then the speed known so far is
used, none when there is none within the horizon: that segment is counted in
``unknown_speed_segments`` and contributes unmasked).

The fit (:func:`fit_output_mode`): (1) coarse peak = largest interior maximum of the first
eigenvalue of G over prior (1 -/+ search_fraction), after narrow spikes are set aside (a line
whose level exceeds ``spike_ratio`` times both its neighbourhoods 3-4 lines away: wider than
the window's main lobe, narrower than a mode of zeta >= 1 %); (2) modal filter u = principal
eigenvector of G summed over the half-power band: s(f) = Re(u^H G(f) u) is the spectrum of
u^H y, where the tracked mode dominates and the other mode is suppressed; (3) fit over
f_peak (1 -/+ oma.fit_halfwidth zeta_prior):

    s(f) = K * [ |D(w)|^2 (a + b x) ] + c + d x,   D(w) = w^2 / (w_n^2 - w^2 + 2 i zeta w_n w),

x = (w - w_c) / half-width, K * the window's leakage kernel (`tracker.leakage_kernel`:
removes the leakage bias), a + b x the local colour of the excitation (rail roughness falls
off with frequency; the cross term of the mode with the correlated non-resonant background is
|D|^2 times a linear function too, to first order), c + d x the background (other modes,
sensor noise). (w_n, zeta) by ``scipy.optimize.least_squares`` with the linear parameters
projected out (variable projection), residuals weighted by the model's standard deviation
s_model(f) / sqrt(n_d(f)) (a Welch line of a Gaussian process is s chi2_{2 n_d} / (2 n_d);
iteratively reweighted twice). (4) lines from the data: after a fit, lines whose standardized
residual exceeds ``line_sigma`` *and* whose excess over the model is more than
``line_min_ratio`` of the model (a narrow line, not a model misfit of a long average) are
excluded with ``line_guard_lines`` neighbours each side, and the fit is repeated (up to 3
times). (5) sigma: (J^T J)^-1 of the whitened residuals, inflated by sqrt(N sum w^4 /
(sum w^2)^2) (1.39 for Hann: correlated neighbouring lines), as for the FRF fit.

Quality figure: ``coherence`` of the returned estimate is the mode's share of the fitted
spectrum at f_n (dominance, 0..1), the output-only counterpart of the FRF coherence that the
shift detector's ``min_coherence`` gate reads.

At speed (``OutputOnlyTracker(pairs=...)`` and a mean speed > 0 in the spectrum) each mode is
fitted as its whirl pair (docs/rotation.md): s(f) = K * [a |D|^2 + b Re D] + c + d x with
D = (d_b + r d_f) / 2 (the pair, and its interference with the smooth background); resolved:
(centre, split, zeta, ln r) free; unresolved: the model's split and r = 1, or r free when the
split is at least half a bandwidth and the chi-square drops by more than ``RATIO_TEST_CHI2``
(:class:`monitor.whirl.PairShape`); the at-rest equivalent and the pair are reported in an
:class:`OutputWhirlEstimate`.

References: Brincker, Zhang & Andersen (2001), frequency domain decomposition (the eigenvalue
peak and modal filter); Bendat & Piersol, *Random Data* (2010), ch. 8-9 (Welch statistics);
pyOMA2's curve-fit FDD fits the first singular value with an unweighted SDOF curve; here the
fit is weighted by the known statistics of the averaged spectrum, models colour, background
and leakage, and excludes lines.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import eigh

from ..config.schema import Param, Schema
from ..errors import InputError, ParameterError
from ..signals.guard import GuardOptions, TimeBaseGuard
from ..status import STALE
from .baseline import MAX_INCONSISTENT_FRACTION, MAX_SPEED_RATE_MPS2, SPEED_SPREAD_FLOOR_MPS
from .tracker import (
    LEVEL_NAMES,
    Baseline,
    DetectorConfig,
    LeakageKernel,
    ModeEstimate,
    ModePrior,
    ModeVerdict,
    ShiftDetector,
    TrackerConfig,
    _ModeTerm,
    fit_in_bounds,
    leakage_kernel,
    sigma_bound_hz,
    window_correlation_factor,
)
from .welch import WELCH_FIELDS, WELCH_NUMBERS, PowerOutliers, WelchConfig, WelchSegments
from .whirl import (
    DEFAULT_RESOLVE_FACTOR,
    PairShape,
    WhirlEstimate,
    WhirlPrior,
    at_speed,
    whirl_report,
    whirl_values,
)

__all__ = [
    "METHODS",
    "OUTPUT_ONLY",
    "PARAMETERS",
    "OmaConfig",
    "OutputModeEstimate",
    "OutputOnlyPipeline",
    "OutputOnlyTracker",
    "OutputSpectrum",
    "OutputSpectrumEstimator",
    "OutputWhirlEstimate",
    "check_method",
    "fit_output_mode",
    "oma_config",
    "report_method",
    "wheel_order_mask",
]

#: The method's name in statuses, reports, plots and baselines.
OUTPUT_ONLY = "output_only"


@dataclass(frozen=True)
class OmaConfig(WelchConfig):
    """Settings of the output-only estimator; errors name the parameter.

    Welch settings as the FRF estimator's (``frf.*`` parameters): ``sample_rate_hz`` [Hz],
    ``segment_s`` [s] (4), ``overlap`` (0.5), ``window`` ("hann"), ``averaging``
    ("exponential" | "linear"), ``memory_s`` [s] (60), ``detrend`` ("linear"), ``fmin_hz``,
    ``fmax_hz`` [Hz]. Output-only settings (``oma.*`` parameters):

    - ``wheel_radius_m`` [m] (0 = unknown: no lines from the speed): rolling radius.
    - ``max_order`` (60): wheel orders k = 1..max_order masked from the speed.
    - ``line_guard_lines`` (2.0): lines masked each side of a wheel-order line or a detected
      line (the Hann main lobe is +/- 2 lines).
    - ``speed_horizon_s`` [s] (2.0): how long a segment waits for the speed covering it.
    - ``spike_ratio`` (3.0): pre-fit spike test: a line this many times above both
      neighbourhoods 3-4 lines away is set aside.
    - ``line_sigma`` (5.0), ``line_min_ratio`` (0.25): post-fit line test (see module doc).
    - ``min_clean_fraction`` (0.5): lines whose clean weight is below this fraction of the
      averaged segments are not fitted.
    - ``fit_halfwidth`` (6.0): half-width of the fit band in units of zeta_prior f (+/- 12 %
      at zeta 2 %; twice the FRF fit's: the background and the excitation's colour are
      unknowns here, and a wide band pins them: sigma at 60 s 0.25 Hz with 3, 0.17 with 6).
    """

    wheel_radius_m: float = 0.0
    max_order: int = 60
    line_guard_lines: float = 2.0
    speed_horizon_s: float = 2.0
    spike_ratio: float = 3.0
    line_sigma: float = 5.0
    line_min_ratio: float = 0.25
    min_clean_fraction: float = 0.5
    fit_halfwidth: float = 6.0

    def __post_init__(self) -> None:
        self._set_numbers(
            {
                "sample_rate_hz": "sample_rate_hz",
                **WELCH_NUMBERS,
                "wheel_radius_m": "wheelset.wheel_radius",
                **{
                    name: f"oma.{name}"
                    for name in (
                        "line_guard_lines",
                        "speed_horizon_s",
                        "spike_ratio",
                        "line_sigma",
                        "line_min_ratio",
                        "min_clean_fraction",
                        "fit_halfwidth",
                    )
                },
            }
        )
        self._check_welch("sample_rate_hz")
        if not self.wheel_radius_m >= 0.0:
            raise ParameterError(
                f"parameter wheelset.wheel_radius: must be >= 0 (0 = unknown), got "
                f"{self.wheel_radius_m}"
            )
        if isinstance(self.max_order, bool) or not isinstance(self.max_order, int):
            raise ParameterError(
                f"parameter oma.max_order: expected an integer, got {self.max_order!r}"
            )
        if not 1 <= self.max_order <= 10000:
            raise ParameterError(
                f"parameter oma.max_order: must be in 1..10000, got {self.max_order}"
            )
        for name, lo, hi in (
            ("line_guard_lines", 0.0, 50.0),
            ("speed_horizon_s", 0.0, 60.0),
            ("spike_ratio", 1.0, 1e6),
            ("line_sigma", 1.0, 1e6),
            ("line_min_ratio", 0.0, 1e6),
            ("min_clean_fraction", 0.0, 1.0),
            ("fit_halfwidth", 1.0, 20.0),
        ):
            v = getattr(self, name)
            if not lo <= v <= hi:
                raise ParameterError(f"parameter oma.{name}: must be in [{lo}, {hi}], got {v}")
        self._check_window()


def wheel_order_mask(
    freqs_hz: NDArray[np.float64],
    frot_range_hz: tuple[float, float],
    max_order: int,
    guard_hz: float,
) -> NDArray[np.bool_]:
    """True at the lines within ``guard_hz`` of [k f_lo, k f_hi] for k = 1..max_order."""
    lo, hi = frot_range_hz
    mask = np.zeros(freqs_hz.size, dtype=bool)
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= 0.0 or freqs_hz.size == 0:
        return mask
    df = freqs_hz[1] - freqs_hz[0] if freqs_hz.size > 1 else 1.0
    f0 = float(freqs_hz[0])
    top = float(freqs_hz[-1])
    for k in range(1, max_order + 1):
        a, b = k * lo - guard_hz, k * hi + guard_hz
        if a > top:
            break
        i0 = max(0, math.ceil((a - f0) / df - 1e-9))
        i1 = min(freqs_hz.size - 1, math.floor((b - f0) / df + 1e-9))
        if i1 >= i0:
            mask[i0 : i1 + 1] = True
    return mask


@dataclass(frozen=True)
class OutputSpectrum:
    """The averaged output spectral matrix and its per-line statistics.

    ``freqs_hz`` (nf,); ``g`` (nf, 2, 2) one-sided cross-spectral densities of (a_left,
    a_right) [(m/s^2)^2/Hz]; ``n_d`` (nf,) independent averages per line (0 where every
    segment was masked); ``clean_fraction`` (nf,) of the averaged weight that was clean;
    ``n_averages`` of an unmasked line; ``segments``; ``averaged_time_s`` [s]; ``t_end`` [s]
    end of the newest segment; ``speed_mps`` weighted mean |speed| of the averaged segments
    (NaN when none was known); ``masked_segments`` segments that masked some line;
    ``unknown_speed_segments`` segments for which no speed was known (with a radius set).
    """

    freqs_hz: NDArray[np.float64]
    g: NDArray[np.complex128]
    n_d: NDArray[np.float64]
    clean_fraction: NDArray[np.float64]
    n_averages: float
    segments: int
    averaged_time_s: float
    t_end: float
    speed_mps: float
    masked_segments: int
    unknown_speed_segments: int

    @property
    def first_eigenvalue(self) -> NDArray[np.float64]:
        """Largest eigenvalue of G per line (the first singular value of FDD)."""
        a = self.g[:, 0, 0].real
        d = self.g[:, 1, 1].real
        b = np.abs(self.g[:, 0, 1])
        return np.asarray(0.5 * (a + d) + np.sqrt(0.25 * (a - d) ** 2 + b**2))


@dataclass
class _Pending:
    t0: float
    t1: float
    spec: NDArray[np.complex128]  # (nf, 2)


class OutputSpectrumEstimator:
    """Streaming per-line Welch estimate of the output spectral matrix (module docstring).

    ``push(t, y)`` contiguous samples (split at gaps and call :meth:`discard_partial`),
    ``push_speed(t, v)`` speed samples in time order, ``estimate()`` the current
    :class:`OutputSpectrum` (None before the first segment was averaged).
    """

    #: Speed samples older than this before the oldest pending segment are dropped [s].
    SPEED_KEEP_S = 5.0

    def __init__(self, config: OmaConfig) -> None:
        self.config = config
        self._seg = WelchSegments(config, 2)  # a_l, a_r
        self._keep = self._seg.keep
        self.freqs_hz: NDArray[np.float64] = self._seg.freqs_hz
        self.df = config.sample_rate_hz / config.nperseg
        self._scale = self._seg.scale
        self._overlap = self._seg.overlap_factor
        self._lam = config.forgetting_factor
        #: Called with the end time [s] of each segment right after it was averaged (the
        #: pipeline fits there: the same states whatever the chunking).
        self.on_segment: Callable[[float], None] | None = None
        #: Segments left out as outliers (a spike: :class:`~.welch.PowerOutliers`).
        self.outliers = PowerOutliers()
        self.reset()

    def reset(self) -> None:
        """Forget everything (averages, partial segment, pending segments, speed)."""
        self.outliers.reset()
        nf = self._keep.size
        self._g = np.zeros((nf, 2, 2), dtype=complex)
        self._w = np.zeros(nf)
        self._w2 = np.zeros(nf)
        self._wall = 0.0  # weight of all segments (clean or not)
        self._wall2 = 0.0
        self._speed_sum = 0.0
        self._speed_w = 0.0
        self._wbad = 0.0
        self.inconsistent_speed_segments = 0
        self.speed_spread: tuple[float, float] | None = None
        self.segments = 0
        self.masked_segments = 0
        self.unknown_speed_segments = 0
        self._seg.fill = 0
        self._t_end = math.nan
        self._last_t = -math.inf
        self._pending: list[_Pending] = []
        self._vt: list[float] = []
        self._vv: list[float] = []

    def discard_partial(self) -> int:
        """Drop the buffered partial segment (at a gap); returns the samples dropped."""
        return self._seg.discard_partial()

    @property
    def samples_to_next_segment(self) -> int:
        return self._seg.samples_to_next_segment

    @property
    def uses_speed(self) -> bool:
        return self.config.wheel_radius_m > 0.0

    # --- input --------------------------------------------------------------------------------
    def push_speed(self, t: ArrayLike, v: ArrayLike) -> int:
        """Add vehicle speed samples ``t`` (n,) [s], ``v`` (n,) [m/s] (sign ignored). Samples not
        after the previous one are dropped; returns the number kept. Raises InputError on
        mismatched shapes or non-finite values (nothing added)."""
        tt = np.asarray(t, dtype=float).reshape(-1)
        vv = np.asarray(v, dtype=float).reshape(-1)
        if tt.shape != vv.shape:
            raise InputError(f"speed input: expected t (n,), v (n,); got {tt.shape}, {vv.shape}")
        if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(vv))):
            raise InputError("speed input: non-finite sample (NaN or inf) in t or speed")
        kept = 0
        last = self._vt[-1] if self._vt else -math.inf
        for ti, vi in zip(tt.tolist(), np.abs(vv).tolist(), strict=True):
            if ti > last:
                self._vt.append(ti)
                self._vv.append(vi)
                last = ti
                kept += 1
        if kept:
            self._drain()
        return kept

    def push(self, t: ArrayLike, y: ArrayLike) -> list[float]:
        """Add contiguous samples ``t`` (n,) [s], ``y`` (n, 2) [m/s^2]; returns the end times of
        the segments completed by this call (they are averaged now or once their speed is
        known). Raises InputError on mismatched shapes or non-finite values."""
        tt = np.asarray(t, dtype=float).reshape(-1)
        yy = np.asarray(y, dtype=float)
        n = tt.size
        if yy.shape != (n, 2):
            raise InputError(
                f"output-only input: expected t (n,), y (n, 2); got {tt.shape}, {yy.shape}"
            )
        if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(yy))):
            raise InputError("output-only input: non-finite sample (NaN or inf) in t or outputs")
        done: list[float] = []
        for buf in self._seg.push(tt, yy):
            t0, t1 = float(buf[0, 0]), float(buf[-1, 0])
            self._pending.append(_Pending(t0, t1, self._seg.spectrum(buf[:, 1:3])))
            done.append(t1)
        if n:
            self._last_t = max(self._last_t, float(tt[-1]))
            self._drain()
        return done

    def flush(self) -> int:
        """Average the segments still waiting for their speed with the speed known so far (at
        the end of a stream); returns how many."""
        n = len(self._pending)
        while self._pending:
            self._average(self._pending.pop(0))
        return n

    @property
    def pending(self) -> int:
        """Completed segments waiting for their speed."""
        return len(self._pending)

    def _drain(self) -> None:
        horizon = self.config.speed_horizon_s
        while self._pending:
            p = self._pending[0]
            if self.uses_speed:
                have = bool(self._vt) and self._vt[-1] >= p.t1
                if not have and self._last_t < p.t1 + horizon:
                    return
            self._pending.pop(0)
            self._average(p)
        self._trim_speed()

    #: Speed samples kept behind the newest whatever the data does [s] (the accelerations
    #: may stop while the speed goes on): the pending wait, a segment and the lead the
    #: condition topics may have on the data (ConditionAverager.LEAD_S); and at most this many.
    SPEED_LEAD_S = 120.0
    MAX_SPEED_SAMPLES = 2**17

    def _trim_speed(self) -> None:
        if not self._vt:
            return
        oldest = self._pending[0].t0 if self._pending else self._last_t - self.config.segment_s
        cut = oldest - self.SPEED_KEEP_S
        window = self.SPEED_KEEP_S + self.config.segment_s + self.config.speed_horizon_s
        cut = max(cut, self._vt[-1] - window - self.SPEED_LEAD_S)
        over = len(self._vt) - self.MAX_SPEED_SAMPLES
        if over > 0:
            cut = max(cut, self._vt[over])
        k = 0
        while k < len(self._vt) - 1 and self._vt[k + 1] < cut:
            k += 1
        if k:
            del self._vt[:k]
            del self._vv[:k]

    def _speed_range(self, t0: float, t1: float) -> tuple[float, float] | None:
        """(min, max) |speed| over [t0, t1] from the samples inside and the bracketing ones."""
        if not self._vt:
            return None
        vt = np.asarray(self._vt)
        vv = np.asarray(self._vv)
        horizon = self.config.speed_horizon_s
        i0 = int(np.searchsorted(vt, t0, side="right")) - 1  # last sample <= t0
        i1 = int(np.searchsorted(vt, t1, side="left"))  # first sample >= t1
        lo = max(i0, 0)
        hi = min(i1, vt.size - 1)
        sel = slice(lo, hi + 1)
        ts = vt[sel]
        if ts.size == 0 or ts[-1] < t0 - horizon or ts[0] > t1 + horizon:
            return None
        vals = vv[sel]
        return float(np.min(vals)), float(np.max(vals))

    def _average(self, p: _Pending) -> None:
        cfg = self.config
        if self.outliers.check(p.spec):  # a spike: not averaged; the fits stay on schedule
            self._t_end = p.t1
            if self.on_segment is not None:
                self.on_segment(p.t1)
            return
        nf = self.freqs_hz.size
        clean = np.ones(nf)
        speed = math.nan
        rng = self._speed_range(p.t0, p.t1)
        bad = 0.0
        if rng is not None:  # the mean speed (the whirl fit's) also without a radius
            if rng[1] - rng[0] > MAX_SPEED_RATE_MPS2 * cfg.segment_s + SPEED_SPREAD_FLOOR_MPS:
                bad = 1.0  # not a vehicle's speed over one segment: none for this segment
                self.inconsistent_speed_segments += 1
                self.speed_spread = rng
            else:
                speed = 0.5 * (rng[0] + rng[1])
        if self.uses_speed:
            if rng is None:
                self.unknown_speed_segments += 1
            else:
                two_pi_r = 2.0 * math.pi * cfg.wheel_radius_m
                mask = wheel_order_mask(
                    self.freqs_hz,
                    (rng[0] / two_pi_r, rng[1] / two_pi_r),
                    cfg.max_order,
                    cfg.line_guard_lines * self.df,
                )
                if mask.any():
                    clean[mask] = 0.0
                    self.masked_segments += 1
        spec = p.spec
        g = spec[:, :, None] * spec.conj()[:, None, :] * self._scale
        lam = self._lam
        if lam == 1.0:
            self._g += clean[:, None, None] * g
            self._w += clean
            self._w2 += clean
            self._wall += 1.0
            self._wall2 += 1.0
            self._wbad += bad
            if math.isfinite(speed):
                self._speed_sum += speed
                self._speed_w += 1.0
        else:
            a = 1.0 - lam
            # Every line forgets at the same rate; only clean lines add: a masked line keeps its
            # average and loses independent averages (n_d) as the memory moves on.
            self._g *= lam
            self._g += (a * clean)[:, None, None] * g
            self._w = lam * self._w + a * clean
            self._w2 = lam * lam * self._w2 + a * a * clean
            self._wall = lam * self._wall + a
            self._wall2 = lam * lam * self._wall2 + a * a
            self._wbad = lam * self._wbad + a * bad
            self._speed_sum *= lam
            self._speed_w *= lam
            if math.isfinite(speed):
                self._speed_sum += a * speed
                self._speed_w += a
        self.segments += 1
        self._t_end = p.t1
        if self.on_segment is not None:
            self.on_segment(p.t1)

    # --- output -------------------------------------------------------------------------------
    def speed_unreliable(self) -> str | None:
        """Why the averaged speed cannot be trusted (as the FRF pipeline's), or None."""
        frac = self._wbad / self._wall if self._wall > 0.0 else 0.0
        if frac <= MAX_INCONSISTENT_FRACTION or self.speed_spread is None:
            return None
        lo, hi = self.speed_spread
        seg = self.config.segment_s
        return (
            f"speed inconsistent: {lo:.1f}-{hi:.1f} m/s within one {seg:g} s segment (more "
            f"than {MAX_SPEED_RATE_MPS2 * seg + SPEED_SPREAD_FLOOR_MPS:.1f} m/s) in "
            f"{100.0 * frac:.0f} % of the average, {self.inconsistent_speed_segments} segments"
        )

    @property
    def n_averages(self) -> float:
        if self._wall2 == 0.0:
            return 0.0
        return self._wall**2 / self._wall2 / self._overlap

    @property
    def averaged_time_s(self) -> float:
        return self._seg.averaged_time_s(self.segments)

    def estimate(self) -> OutputSpectrum | None:
        if self.segments == 0:
            return None
        w = self._w
        safe = np.where(w > 0.0, w, 1.0)
        g = np.asarray(self._g / safe[:, None, None], dtype=complex)
        g[w <= 0.0] = np.nan
        with np.errstate(divide="ignore", invalid="ignore"):
            n_d = np.where(self._w2 > 0.0, w**2 / np.where(self._w2 > 0, self._w2, 1.0), 0.0)
        n_d = n_d / self._overlap
        frac = np.minimum(w / max(self._wall, 1e-300), 1.0)
        return OutputSpectrum(
            freqs_hz=self.freqs_hz,
            g=g,
            n_d=n_d,
            clean_fraction=frac,
            n_averages=self.n_averages,
            segments=self.segments,
            averaged_time_s=self.averaged_time_s,
            t_end=self._t_end,
            speed_mps=self._speed_sum / self._speed_w if self._speed_w > 0 else math.nan,
            masked_segments=self.masked_segments,
            unknown_speed_segments=self.unknown_speed_segments,
        )


# --- the fit ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class OutputModeEstimate(ModeEstimate):
    """A :class:`~wheelset_monitor.monitor.tracker.ModeEstimate` from the output-only fit, plus
    ``lines_hz`` (centres of the narrow lines excluded from the fit band: from the speed or
    the data), ``excluded_points`` (lines not fitted), ``speed_mps`` and ``method``.
    ``coherence`` is the mode's dominance at f_n (module docstring)."""

    lines_hz: tuple[float, ...] = ()
    excluded_points: int = 0
    speed_mps: float = math.nan
    method: str = OUTPUT_ONLY


@dataclass(frozen=True)
class OutputWhirlEstimate(OutputModeEstimate, WhirlEstimate):
    """An output-only estimate of a turning mode fitted as its whirl pair: ``frequency_hz`` /
    ``sigma_hz`` the at-rest equivalent, ``backward_hz``, ``forward_hz``, ``sigma_split_hz``,
    ``resolved``, ``ratio`` as the FRF fit's (:class:`monitor.whirl.WhirlEstimate`)."""


def _failed(
    name: str, message: str, spec: OutputSpectrum | None, pair: WhirlPrior | None = None
) -> OutputModeEstimate:
    t = spec.t_end if spec is not None else math.nan
    avg = spec.averaged_time_s if spec is not None else 0.0
    v = spec.speed_mps if spec is not None else math.nan
    nan = math.nan
    args = (name, nan, nan, nan, nan, nan, OUTPUT_ONLY, (nan, nan), 0, nan, avg, t, False, message)
    if pair is not None:
        return OutputWhirlEstimate(*args, speed_mps=v, ratio=pair.ratio)
    return OutputModeEstimate(*args, speed_mps=v)


def _spikes(s: NDArray[np.float64], valid: NDArray[np.bool_], ratio: float) -> NDArray[np.bool_]:
    """Lines at least ``ratio`` times above both neighbourhoods 3-4 lines away."""
    n = s.size
    out = np.zeros(n, dtype=bool)
    if n < 9:
        return out
    x = np.where(valid, s, np.nan)
    left = np.full(n, np.nan)
    right = np.full(n, np.nan)
    with np.errstate(invalid="ignore"):
        left[4:] = _nanmean(np.stack([x[1:-3], x[0:-4]]))
        right[:-4] = _nanmean(np.stack([x[3:-1], x[4:]]))
        side = np.fmax(left, right)
        return valid & np.isfinite(side) & (s > ratio * side)


def _nanmean(stack: NDArray[np.float64]) -> NDArray[np.float64]:
    """Mean over axis 0 of the finite entries (NaN where none), without warnings."""
    ok = np.isfinite(stack)
    cnt = np.count_nonzero(ok, axis=0)
    tot = np.sum(np.where(ok, stack, 0.0), axis=0)
    return np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)


def _grow(mask: NDArray[np.bool_], k: int) -> NDArray[np.bool_]:
    if k <= 0 or not mask.any():
        return mask
    out = mask.copy()
    for j in range(1, k + 1):
        out[j:] |= mask[:-j]
        out[:-j] |= mask[j:]
    return out


def _clusters(f: NDArray[np.float64], mask: NDArray[np.bool_]) -> list[float]:
    """Centres [Hz] of runs of True."""
    out: list[float] = []
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return out
    start = prev = int(idx[0])
    for i in [*idx[1:].tolist(), -10]:
        if i != prev + 1:
            out.append(float(0.5 * (f[start] + f[prev])))
            start = i
        prev = i
    return out


@dataclass
class _Band:
    f: NDArray[np.float64]
    s: NDArray[np.float64]
    nd: NDArray[np.float64]
    use: NDArray[np.bool_]
    centre: float
    half: float


@dataclass
class _Fit:
    theta: NDArray[np.float64]  # (f_n, zeta) or the pair's parameters (PairShape)
    cov: NDArray[np.float64]  # their covariance, times the window's correlation factor
    sd: NDArray[np.float64]  # sqrt of its diagonal
    model: NDArray[np.float64]  # on the whole band
    chi2: float
    ok: bool
    message: str
    dominance: float


#: Stopping tolerances of the output-only fits.
_PAIR_TOLS: dict[str, Any] = {"xtol": 1e-10, "ftol": 1e-12, "gtol": 1e-12, "max_nfev": 200}
#: Bounds of the log of the forward whirl's residue relative to the backward one's.
_LOG_RATIO_BOUND = 0.5
#: A broadened pair's free residue ratio is used when it lowers the chi-square by more than
#: this (3 sigma for one parameter; docs/rotation.md).
RATIO_TEST_CHI2 = 9.0


def _n_pair(shape: PairShape) -> int:
    """Nonlinear parameters of the pair's shape (the residue ratio's log after them when
    free)."""
    return (3 if shape.resolved else 2) + (1 if shape.free_residues else 0)


def _mode_terms(
    theta: NDArray[np.float64], w: NDArray[np.float64], shape: PairShape | None
) -> NDArray[np.float64]:
    """|D(w)|^2 of one mode; for the whirl pair of ``shape`` (..., 2): |D|^2 and Re D of
    D = (d_b + r d_f) / 2, r = 1 (equal residues: an unresolved pair) or r = exp(theta[-1])
    (``free_residues``). The pair's spectrum is S |D + R|^2: |D|^2 and the interference
    2 Re(D conj(R)) with the smooth background R, whose Im part is nearly |D|^2 again."""
    if shape is None:
        wn = 2.0 * np.pi * theta[0]
        z = theta[1]
        return np.asarray(w**4 / ((wn**2 - w**2) ** 2 + (2.0 * z * wn * w) ** 2))
    fb, ff, _ = shape.whirls(theta)
    r = math.exp(float(theta[-1])) if shape.free_residues else 1.0
    z = float(theta[-2] if shape.free_residues else theta[-1])
    wb, wf = 2.0 * np.pi * fb, 2.0 * np.pi * ff
    d = 0.5 * (
        w**2 / (wb**2 - w**2 + 2j * z * wb * w) + r * w**2 / (wf**2 - w**2 + 2j * z * wf * w)
    )
    return np.stack([d.real**2 + d.imag**2, d.real], axis=-1)


def _pair_terms_jac(
    theta: NDArray[np.float64], w: NDArray[np.float64], shape: PairShape
) -> NDArray[np.float64]:
    """(|D|^2, Re D) of the pair (as :func:`_mode_terms`) and their derivatives in theta:
    (m, 2 + 2 n), the derivatives of |D|^2 in columns 2..2+n, of Re D after them. With
    d = w^2 / den, den = w_n^2 - w^2 + 2i z w_n w: dd/dw_n = -w^2 (2 w_n + 2i z w) / den^2,
    dd/dz = -w^2 2i w_n w / den^2; d|D|^2 = 2 Re(conj(D) dD)."""
    fb, ff, g = shape.whirls(theta)
    free = shape.free_residues
    r = math.exp(float(theta[-1])) if free else 1.0
    z = float(theta[-2] if free else theta[-1])
    n = theta.size
    iz = n - 2 if free else n - 1  # the damping's index
    if shape.resolved:
        dfb = np.zeros(n)
        dff = np.zeros(n)
        dfb[:2], dff[:2] = (1.0, -0.5), (1.0, 0.5)
    else:
        dfb = np.zeros(n)
        dfb[0] = g / (0.5 * (fb + ff))
        dff = dfb
    w2 = w * w
    out = np.empty((w.size, 2 + 2 * n))
    dD = np.zeros((n, w.size), dtype=complex)
    dsum = np.zeros(w.size, dtype=complex)
    for fn, dfn, weight in ((fb, dfb, 0.5), (ff, dff, 0.5 * r)):
        wn = 2.0 * np.pi * fn
        den = wn**2 - w2 + 2j * z * wn * w
        d = w2 / den
        gq = w2 / (den * den)
        d_wn = -gq * (2.0 * wn + 2j * z * w)
        d_z = -gq * (2j * wn * w)
        dD += weight * (2.0 * np.pi * dfn[:, None] * d_wn[None, :])
        dD[iz] += weight * d_z
        dsum += weight * d
    if free:  # d/d ln r of r d_f / 2
        wn = 2.0 * np.pi * ff
        dD[-1] += 0.5 * r * (w2 / (wn**2 - w2 + 2j * z * wn * w))
    out[:, 0] = dsum.real**2 + dsum.imag**2
    out[:, 1] = dsum.real
    out[:, 2 : 2 + n] = (2.0 * (dsum.conj()[None, :] * dD).real).T
    out[:, 2 + n :] = dD.real.T
    return out


def _fit(
    band: _Band,
    zeta0: float,
    kernel: LeakageKernel | None,
    window_factor: float,
    shape: PairShape | None = None,
    passes: int = 3,
    reference: bool = False,
) -> _Fit:
    """Weighted VarPro fit on ``band.use`` of one mode (``shape`` None: theta (f_n, zeta)) or
    of its whirl pair (theta of ``shape``). ``reference``: a pair's smoothed terms summed line
    by line (the former path, for the tests)."""
    use = band.use
    f_all = band.f
    w_all = 2.0 * np.pi * f_all
    wc = 2.0 * np.pi * band.centre
    scale_w = 2.0 * np.pi * band.half
    if kernel is not None:
        nu = 2.0 * np.pi * kernel[0][None, :]
        kw = kernel[1][None, :]
    s = band.s[use]
    nd = band.nd[use]
    w_use = w_all[use]
    # A pair's kernel-smoothed terms on the band's lines from one fine grid (the tracker's
    # _ModeTerm grid: every line + kernel offset is a grid point; 8 m + 57 points instead of
    # 65 m), summed per line over a strided window: the same sums in another order.
    grid = None
    if shape is not None and kernel is not None and not reference:
        grid = _ModeTerm(w_all, kernel)
    if grid is not None and not grid.stride:
        grid = None
    smoothed: dict[bytes, NDArray[np.float64]] = {}

    def pair_terms(theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """K * (|D|^2, Re D) on all the band's lines (m, 2), for the last theta."""
        assert grid is not None
        assert kernel is not None
        assert shape is not None
        key = theta.tobytes()
        hit = smoothed.get(key)
        if hit is None:
            t = _pair_terms_jac(theta, grid.wg, shape)  # (G, 2 + 2 n): terms, derivatives
            win = np.lib.stride_tricks.sliding_window_view(t, kernel[1].size, axis=0)
            hit = np.asarray(win[:: grid.stride] @ kernel[1])  # (m, 2 + 2 n)
            smoothed.clear()
            smoothed[key] = hit
        return hit

    def basis(theta: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray[np.float64]:
        x = (w - wc) / scale_w
        if shape is not None:  # a pair: |D|^2, Re D, 1, x
            if grid is not None and (w is w_all or w is w_use):
                t = pair_terms(theta)[:, :2]
                if w is w_use:
                    t = t[use]
            elif kernel is None:
                t = _mode_terms(theta, w, shape)
            else:
                t = np.sum(kw[:, :, None] * _mode_terms(theta, w[:, None] + nu, shape), axis=1)
            return np.stack([t[:, 0], t[:, 1], np.ones_like(w), x], axis=1)
        if kernel is None:
            p = _mode_terms(theta, w, shape)
            px = p * x
        else:
            wj = w[:, None] + nu
            pj = _mode_terms(theta, wj, shape)
            p = np.sum(kw * pj, axis=1)
            px = np.sum(kw * pj * ((wj - wc) / scale_w), axis=1)
        return np.stack([p, px, np.ones_like(w), x], axis=1)

    sigma = np.maximum(s, 1e-300) / np.sqrt(nd)  # first pass: the data's own level
    nan2 = np.full(2, np.nan)
    if shape is None:
        theta = np.array([band.centre, zeta0])
        lo_b = np.array([band.centre - 0.75 * band.half, 1e-4])
        hi_b = np.array([band.centre + 0.75 * band.half, 0.3])
        theta = np.clip(theta, lo_b, hi_b)
        x_scale = np.array([zeta0 * band.centre, zeta0])
    else:
        edge = band.half - shape.split_hz / 2  # the single mode's half-width
        inner = (band.centre - band.half + 0.25 * edge, band.centre + band.half - 0.25 * edge)
        theta, lo_b, hi_b, x_scale = shape.start(band.centre, zeta0, inner)
        if shape.free_residues:
            lim = _LOG_RATIO_BOUND
            theta, lo_b = np.append(theta, 0.0), np.append(lo_b, -lim)
            hi_b, x_scale = np.append(hi_b, lim), np.append(x_scale, 0.1)
        if not np.all(lo_b < hi_b):
            return _Fit(theta, np.diag(nan2), nan2, np.full(f_all.size, np.nan), math.nan,
                        False, "fit band too narrow for the pair", 0.0)  # fmt: skip
    sol: Any = None
    coef: NDArray[np.float64] = np.zeros(4)
    for _ in range(passes):
        inv_sig = 1.0 / sigma
        rhs = s * inv_sig

        def resid(th: NDArray[np.float64], inv_sig: NDArray[np.float64] = inv_sig,
                  rhs: NDArray[np.float64] = rhs) -> NDArray[np.float64]:  # fmt: skip
            a = basis(th, w_use) * inv_sig[:, None]
            c, *_ = np.linalg.lstsq(a, rhs, rcond=None)
            return np.asarray(rhs - a @ c)

        def jacobian(th: NDArray[np.float64], inv_sig: NDArray[np.float64] = inv_sig,
                rhs: NDArray[np.float64] = rhs) -> NDArray[np.float64]:  # fmt: skip
            # The exact variable-projection Jacobian (Golub & Pereyra 1973): with A = Q R,
            # c = A^+ y, e = y - A c: de/dth_j = -(P_perp dA_j c + Q R^-T dA_j^T e).
            t = pair_terms(th)[use]
            nt = th.size
            a = basis(th, w_use) * inv_sig[:, None]
            q, r_ = np.linalg.qr(a)
            c = np.linalg.solve(r_, q.T @ rhs)
            e = rhs - a @ c
            dt0 = t[:, 2 : 2 + nt] * inv_sig[:, None]  # d(column |D|^2) (n_use, nt)
            dt1 = t[:, 2 + nt :] * inv_sig[:, None]  # d(column Re D)
            u = dt0 * c[0] + dt1 * c[1]  # dA_j c
            pu = u - q @ (q.T @ u)
            dte = np.zeros((c.size, nt))
            dte[0], dte[1] = e @ dt0, e @ dt1  # dA_j^T e
            return np.asarray(-(pu + q @ np.linalg.solve(r_.T, dte)))

        try:
            # Levenberg-Marquardt first with the exact Jacobian (on the kernel grid), else the
            # bounded fit with finite differences
            jac_arg = "2-point" if grid is None else jacobian
            sol = fit_in_bounds(
                resid, jac_arg, theta, lo_b, hi_b, x_scale, _PAIR_TOLS, lm_first=grid is not None
            )
        except (ValueError, np.linalg.LinAlgError) as err:
            return _Fit(theta, np.diag(nan2), nan2, np.full(f_all.size, np.nan), math.nan,
                        False, f"fit failed ({err})", 0.0)  # fmt: skip
        theta = sol.x
        a = basis(theta, w_use) * inv_sig[:, None]
        coef = np.asarray(np.linalg.lstsq(a, rhs, rcond=None)[0], dtype=float)
        model = basis(theta, w_use) @ coef
        sigma = np.maximum(np.abs(model), 1e-300) / np.sqrt(nd)
    assert sol is not None
    model_all = basis(theta, w_all) @ coef
    jac = sol.jac
    dof = max(sol.fun.size - coef.size - theta.size, 1)
    chi2 = float(np.sum(sol.fun**2)) / dof
    try:
        cov = np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return _Fit(theta, np.diag(nan2), nan2, model_all, chi2, False,
                    "singular fit (no resonance in the band?)", 0.0)  # fmt: skip
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None)) * math.sqrt(window_factor)
    at_bound = bool(np.any(np.isclose(theta, lo_b, rtol=0, atol=1e-9 * np.abs(lo_b) + 1e-12)))
    at_bound |= bool(np.any(np.isclose(theta, hi_b, rtol=0, atol=1e-9 * np.abs(hi_b) + 1e-12)))
    # Dominance at f_n (a pair: the mean over its whirls): the mode term's share of the model.
    at = [float(theta[0])] if shape is None else list(shape.whirls(theta)[:2])
    b0 = basis(theta, 2.0 * np.pi * np.asarray(at))
    total = b0 @ coef
    n_mode = coef.size - 2  # all but the background's (1, x)
    mode = b0[:, :n_mode] @ coef[:n_mode]
    positive = coef[0] > 0 if shape is None else bool(np.all(mode > 0) and coef[0] > 0)
    ok = bool(sol.success) and not at_bound and bool(np.all(np.isfinite(sd))) and positive
    msg = ""
    if not ok:
        msg = "fit hit a bound" if at_bound else ("no mode term" if not positive else "fit failed")
    dom = float(np.mean(np.where(total > 0, np.clip(mode / np.where(total > 0, total, 1.0),
                                                    0.0, 1.0), 0.0)))  # fmt: skip
    return _Fit(theta, cov * window_factor, sd, model_all, chi2, ok, msg, dom)


def fit_output_mode(
    spec: OutputSpectrum,
    prior: ModePrior,
    config: TrackerConfig | None = None,
    oma: OmaConfig | None = None,
    window_factor: float = 1.0,
    kernel: LeakageKernel | None = None,
    pair: WhirlPrior | None = None,
    resolve_factor: float = DEFAULT_RESOLVE_FACTOR,
    reference: bool = False,
) -> OutputModeEstimate:
    """Locate and fit one mode on ``spec`` (module docstring); with ``pair`` (the model's whirl
    pair at the spectrum's mean speed, split > 0) as its whirl pair (:class:`OutputWhirlEstimate`,
    docs/rotation.md). Never raises on bad data: a failed fit has ``ok=False`` and a message.
    ``reference``: a pair's fits by the former path (`_fit`, for the tests)."""
    cfg = config if config is not None else TrackerConfig()
    shape = None
    if pair is not None and pair.split_hz > 0.0:
        # The split free where resolved; the residue ratio free where resolved and, from half
        # a bandwidth of split on, where the data ask for it (below: equal residues).
        shape = PairShape.choose(prior, pair, resolve_factor)
    ocfg = oma if oma is not None else OmaConfig(sample_rate_hz=2.0 * float(spec.freqs_hz[-1]))
    if not spec.n_averages >= cfg.min_averages:
        return _failed(
            prior.name, f"no fit: {spec.n_averages:.2f} independent averages < "
            f"tracker.min_averages {cfg.min_averages:g} ({spec.segments} segments)", spec, pair,
        )  # fmt: skip
    f = spec.freqs_hz
    df = float(f[1] - f[0]) if f.size > 1 else 1.0
    guard = max(0, math.ceil(ocfg.line_guard_lines - 1e-9))
    lam1 = spec.first_eigenvalue
    valid = (
        (spec.n_d >= cfg.min_averages)
        & (spec.clean_fraction >= ocfg.min_clean_fraction)
        & np.isfinite(lam1)
    )
    # (1) coarse peak on the first eigenvalue, spikes set aside.
    centre0 = prior.frequency_hz if shape is None else shape.centre_prior_hz(prior)
    lo = centre0 * (1 - cfg.search_fraction)
    hi = centre0 * (1 + cfg.search_fraction)
    sel = np.flatnonzero((f >= lo) & (f <= hi))
    if sel.size < 9:
        return _failed(prior.name, "search band has fewer than 9 lines", spec, pair)
    ext = np.flatnonzero((f >= lo - 6 * df) & (f <= hi + 6 * df))
    spikes_ext = _grow(_spikes(lam1[ext], valid[ext], ocfg.spike_ratio), guard)
    good_ext = valid[ext] & ~spikes_ext
    off = int(sel[0] - ext[0])
    good = good_ext[off : off + sel.size]
    if np.count_nonzero(good) < 9:
        return _failed(prior.name, "too few clean lines in the search band", spec, pair)
    x = np.where(good, lam1[sel], np.nan)
    # Light smoothing over the clean lines (3-line moving mean, NaN-aware).
    with np.errstate(invalid="ignore"):
        stack = np.stack([np.roll(x, 1), x, np.roll(x, -1)])
        stack[0, 0] = np.nan
        stack[2, -1] = np.nan
        sm = _nanmean(stack)
    sm = np.where(good, sm, np.nan)
    inner = (
        np.flatnonzero(
            np.isfinite(sm[1:-1])
            & (np.nan_to_num(sm[1:-1], nan=-np.inf) > np.nan_to_num(sm[:-2], nan=-np.inf))
            & (np.nan_to_num(sm[1:-1], nan=-np.inf) >= np.nan_to_num(sm[2:], nan=-np.inf))
        )
        + 1
    )
    if inner.size == 0:
        return _failed(prior.name, "no resonance peak inside the search band", spec, pair)
    peak = float(f[sel[inner[np.argmax(sm[inner])]]])

    if shape is not None:
        # As the FRF's whirl fit: the peak is one whirl or the pair's centre; start from each
        # and from the prior's centre (a pair's flat top loses the coarse peak to the noise
        # more often than one mode's peak does) with a quick fit (one pass, no line search),
        # keep the best, and fit centred on it.
        args = (spec, prior, cfg, ocfg, window_factor, kernel)
        equal = shape if shape.resolved else PairShape(shape.pair, False, False)
        starts = [*shape.starts(peak), centre0]
        fits = [
            _fit_at(*args, c, valid, guard, equal, quick=True, reference=reference) for c in starts
        ]
        good_fits = [e for e in fits if e.ok and isinstance(e, OutputWhirlEstimate)]
        if not good_fits:
            return _sanity(fits[1], spec, prior, cfg, pair)
        best = min(good_fits, key=lambda e: e.chi2)
        c1 = 0.5 * (best.backward_hz + best.forward_hz)
        final = _fit_at(*args, c1, valid, guard, equal, reference=reference)
        if shape is not equal and shape.free_residues:
            # Broadened with a split of B/2..B: the free ratio replaces r = 1 only where it
            # fits significantly better (chi-square drop > RATIO_TEST_CHI2, 3 sigma for one
            # parameter): the bias of r = 1 (mode_2: up to -0.27 Hz at 100 km/h) stays below
            # what the data resolve, and the free ratio's up to 2x larger sigma is paid only
            # when it is needed.
            free = _fit_at(*args, c1, valid, guard, shape, reference=reference)
            if free.ok and (
                not final.ok or _ssq(final, equal) - _ssq(free, shape) > RATIO_TEST_CHI2
            ):
                final = free
        return _sanity(final, spec, prior, cfg, pair)

    est: OutputModeEstimate | None = None
    centre = peak
    for _attempt in range(2 if cfg.refine else 1):
        e = _fit_at(spec, prior, cfg, ocfg, window_factor, kernel, centre, valid, guard)
        if not e.ok:
            if est is None:
                est = e
            break
        est = e
        centre = e.frequency_hz
    assert est is not None
    return _sanity(est, spec, prior, cfg)


def _ssq(e: OutputModeEstimate, shape: PairShape) -> float:
    """The weighted sum of squares of a fit (its reduced chi-square times its dof)."""
    return e.chi2 * max(e.points - 4 - _n_pair(shape), 1)


def _fit_at(
    spec: OutputSpectrum,
    prior: ModePrior,
    cfg: TrackerConfig,
    ocfg: OmaConfig,
    window_factor: float,
    kernel: LeakageKernel | None,
    centre: float,
    valid: NDArray[np.bool_],
    guard: int,
    shape: PairShape | None = None,
    quick: bool = False,
    reference: bool = False,
) -> OutputModeEstimate:
    f = spec.freqs_hz
    zeta0 = prior.damping_ratio
    pair = shape.pair if shape is not None else None
    s2 = shape.split_hz / 2 if shape is not None else 0.0  # a pair widens the band by its split
    half = ocfg.fit_halfwidth * zeta0 * centre + s2
    sel = np.flatnonzero((f >= centre - half) & (f <= centre + half))
    if sel.size < cfg.min_points:
        return _failed(prior.name, f"fit band {centre - half:.2f}-{centre + half:.2f} Hz: "
                       f"{sel.size} lines", spec, pair)  # fmt: skip
    g = spec.g[sel]
    lam1 = spec.first_eigenvalue[sel]
    use = valid[sel].copy()
    speed_masked = ~(spec.clean_fraction[sel] >= ocfg.min_clean_fraction)
    use &= ~_grow(_spikes(lam1, use, ocfg.spike_ratio), guard)
    # (2) modal filter: of G summed over the half-power band, the direction of the largest
    # ratio to the band's edges (background), a generalised eigenvector (principal eigenvector
    # when the edges are not usable).
    core = use & (np.abs(f[sel] - centre) <= zeta0 * centre + s2)
    if np.count_nonzero(core) < 3:
        core = use
    if np.count_nonzero(use) < cfg.min_points:
        return _failed(prior.name, f"fit band: {np.count_nonzero(use)} clean lines", spec, pair)
    gs = np.sum(g[core], axis=0)
    gs = 0.5 * (gs + gs.conj().T)
    edge = use & (np.abs(f[sel] - centre) >= 0.6 * (half - s2) + s2)
    vec: NDArray[np.complex128]
    try:
        if np.count_nonzero(edge) < 4:
            raise np.linalg.LinAlgError("no usable band edges")
        ge = np.sum(g[edge], axis=0) / np.count_nonzero(edge) * np.count_nonzero(core)
        _, vec = eigh(gs, 0.5 * (ge + ge.conj().T))
    except (np.linalg.LinAlgError, ValueError):
        _, vec = np.linalg.eigh(gs)
    u = vec[:, -1] / np.linalg.norm(vec[:, -1])
    s = np.real(np.einsum("i,fij,j->f", u.conj(), np.nan_to_num(g), u))
    band = _Band(f[sel], s, np.maximum(spec.n_d[sel], 1e-9), use, centre, half)
    detected = np.zeros(sel.size, dtype=bool)
    fit: _Fit | None = None
    for _round in range(1 if quick else 4):
        if np.count_nonzero(band.use) < cfg.min_points:
            return _failed(prior.name, f"fit band: {np.count_nonzero(band.use)} clean lines "
                           "after line exclusion", spec, pair)  # fmt: skip
        fit = _fit(band, zeta0, kernel, window_factor, shape, 1 if quick else 3, reference)
        model = fit.model
        if not np.all(np.isfinite(model)):
            break
        # (4) narrow lines from the data: large standardized and relative excess.
        sig = np.abs(model) / np.sqrt(band.nd)
        z = (band.s - model) / sig
        rel = (band.s - model) / np.maximum(np.abs(model), 1e-300)
        new = band.use & (z > ocfg.line_sigma) & (rel > ocfg.line_min_ratio)
        if not new.any():
            break
        grown = _grow(new, guard)
        detected |= grown
        band.use = band.use & ~grown
    # Everything set aside in the band: masked from the speed, spikes, lines from the data.
    lines = _clusters(band.f, ~band.use | speed_masked)
    assert fit is not None
    free = int(shape is not None and shape.free_residues)
    if not fit.ok:
        return _failed(prior.name, fit.message, spec, pair)
    common: dict[str, Any] = {
        "name": prior.name,
        "damping_ratio": float(fit.theta[1 if shape is None else _n_pair(shape) - 1 - free]),
        "sigma_damping": float(fit.sd[1 if shape is None else _n_pair(shape) - 1 - free]),
        "coherence": fit.dominance,
        "source": OUTPUT_ONLY,
        "band_hz": (float(band.f[0]), float(band.f[-1])),
        "points": int(np.count_nonzero(band.use)),
        "chi2": fit.chi2,
        "averaged_time_s": spec.averaged_time_s,
        "t": spec.t_end,
        "ok": True,
        "message": "",
        "peak_coherence": fit.dominance,
        "lines_hz": tuple(lines),
        "excluded_points": int(sel.size - np.count_nonzero(band.use)),
        "speed_mps": spec.speed_mps,
    }
    if shape is None:
        return OutputModeEstimate(
            frequency_hz=float(fit.theta[0]), sigma_hz=float(fit.sd[0]), **common
        )
    fb, ff, _ = shape.whirls(fit.theta)
    f0, sd_f, sd_split = shape.at_rest(fit.theta, fit.cov)
    return OutputWhirlEstimate(
        frequency_hz=f0, sigma_hz=sd_f, backward_hz=fb, forward_hz=ff,
        sigma_split_hz=sd_split, resolved=shape.resolved, ratio=shape.pair.ratio, **common,
    )  # fmt: skip


def _sanity(
    e: OutputModeEstimate,
    spec: OutputSpectrum,
    prior: ModePrior,
    cfg: TrackerConfig,
    pair: WhirlPrior | None = None,
) -> OutputModeEstimate:
    """As the FRF tracker's: no numbers outside the search band, above max_chi2 or with a sigma
    below ``sigma_floor_factor`` x the single-resonance bound (dominance as coherence)."""
    if not e.ok:
        return e
    what = f"f {e.frequency_hz:.3f} Hz, sigma_hz {e.sigma_hz:.3g}"
    lo = prior.frequency_hz * (1 - cfg.search_fraction)
    hi = prior.frequency_hz * (1 + cfg.search_fraction)
    if not lo < e.frequency_hz < hi:
        return _failed(e.name, f"fit rejected: {what} outside the search band {lo:.2f}-"
                       f"{hi:.2f} Hz", spec, pair)  # fmt: skip
    if not e.chi2 <= cfg.max_chi2:
        return _failed(e.name, f"fit rejected: chi2 {e.chi2:.3g} > tracker.max_chi2 "
                       f"{cfg.max_chi2:g} ({what})", spec, pair)  # fmt: skip
    bound = sigma_bound_hz(e.frequency_hz, e.damping_ratio, spec.averaged_time_s, e.coherence)
    floor = cfg.sigma_floor_factor * bound
    if math.isfinite(floor) and not e.sigma_hz >= floor:
        return _failed(e.name, f"fit rejected: {what} below {cfg.sigma_floor_factor:g} x the "
                       f"bound {bound:.3g} Hz", spec, pair)  # fmt: skip
    return e


@dataclass
class OutputOnlyTracker:
    """Fits every prior mode on an :class:`OutputSpectrum`; stateless between calls. With
    ``pairs`` (the model's whirl pairs by speed, :class:`monitor.whirl.ModelPairs`) and a mean
    speed > 0 in the spectrum, each mode is fitted as its whirl pair (docs/rotation.md)."""

    priors: Sequence[ModePrior]
    oma: OmaConfig
    config: TrackerConfig = field(default_factory=TrackerConfig)
    pairs: Callable[[float], Sequence[WhirlPrior]] | None = None
    resolve_factor: float = DEFAULT_RESOLVE_FACTOR
    window_factor: float = field(init=False)
    kernel: LeakageKernel = field(init=False)

    def __post_init__(self) -> None:
        if not self.priors:
            raise ParameterError("tracker: need at least one mode prior")
        self.priors = tuple(self.priors)
        self.window_factor = window_correlation_factor(self.oma.window, self.oma.nperseg)
        self.kernel = leakage_kernel(self.oma.window, self.oma.nperseg, self.oma.sample_rate_hz)

    def update(self, spec: OutputSpectrum) -> list[OutputModeEstimate]:
        if self.pairs is not None and at_speed(spec.speed_mps):
            pairs: Sequence[WhirlPrior | None] = self.pairs(spec.speed_mps)
        else:
            pairs = [None] * len(self.priors)
        return [
            fit_output_mode(
                spec, p, self.config, self.oma, self.window_factor, self.kernel, pair,
                self.resolve_factor,
            )
            for p, pair in zip(self.priors, pairs, strict=True)
        ]  # fmt: skip


# --- the streaming pipeline (node and replay) -------------------------------------------------
#: Output-only parameters; the Welch settings are the ``frf.*`` ones and
#: ``wheelset.wheel_radius`` gives the rolling radius (docs/output-only.md).
PARAMETERS = Schema(
    (
        Param(
            "monitor.method",
            "auto",
            "",
            "estimation method: auto (forces present: frf, else output_only), frf, output_only",
            kind="text",
            choices=("auto", "frf", "output_only"),
        ),
        Param("oma.fit_halfwidth", 6.0, "", "output-only fit band half-width in units of "
              "zeta f", lo=1.0, hi=20.0),
        Param("oma.max_order", 60, "", "wheel orders masked from the speed (1..max_order)",
              kind="integer", lo=1, hi=10000),
        Param("oma.line_guard_lines", 2.0, "lines", "masked each side of a wheel-order or "
              "detected line", lo=0.0, hi=50.0),
        Param("oma.speed_horizon_s", 2.0, "s", "how long a segment waits for the speed "
              "covering it (data time)", lo=0.0, hi=60.0),
        Param("oma.spike_ratio", 3.0, "", "pre-fit spike test: this many times above both "
              "neighbourhoods 3-4 lines away", lo=1.0, hi=1e6),
        Param("oma.line_sigma", 5.0, "", "post-fit line test: standardized residual above "
              "this (and oma.line_min_ratio)", lo=1.0, hi=1e6),
        Param("oma.line_min_ratio", 0.25, "", "post-fit line test: excess over the model "
              "above this fraction of it", lo=0.0, hi=1e6),
        Param("oma.min_clean_fraction", 0.5, "", "lines clean in less of the average than "
              "this are not fitted", lo=0.0, hi=1.0),
    )
)  # fmt: skip

METHODS = ("auto", "frf", OUTPUT_ONLY)


def check_method(value: Any) -> str:
    """``monitor.method`` validated (auto, frf or output_only)."""
    if value not in METHODS:
        raise ParameterError(
            f"parameter monitor.method: expected one of {', '.join(METHODS)}, got {value!r}"
        )
    return str(value)


def oma_config(
    sample_rate_hz: float,
    welch: Mapping[str, Any],
    flat: Mapping[str, Any],
    wheel_radius_m: float,
) -> OmaConfig:
    """An :class:`OmaConfig` from the FRF's Welch settings (``welch``: segment_s, overlap,
    window, averaging, memory_s, detrend, fmin_hz, fmax_hz), the ``oma.*`` keys of ``flat``
    (defaults from :data:`PARAMETERS`) and the wheel radius [m] (0: unknown)."""
    v = PARAMETERS.defaults() | {k: flat[k] for k in PARAMETERS.names if k in flat}
    check_method(v["monitor.method"])
    return OmaConfig(
        sample_rate_hz=sample_rate_hz,
        wheel_radius_m=wheel_radius_m,
        **{k: welch[k] for k in WELCH_FIELDS},
        **{k[4:]: v[k] for k in PARAMETERS.names if k.startswith("oma.")},
    )


def report_method(path: str) -> str:
    """The estimation method of a report.json's modes ("frf" when a report does not say)."""
    import json

    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return "frf"
    if not isinstance(doc, Mapping):
        return "frf"
    if "method" in doc:  # a compensated baseline (docs/baselines.md) says it once
        return str(doc["method"])
    modes = doc.get("modes")
    methods = {str(m.get("method", "frf")) for m in modes or [] if isinstance(m, Mapping)}
    return methods.pop() if len(methods) == 1 else "frf"


def _fmt(v: float) -> str:
    return "nan" if not math.isfinite(v) else f"{v:.9g}"


class ModeEvidence:
    """Whether a fitted output-only mode is shown to be a mode, before it gets a verdict.

    Without the forces nothing says that a peak of the output spectra is a resonance: white
    noise on a detached sensor gave a 'mode' with a dominance just above the gate, a sine
    sweeping through the band one with dominance 0.98 (and a false ERROR). Beside the
    dominance gate (both accelerometers see it together: ``monitor.min_coherence``), a fit is
    taken as a mode only when

    - its damping ratio is that of a wheelset's bending mode: within [1/4, 4] times the prior's
      (0.5-8 % for the default 2 %; a sine has none, a fit to a noise bump any);
    - it is stable: every fit of the last :data:`STABLE_S` of data time with a frequency
      (whether it passed the test above or was rejected) lies within 3 combined sigmas plus
      0.1 % of it (a sweep drags the fit away and back, a noise peak jumps; a real mode's
      estimates from overlapping averages move by far less than a sigma; a run fitted once,
      at its end, has only the test above).

    Otherwise the estimate is not ok, with the reason (``no verdict: not shown to be a mode:
    ...``); the detector then gives no verdict (a mode never shown is STALE).
    """

    STABLE_S = 20.0
    DAMPING_FACTOR = 4.0

    def __init__(self, search_fraction: float) -> None:
        self.search_fraction = float(search_fraction)
        self._history: dict[str, list[tuple[float, float, float]]] = {}

    def reset(self) -> None:
        self._history = {}

    def problem(self, e: OutputModeEstimate, spec: OutputSpectrum, prior: ModePrior) -> str | None:
        """Why ``e`` is not shown to be a mode by its damping, or None."""
        z0, z = prior.damping_ratio, e.damping_ratio
        lo, hi = z0 / self.DAMPING_FACTOR, z0 * self.DAMPING_FACTOR
        if not lo <= z <= hi:
            return f"damping ratio {z:.4f} outside [{lo:.4f}, {hi:.4f}] (a bending mode's)"
        return None

    def judge(
        self, e: OutputModeEstimate, spec: OutputSpectrum, prior: ModePrior
    ) -> OutputModeEstimate:
        """``e``, or ``e`` made not ok with the reason it is not shown to be a mode."""
        hist = self._history.setdefault(e.name, [])
        if math.isfinite(e.frequency_hz) and math.isfinite(e.sigma_hz):
            hist.append((e.t, e.frequency_hz, e.sigma_hz))  # every fit with a number
        while hist and hist[0][0] < e.t - self.STABLE_S:
            del hist[0]
        if not e.ok or not math.isfinite(e.frequency_hz):
            return e
        why = self.problem(e, spec, prior)
        if why is None:
            recent = hist[:-1]
            if recent:  # (a run fitted once, at its end, has no earlier fit to compare)
                worst = max(
                    abs(fi - e.frequency_hz)
                    / (3.0 * math.hypot(si, e.sigma_hz) + 1e-3 * e.frequency_hz)
                    for _, fi, si in recent
                )
                if worst > 1.0:
                    why = (
                        f"not stable: the fits of the last {self.STABLE_S:g} s move by "
                        f"{worst:.1f} x their tolerance (3 sigma + 0.1 %)"
                    )
        if why is None:
            return e
        return dataclasses.replace(e, ok=False, message=f"not shown to be a mode: {why}")


class OutputOnlyPipeline:
    """Accelerations (and speed) in, mode estimates and verdicts out, output-only.

    The counterpart of the FRF monitor pipeline with the same outputs (``estimates``,
    ``verdicts``, ``mode_statuses()``, ``input_values()``, ``report_modes()``, ``level``),
    each naming ``method = "output_only"``. Rows: ``push(t, accelerations)`` (t (n,) [s],
    accelerations (n, 2) [m/s^2]); non-finite or not-increasing rows are rejected and counted;
    a spacing off 1 / sample_rate_hz by more than 25 % is a gap (the partial segment is
    dropped). Speed: ``push_speed(t, v)``. Fits on data time every ``update_period_s``.

    ``baseline_method``: the method of the baselines' report (None: the model or parameters).
    A report of another method gives no verdict ("compares like with like"): the mode's
    message says why.
    """

    GAP_TOLERANCE = 0.25

    def __init__(
        self,
        oma: OmaConfig,
        priors: Sequence[ModePrior],
        tracker: TrackerConfig,
        baselines: Mapping[str, Baseline],
        detector: DetectorConfig,
        update_period_s: float = 1.0,
        baseline_method: str | None = None,
        pairs: Callable[[float], Sequence[WhirlPrior]] | None = None,
    ) -> None:
        self.oma = oma
        self.priors = tuple(priors)
        self.baselines = dict(baselines)
        self.baseline_method = baseline_method
        self.estimator = OutputSpectrumEstimator(oma)
        self.estimator.on_segment = self._on_segment
        self._new_fits = 0
        self.tracker = OutputOnlyTracker(self.priors, oma, tracker, pairs)
        self.detector = ShiftDetector(self.baselines, detector)
        self.update_period_s = float(update_period_s)
        self.estimates: list[OutputModeEstimate] = []
        self.verdicts: list[ModeVerdict] = []
        self.samples = 0
        self.gaps = 0
        self.fits = 0
        self.speed_samples = 0
        self.rejected: dict[str, int] = {}
        self.dropped_partial = 0
        self.resets = 0
        self._last_t = math.nan
        self._next_fit = -math.inf
        # The time-base guard of the FRF pipeline's (its reasons counted here): a jump back
        # held until it spans 1 s, then a new time base; a step ahead confirmed likewise.
        self.guard = TimeBaseGuard(GuardOptions(1.0, 1.0, confirm_ahead=True), self._reject)
        #: Whether each fitted mode is shown to be a mode before it gets a verdict (issue 20).
        self._evidence = ModeEvidence(tracker.search_fraction)

    @property
    def comparable(self) -> bool:
        """Whether the baselines are of this method (or from the model/parameters)."""
        return self.baseline_method in (None, OUTPUT_ONLY)

    # --- input ------------------------------------------------------------------------------
    def push_speed(self, t: ArrayLike, v: ArrayLike) -> int:
        """Vehicle speed samples [s], [m/s]; non-finite ones are rejected and counted."""
        tt = np.asarray(t, dtype=float).reshape(-1)
        vv = np.asarray(v, dtype=float).reshape(-1)
        if tt.shape != vv.shape:
            raise InputError(f"speed input: expected t (n,), v (n,); got {tt.shape}, {vv.shape}")
        good = np.isfinite(tt) & np.isfinite(vv)
        self._reject("speed_nonfinite", int(tt.size - np.count_nonzero(good)))
        self._new_fits = 0
        self.speed_samples += self.estimator.push_speed(tt[good], vv[good])
        return self._new_fits

    def push(self, t: ArrayLike, accelerations: ArrayLike) -> int:
        """Add rows; returns the fits made. Mismatched shapes raise InputError. A jump back
        by more than 1 s that goes on for 1 s is a new time base (a looped bag, a restarted
        simulation): the averages restart with it (``resets``), as in the FRF pipeline."""
        tt = np.asarray(t, dtype=float).reshape(-1)
        a = np.asarray(accelerations, dtype=float)
        if a.shape != (tt.size, 2):
            raise InputError(
                f"output-only input: expected t (n,), accelerations (n, 2); got {tt.shape}, "
                f"{a.shape}"
            )
        fits = 0
        self._new_fits = 0
        for piece in self.guard.screen(tt, a):
            if piece.reset:
                self.reset()
                self.resets += 1
            fits += self._push_rows(piece.t, piece.values)
        return fits

    def _push_rows(self, tt: NDArray[np.float64], a: NDArray[np.float64]) -> int:
        good = np.isfinite(tt) & np.all(np.isfinite(a), axis=1)
        self._reject("nonfinite", int(tt.size - np.count_nonzero(good)))
        idx = np.flatnonzero(good)
        if idx.size == 0:
            return 0
        keep = np.zeros(idx.size, dtype=bool)
        last = self._last_t
        for j, tj in enumerate(tt[idx].tolist()):
            if not tj <= last:
                keep[j] = True
                last = tj
        self._reject("out_of_order", int(idx.size - np.count_nonzero(keep)))
        idx = idx[keep]
        if idx.size == 0:
            return 0
        ts, ys = tt[idx], a[idx]
        dt = 1.0 / self.oma.sample_rate_hz
        prev = np.concatenate(([self._last_t], ts[:-1]))
        brk = ~(np.abs((ts - prev) / dt - 1.0) <= self.GAP_TOLERANCE)
        if math.isnan(self._last_t):
            brk[0] = False
        starts = np.concatenate(([0], np.flatnonzero(brk)))
        starts = np.unique(starts)
        ends = np.append(starts[1:], ts.size)
        self._new_fits = 0
        for s0, s1 in zip(starts.tolist(), ends.tolist(), strict=True):
            if brk[s0]:
                self.gaps += 1
                self.dropped_partial += self.estimator.discard_partial()
            self.estimator.push(ts[s0:s1], ys[s0:s1])
        self._last_t = float(ts[-1])
        self.samples += int(ts.size)
        return self._new_fits

    def flush(self) -> int:
        """At the end of a stream: average the segments waiting for speed, and fit on all the
        data unless the latest fit saw it all already; returns the fits made."""
        self._new_fits = 0
        self.estimator.flush()
        spec_end = self.estimator._t_end
        if self.estimator.segments and (not self.estimates or self.estimates[0].t < spec_end):
            self._next_fit = -math.inf  # a final fit on everything averaged
            self._on_segment(spec_end)
        return self._new_fits

    def _reject(self, reason: str, n: int) -> None:
        if n > 0:
            self.rejected[reason] = self.rejected.get(reason, 0) + n

    def _on_segment(self, t_end: float) -> None:
        """After each averaged segment whose end reached the next multiple of the period."""
        if not t_end >= self._next_fit:
            return
        spec = self.estimator.estimate()
        if spec is None:
            return
        self.estimates = self.tracker.update(spec)
        why = self.estimator.speed_unreliable()
        if why is not None:  # no verdict on a speed that is not one (issue 20)
            self.estimates = [
                dataclasses.replace(e, ok=False, message=why) for e in self.estimates
            ]
        self.estimates = [self._evidence.judge(e, spec, p) for e, p in
                          zip(self.estimates, self.priors, strict=True)]  # fmt: skip
        self.verdicts = [self._judge(e) for e in self.estimates]
        self.fits += 1
        self._new_fits += 1
        period = self.update_period_s
        self._next_fit = (math.floor(t_end / period) + 1.0) * period

    def _judge(self, e: OutputModeEstimate) -> ModeVerdict:
        if not self.comparable:
            prev = self.detector.levels.get(e.name, 0)
            return ModeVerdict(
                e.name, prev, f"no verdict: the baseline report is of method "
                f"{self.baseline_method!r}, this estimate is {OUTPUT_ONLY!r} (a verdict compares "
                "like with like: commission output-only)", math.nan, math.nan, math.nan, False,
            )  # fmt: skip
        return self.detector.update(e)

    def reset(self) -> None:
        self.estimator.reset()
        self._evidence.reset()
        self.detector.levels.clear()
        self.estimates, self.verdicts = [], []
        self._last_t = math.nan
        self._next_fit = -math.inf

    # --- output -----------------------------------------------------------------------------
    @property
    def last_t(self) -> float:
        return self._last_t

    @property
    def level(self) -> int:
        return max((v.level for v in self.verdicts), default=0)

    def spectrum(self) -> OutputSpectrum | None:
        return self.estimator.estimate()

    def mode_statuses(self) -> list[dict[str, Any]]:
        """As the FRF pipeline's, with ``method`` "output_only"; ``coherence`` is the mode's
        dominance; ``lines_hz`` the lines left out of the fit band."""
        out: list[dict[str, Any]] = []
        by_est = {e.name: e for e in self.estimates}
        by_ver = {v.name: v for v in self.verdicts}
        for prior in self.priors:
            base = self.baselines[prior.name]
            e, v = by_est.get(prior.name), by_ver.get(prior.name)
            values = {
                "frequency_hz": _fmt(e.frequency_hz) if e else "nan",
                "baseline_hz": _fmt(base.frequency_hz),
                "shift_hz": _fmt(v.shift_hz) if v else "nan",
                "shift_percent": _fmt(v.shift_percent) if v else "nan",
                "sigma_hz": _fmt(e.sigma_hz) if e else "nan",
                "damping_ratio": _fmt(e.damping_ratio) if e else "nan",
                "coherence": _fmt(e.coherence) if e else "nan",
                "method": OUTPUT_ONLY,
                "baseline_source": base.source,
                "baseline_method": self.baseline_method or base.source,
                "baseline_sigma_hz": _fmt(base.sigma_hz),
                "prior_hz": _fmt(prior.frequency_hz),
                "averaged_time_s": _fmt(e.averaged_time_s) if e else "0",
            }
            if e is not None and v is not None:
                values |= {
                    "z": _fmt(v.z),
                    "fit_points": str(e.points),
                    "chi2": _fmt(e.chi2),
                    "data_time_s": _fmt(e.t),
                    "lines_hz": " ".join(f"{x:.2f}" for x in e.lines_hz),
                    "speed_mps": _fmt(e.speed_mps),
                    "verdict": "yes" if v.verdict else "held",
                    **whirl_values(e),
                }
                level, msg = v.level, v.message
                if prior.name not in self.detector.levels or not math.isfinite(e.frequency_hz):
                    level = STALE  # never a verdict, or a NaN estimate: not OK (issue 9)
            else:
                level, msg = STALE, "waiting for data"
            out.append({"name": prior.name, "level": level, "message": msg, "values": values})
        return out

    def input_values(self) -> dict[str, str]:
        est = self.estimator
        vals = {
            "method": OUTPUT_ONLY,
            "rows": str(self.samples),
            "segments": str(est.segments),
            "pending_segments": str(est.pending),
            "masked_segments": str(est.masked_segments),
            "unknown_speed_segments": str(est.unknown_speed_segments),
            "inconsistent_speed_segments": str(est.inconsistent_speed_segments),
            "outlier_segments": str(est.outliers.outliers),
            "speed_samples": str(self.speed_samples),
            "speed_buffered": str(len(est._vt)),
            "gaps": str(self.gaps),
            "dropped_partial_segment_samples": str(self.dropped_partial),
            "fits": str(self.fits),
            "resets": str(self.resets),
            "averaged_time_s": _fmt(est.averaged_time_s),
            "last_t": _fmt(self._last_t),
        }
        for reason in sorted(self.rejected):
            vals[f"rejected.{reason}"] = str(self.rejected[reason])
        vals["rejected_rows"] = str(sum(self.rejected.values()))
        return vals

    def report_modes(self) -> list[dict[str, Any]]:
        """report.json ``modes`` (interface.md) with ``method``; no verdict: STALE + reason."""

        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        out: list[dict[str, Any]] = []
        by_est = {e.name: e for e in self.estimates}
        by_ver = {v.name: v for v in self.verdicts}
        for prior in self.priors:
            base = self.baselines[prior.name]
            e, v = by_est.get(prior.name), by_ver.get(prior.name)
            mode: dict[str, Any] = {
                "name": prior.name,
                "method": OUTPUT_ONLY,
                "frequency_hz": num(e.frequency_hz) if e else None,
                "sigma_hz": num(e.sigma_hz) if e else None,
                "damping_ratio": num(e.damping_ratio) if e else None,
                "baseline_hz": base.frequency_hz,
                "baseline_source": base.source,
                "baseline_method": self.baseline_method,
                "shift_hz": num(v.shift_hz) if v else None,
                "shift_percent": num(v.shift_percent) if v else None,
                "status": LEVEL_NAMES[v.level] if v else LEVEL_NAMES[3],
                "lines_hz": list(e.lines_hz) if e else [],
            }
            if e is not None and math.isfinite(e.speed_mps):
                mode["speed_mps"] = e.speed_mps
            mode |= whirl_report(e)
            if e is None or v is None:
                mode["reason"] = (
                    f"no estimate: {self.samples} rows, {self.estimator.segments} segments"
                )
            elif mode["frequency_hz"] is None or not v.verdict:
                mode["reason"] = v.message if not v.verdict else e.message
                if prior.name not in self.detector.levels or mode["frequency_hz"] is None:
                    mode["status"] = LEVEL_NAMES[3]  # no verdict, or no number: never OK
            out.append(mode)
        return out
