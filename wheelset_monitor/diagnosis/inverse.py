"""From the two modes' shifts to a diagnosis: a grid posterior over crack position and depth.

Data: each mode's compensated shift s_k [%] against its baseline and its standard uncertainty
sigma_k [%] (the estimate's and the baseline's, combined). Model: a single open crack at x of
depth d moves mode k by g_k(x, d) (:mod:`.forward`, the finite-element reference), with a
model error of :attr:`DiagnosisConfig.model_error` times g_k (the compliance formula and the
beam model against a real axle). Likelihood Gaussian, priors uniform in x along the axle and in
d over (0, 0.45]; the posterior on the table's grid.

The verdict, in this order:

- ``undetermined``: a mode has no shift (no estimate or no baseline), or the shifts are
  significant but the posterior leaves the crack's position spread over more than
  :attr:`DiagnosisConfig.max_spread` of the axle.
- ``no_change``: neither mode's shift reaches the monitor's WARN rule (|s| >= warn_sigma sigma
  and |s| >= min_shift_percent) and neither mode's status is WARN or ERROR.
- ``not_a_crack``: a mode rose by more than ``rise_sigma`` sigma (a crack only lowers the
  frequencies), or the best single crack misses the shifts by more than ``misfit_sigma``
  (chi-square > misfit_sigma^2: e.g. a ratio of the shifts that no position gives).
- ``crack``: the candidates, most probable first. Two candidates that are mirror images of
  each other (x and l - x, which the nearly symmetric wheelset cannot tell apart) are both
  kept, with ``ambiguity`` = ``"mirror"`` and a reason that says so.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from .forward import MODES, ShiftTable

__all__ = [
    "VERDICTS",
    "Candidate",
    "Diagnosis",
    "DiagnosisConfig",
    "ModeShift",
    "diagnose",
    "region_name",
]

VERDICTS = ("no_change", "crack", "not_a_crack", "undetermined")


@dataclass(frozen=True)
class ModeShift:
    """One mode's shift [%] against its baseline and its standard uncertainty [%] (None when
    the mode has no estimate or no baseline); ``flagged``: the monitor's status of the mode is
    WARN or ERROR (its level can be held by hysteresis while the last shift is just below the
    WARN rule: then the diagnosis still looks for a crack)."""

    name: str
    shift_percent: float | None
    sigma_percent: float | None
    flagged: bool = False

    @property
    def available(self) -> bool:
        s, u = self.shift_percent, self.sigma_percent
        return s is not None and u is not None and math.isfinite(s) and math.isfinite(u) and u > 0


@dataclass(frozen=True)
class DiagnosisConfig:
    """Thresholds: ``warn_sigma``, ``min_shift_percent`` as the monitor's WARN rule
    (monitor.warn_sigma, monitor.min_shift_percent); ``model_error`` the relative error of the
    predicted shifts; ``rise_sigma`` the rise that rules a crack out; ``misfit_sigma`` the
    largest misfit of a single crack; ``max_spread`` the largest fraction of the axle the 90 %
    position region may cover for a located crack; ``min_probability`` of a candidate."""

    warn_sigma: float = 4.7
    min_shift_percent: float = 0.2
    model_error: float = 0.05
    rise_sigma: float = 3.0
    misfit_sigma: float = 3.0
    max_spread: float = 0.5
    min_probability: float = 0.02

    def __post_init__(self) -> None:
        for name in ("warn_sigma", "min_shift_percent", "model_error", "rise_sigma",
                     "misfit_sigma", "max_spread", "min_probability"):  # fmt: skip
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ParameterError(f"diagnosis {name}: expected a finite number >= 0, got {v!r}")


@dataclass(frozen=True)
class Candidate:
    """A crack the shifts point to: position [m] and depth a/D with 90 % intervals, the
    posterior probability of its region, and the region's name."""

    position_m: float
    position_interval_m: tuple[float, float]
    depth_ratio: float
    depth_interval: tuple[float, float]
    probability: float
    region: str

    def as_dict(self) -> dict[str, Any]:
        return {
            "position_m": round(self.position_m, 3),
            "position_interval_m": [round(v, 3) for v in self.position_interval_m],
            "depth_ratio": round(self.depth_ratio, 4),
            "depth_interval": [round(v, 4) for v in self.depth_interval],
            "probability": round(self.probability, 4),
            "region": self.region,
        }


@dataclass
class Diagnosis:
    """The diagnosis (docs/interface.md v3): verdict, reason, candidates, detectable depth."""

    verdict: str
    reason: str
    candidates: list[Candidate]
    detectable_positions_m: NDArray[np.float64]
    detectable_depths: NDArray[np.float64]  # NaN: no depth up to 0.45 would be flagged
    shifts: tuple[ModeShift, ...]
    ambiguity: str | None = None
    misfit_sigma: float | None = None
    marginal_position: NDArray[np.float64] | None = field(default=None, repr=False)
    positions_m: NDArray[np.float64] | None = field(default=None, repr=False)

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "verdict": self.verdict,
            "reason": self.reason,
            "candidates": [c.as_dict() for c in self.candidates],
            "detectable_depth_ratio": {
                "position_m": [round(float(x), 3) for x in self.detectable_positions_m],
                "depth_ratio": [
                    None if not math.isfinite(d) else round(float(d), 4)
                    for d in self.detectable_depths
                ],
            },
            "shifts": [
                {
                    "name": s.name,
                    "shift_percent": s.shift_percent,
                    "sigma_percent": s.sigma_percent,
                }
                for s in self.shifts
            ],
            "ambiguity": self.ambiguity,
            "method": "grid posterior over position and depth, finite-element reference with "
            "the open crack's compliance (docs/crack.md)",
        }
        if self.misfit_sigma is not None:
            out["misfit_sigma"] = round(self.misfit_sigma, 3)
        return out


def region_name(table: ShiftTable, x: float) -> str:
    """Where ``x`` [m] is on the axle, in words (wheel seat, gear seat, mid-span, ...)."""
    ws = table.wheelset
    length, a, c = ws.axle_length, ws.wheel_position, ws.gear_position
    has_gear = ws.gear_mass > 0.0 or ws.gear_inertia > 0.0
    if abs(x - a) <= 0.1:
        return "left wheel seat"
    if abs(x - (length - a)) <= 0.1:
        return "right wheel seat"
    if has_gear and abs(x - c) <= 0.08:
        return "gear seat"
    if x < a or x > length - a:
        return "journal (outboard of the wheel)"
    if abs(x - 0.5 * length) <= 0.15:
        return "mid-span"
    return "axle body, " + ("left" if x < 0.5 * length else "right") + " half"


def _detectable(
    table: ShiftTable, sig: NDArray[np.float64], cfg: DiagnosisConfig, every: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    g = np.abs(table.shifts_percent)  # (np, nd, 2)
    need = np.maximum(cfg.warn_sigma * sig, cfg.min_shift_percent)  # (2,)
    hit = np.any(g >= need[None, None, :], axis=2)  # (np, nd)
    first = np.argmax(hit, axis=1)
    depth = np.where(hit.any(axis=1), table.depths[first], np.nan)
    sel = slice(every // 2, None, every)
    return table.positions_m[sel], depth[sel]


def _fmt_shifts(shifts: Sequence[ModeShift]) -> str:
    parts = []
    for s in shifts:
        if s.available:
            assert s.shift_percent is not None
            assert s.sigma_percent is not None
            z = s.shift_percent / s.sigma_percent
            parts.append(f"{s.name} {s.shift_percent:+.2f} % ({z:+.1f} sigma)")
        else:
            parts.append(f"{s.name} unknown")
    return ", ".join(parts)


def _weighted_quantiles(
    values: NDArray[np.float64], weights: NDArray[np.float64], qs: Sequence[float]
) -> list[float]:
    cum = np.cumsum(weights)
    cum = cum / cum[-1]
    return [float(np.interp(q, cum, values)) for q in qs]


def diagnose(
    shifts: Sequence[ModeShift], table: ShiftTable, config: DiagnosisConfig | None = None
) -> Diagnosis:
    """The diagnosis of the shifts of ``mode_1`` and ``mode_2`` (module docstring)."""
    cfg = config if config is not None else DiagnosisConfig()
    by = {s.name: s for s in shifts}
    modes = tuple(by.get(n, ModeShift(n, None, None)) for n in MODES)
    sig = np.array([s.sigma_percent if s.available else math.nan for s in modes], float)
    every = max(round(0.05 / table.position_step_m), 1)
    det_x, det_d = (
        _detectable(table, sig, cfg, every)
        if np.all(np.isfinite(sig))
        else (
            table.positions_m[every // 2 :: every],
            np.full(table.positions_m[every // 2 :: every].size, np.nan),
        )
    )
    text = _fmt_shifts(modes)

    def result(verdict: str, reason: str, **kw: Any) -> Diagnosis:
        return Diagnosis(verdict, reason, kw.pop("candidates", []), det_x, det_d, modes, **kw)

    missing = [s.name for s in modes if not s.available]
    if missing:
        return result(
            "undetermined",
            f"No usable shift of {' and '.join(missing)} (no estimate or no verdict yet, or no "
            f"measured baseline): a crack cannot be located from {text}; repeat the run with "
            "both modes estimated against a commissioning baseline before deciding.",
        )
    s = np.array([m.shift_percent for m in modes], float)
    z = s / sig
    flagged = (np.abs(z) >= cfg.warn_sigma) & (np.abs(s) >= cfg.min_shift_percent)
    flagged |= np.array([m.flagged for m in modes])
    smallest = float(np.nanmin(det_d)) if np.any(np.isfinite(det_d)) else math.nan
    if not np.any(flagged):
        where = (
            f"this run would have flagged a crack of about {smallest:.2f} D at the most "
            "sensitive section"
            if math.isfinite(smallest)
            else "this run is too uncertain to flag any crack up to 0.45 D"
        )
        return result(
            "no_change",
            f"No significant shift ({text}): no sign of a crack, {where}; no inspection is "
            "needed on this evidence.",
        )
    rising = (z > cfg.rise_sigma) & (s >= cfg.min_shift_percent)
    if np.any(rising):
        names = " and ".join(m.name for m, r in zip(modes, rising, strict=True) if r)
        return result(
            "not_a_crack",
            f"{names} rose ({text}): a crack only lowers the frequencies, so look for another "
            "cause (baseline or temperature compensation, added mass, sensor mounting, the "
            "wheel or gear fit) before pulling the wheelset.",
        )
    g = table.shifts_percent  # (np, nd, 2)
    var = sig[None, None, :] ** 2 + (cfg.model_error * g) ** 2
    chi2 = np.sum((s[None, None, :] - g) ** 2 / var, axis=2)
    chi2_min = float(np.min(chi2))
    misfit = math.sqrt(chi2_min)
    if chi2_min > cfg.misfit_sigma**2:
        return result(
            "not_a_crack",
            f"No single crack explains the shifts ({text}; the best one misses them by "
            f"{misfit:.1f} sigma): check the baseline, the sensors and the wheel and gear seats "
            "for another change before pulling the wheelset.",
            misfit_sigma=misfit,
        )
    loglik = -0.5 * (chi2 + np.sum(np.log(var), axis=2))
    post = np.exp(loglik - np.max(loglik))
    post /= post.sum()
    px = post.sum(axis=1)
    candidates = _candidates(table, post, px, cfg)
    spread = _spread(table, px, 0.9)
    extra: dict[str, Any] = {
        "misfit_sigma": misfit,
        "marginal_position": px,
        "positions_m": table.positions_m,
    }
    if spread > cfg.max_spread or not candidates:
        return result(
            "undetermined",
            f"The shifts ({text}) could come from a crack almost anywhere along the axle (the "
            f"90 % region covers {100 * spread:.0f} % of it): inspect the whole axle, the wheel "
            "seats first, or repeat with a longer record to narrow it down.",
            candidates=candidates,
            **extra,
        )
    ambiguity = _mirror(table, candidates)
    first = candidates[0]
    mm = 1000 * first.depth_ratio * table.wheelset.axle_diameter
    depth = (
        f"about {first.depth_ratio:.2f} D deep ({first.depth_interval[0]:.2f}-"
        f"{first.depth_interval[1]:.2f} D, {mm:.0f} mm)"
    )
    if ambiguity is not None:
        second = candidates[1]
        reason = (
            f"The shifts ({text}) fit an open crack {depth} either at "
            f"x = {first.position_m:.2f} m "
            f"({first.region}) or at its mirror image x = {second.position_m:.2f} m "
            f"({second.region}), which the two modes cannot tell apart (probability "
            f"{first.probability:.2f} / {second.probability:.2f}): inspect both ultrasonically, "
            f"x = {first.position_m:.2f} m first."
        )
    else:
        others = (
            "; other candidates: "
            + ", ".join(
                f"x = {c.position_m:.2f} m (p {c.probability:.2f})" for c in candidates[1:3]
            )
            if len(candidates) > 1
            else ""
        )
        reason = (
            f"The shifts ({text}) fit an open crack {depth} at x = {first.position_m:.2f} m "
            f"({first.position_interval_m[0]:.2f}-{first.position_interval_m[1]:.2f} m, "
            f"{first.region}; probability {first.probability:.2f}{others}): inspect the axle "
            f"ultrasonically there first."
        )
    return result("crack", reason, candidates=candidates, ambiguity=ambiguity, **extra)


def _spread(table: ShiftTable, px: NDArray[np.float64], level: float) -> float:
    """Fraction of the axle covered by the highest-density ``level`` region of p(x)."""
    order = np.argsort(px)[::-1]
    cum = np.cumsum(px[order])
    k = int(np.searchsorted(cum, level)) + 1
    return k * table.position_step_m / table.wheelset.axle_length


def _candidates(
    table: ShiftTable, post: NDArray[np.float64], px: NDArray[np.float64], cfg: DiagnosisConfig
) -> list[Candidate]:
    """Regions of the 99 % highest-density set of p(x), each a candidate (module docstring)."""
    order = np.argsort(px)[::-1]
    cum = np.cumsum(px[order])
    keep = np.zeros(px.size, bool)
    keep[order[: int(np.searchsorted(cum, 0.99)) + 1]] = True
    # Contiguous runs of kept positions (a gap of one cell does not split a region).
    idx = np.flatnonzero(keep)
    groups: list[list[int]] = []
    for i in idx:
        if groups and i - groups[-1][-1] <= 2:
            groups[-1].append(int(i))
        else:
            groups.append([int(i)])
    xs, ds = table.positions_m, table.depths
    half = 0.5 * table.position_step_m
    out: list[Candidate] = []
    for grp in groups:
        sl = slice(grp[0], grp[-1] + 1)
        wx = px[sl]
        p = float(wx.sum())
        if p < cfg.min_probability:
            continue
        x_best = float(xs[sl][int(np.argmax(wx))])
        lo, hi = _weighted_quantiles(xs[sl], wx, (0.05, 0.95))
        wd = post[sl].sum(axis=0)
        d_lo, d_mid, d_hi = _weighted_quantiles(ds, wd, (0.05, 0.5, 0.95))
        out.append(
            Candidate(
                x_best,
                (max(lo - half, 0.0), min(hi + half, table.wheelset.axle_length)),
                d_mid,
                (d_lo, d_hi),
                p,
                region_name(table, x_best),
            )
        )
    out.sort(key=lambda c: -c.probability)
    return out


def _mirror(table: ShiftTable, candidates: Sequence[Candidate]) -> str | None:
    """``"mirror"`` when the two most probable candidates are mirror images (x, l - x) of
    comparable probability."""
    if len(candidates) < 2:
        return None
    a, b = candidates[0], candidates[1]
    length = table.wheelset.axle_length
    if abs(a.position_m + b.position_m - length) <= 0.15 and b.probability >= 0.1 * a.probability:
        return "mirror"
    return None
