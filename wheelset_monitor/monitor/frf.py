"""Streaming 2 x 2 FRF estimation (H1, H2, coherences) with Welch segments.

Inputs are the two contact forces x = (Q1, Q2) [N], outputs the two wheel accelerations
y = (a_left, a_right) [m/s^2]. Each complete segment of ``segment_s`` seconds (hop
``segment_s (1 - overlap)``) is detrended (mean or linear fit: removes the static load and slow
drifts), windowed and transformed with numpy's rfft; the cross-spectral matrices
``Gxx = E[X X^H]``, ``Gyx = E[Y X^H]``, ``Gyy = E[Y Y^H]`` (one-sided densities) are averaged
linearly (offline) or exponentially (live). The estimators are those of Bendat & Piersol,
*Random Data* (4th ed., 2010), ch. 7 and 9, and Maia & Silva, *Theoretical and Experimental
Modal Analysis* (1997), ch. 4:

- H1 = Gyx Gxx^-1 (noise on the outputs), H2 = Gyy Gxy^-1 (noise on the inputs; square case),
  with ``Gxy = Gyx^H``;
- ordinary coherence g2_ij = |Gyx_ij|^2 / (Gxx_jj Gyy_ii); multiple coherence
  g2_i:x = (Gyx Gxx^-1 Gxy)_ii / Gyy_ii;
- random error of H1 (B&P eq. 9.90 generalised): E|dH_ij|^2 = Gnn_i [Gxx^-1]_jj / n_d with the
  residual output density Gnn_i = (1 - g2_i:x) Gyy_ii and n_d the number of independent
  averages (segments corrected for overlap: Welch 1967).

The 2 x 2 matrix is identifiable only where Gxx is well conditioned. Where
``cond(Gxx) > max_condition`` (the two forces too correlated: identical forces give a singular
Gxx) H1, H2 and the multiple coherences are NaN, and the *symmetric* FRF is what can be
estimated: the response per unit of the mean wheel force u = (Q1 + Q2) / 2,
``H_sym_i = Gyu_i / Guu``, which equals H_i1 + H_i2 (the model's "symmetric" load case) when
Q1 = Q2. It is always computed, with its own coherence and random error.

Block-length invariance: samples are buffered until a segment is complete and every segment is
processed alone in the same way, so the estimate is bit-identical however the stream is
chunked. Clocks stay out: the caller passes sample times, used only to stamp segments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError, ParameterError
from ..model.modal import FrfKind
from .welch import WELCH_NUMBERS, WelchConfig, WelchSegments

__all__ = ["LINE_FIELDS", "FrfAverages", "FrfConfig", "FrfEstimate", "FrfEstimator", "kind_factor"]


@dataclass(frozen=True)
class FrfConfig(WelchConfig):
    """Settings of :class:`FrfEstimator`; every field is validated (errors name ``frf.<field>``).

    - ``sample_rate_hz`` [Hz]: sample rate of the aligned stream.
    - ``segment_s`` [s] (4.0): Welch segment length (line spacing 1 / segment_s; keep it at or
      below a quarter of the half-power bandwidth 2 zeta f: 4 s gives 0.25 Hz vs 3.6 Hz at 90 Hz).
    - ``overlap`` (0.5): fraction of a segment shared with the next, in [0, 0.95].
    - ``window`` ("hann"): any window name scipy.signal.get_window knows.
    - ``averaging`` ("exponential" | "linear"): exponential for live use, linear offline.
    - ``memory_s`` [s] (60.0): exponential averaging memory: the forgetting factor
      lambda = (M - 1) / (M + 1), M = memory_s / hop, gives the variance of a linear average
      over memory_s of data.
    - ``detrend`` ("linear" | "constant"): per-segment removal of the static load.
    - ``fmin_hz``, ``fmax_hz`` [Hz] (1, 500): band of the kept lines (clipped to Nyquist).
    - ``max_condition`` (100): cond(Gxx) above which the 2 x 2 FRF counts as not identifiable.
    """

    max_condition: float = 100.0

    def __post_init__(self) -> None:
        rate = "frf.sample_rate_hz"
        self._set_numbers(
            {"sample_rate_hz": rate, **WELCH_NUMBERS, "max_condition": "frf.max_condition"}
        )
        self._check_welch(rate)
        if not self.max_condition > 1.0:
            raise ParameterError(
                f"parameter frf.max_condition: must be > 1, got {self.max_condition!r}"
            )
        self._check_window()


def kind_factor(freqs_hz: ArrayLike, kind: FrfKind) -> NDArray[np.complex128]:
    """Multiplier (nf,) from accelerance to ``kind``: 1, 1/(i w) or -1/w^2 (0 at f = 0)."""
    w = 2.0 * np.pi * np.asarray(freqs_hz, dtype=float)
    safe = np.where(w > 0.0, w, 1.0)
    if kind == "accelerance":
        return np.ones(w.shape, dtype=complex)
    if kind == "mobility":
        return np.where(w > 0.0, 1.0 / (1j * safe), 0.0).astype(complex)
    if kind == "receptance":
        return np.where(w > 0.0, -1.0 / safe**2, 0.0).astype(complex)
    raise ParameterError(f"FRF kind {kind!r}: expected receptance, mobility or accelerance")


#: The per-line fields of :class:`FrfEstimate`, in its documented order.
LINE_FIELDS: tuple[str, ...] = (
    "h1", "h2", "coherence", "multiple_coherence", "input_coherence", "condition",
    "identifiable", "var_h1", "cov_h1", "h_sym", "coherence_sym", "var_sym", "cov_sym",
)  # fmt: skip


def _line_estimates(
    g: NDArray[np.complex128], n_d: float, max_condition: float
) -> dict[str, NDArray[Any]]:
    """The per-line fields of :class:`FrfEstimate` from averaged spectral matrices g (n, 4, 4)
    (Q1, Q2, a_l, a_r). Every line is computed on its own (stacked LAPACK calls and
    elementwise operations), so a subset of lines gives the same numbers, bit for bit, as the
    whole band."""
    gxx, gyx, gyy = g[:, 0:2, 0:2], g[:, 2:4, 0:2], g[:, 2:4, 2:4]
    pxx = np.real(np.einsum("fii->fi", gxx))
    pyy = np.real(np.einsum("fii->fi", gyy))
    tiny = np.finfo(float).tiny
    # Gxx = [[a, b], [b*, c]] (Hermitian 2 x 2): eigenvalues, determinant and inverse in
    # closed form (the smaller eigenvalue as det / larger, which keeps its precision).
    a, c, b = pxx[:, 0], pxx[:, 1], gxx[:, 0, 1]
    b2 = b.real**2 + b.imag**2
    det_xx = a * c - b2
    lmax = 0.5 * (a + c) + np.sqrt((0.5 * (a - c)) ** 2 + b2)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        lmin = np.where(lmax > tiny, det_xx / np.maximum(lmax, tiny), 0.0)
        cond = np.where(lmin > tiny, lmax / np.maximum(lmin, tiny), np.inf)
    ok = cond <= max_condition
    input_coh = b2 / np.maximum(a * c, tiny)
    coh = np.abs(gyx) ** 2 / np.maximum(pyy[:, :, None] * pxx[:, None, :], tiny)
    nf = g.shape[0]
    h1 = np.full((nf, 2, 2), np.nan + 0j)
    h2 = np.full((nf, 2, 2), np.nan + 0j)
    mcoh = np.full((nf, 2), np.nan)
    var = np.full((nf, 2, 2), np.nan)
    cov = np.full((nf, 4, 4), np.nan + 0j)
    if np.any(ok):
        inv = np.empty((int(np.count_nonzero(ok)), 2, 2), dtype=complex)
        dk = det_xx[ok]
        inv[:, 0, 0], inv[:, 1, 1] = c[ok] / dk, a[ok] / dk
        inv[:, 0, 1], inv[:, 1, 0] = -b[ok] / dk, -b[ok].conj() / dk
        gyx_ok = gyx[ok]
        h = gyx_ok @ inv
        h1[ok] = h
        gxy = np.conj(np.swapaxes(gyx_ok, 1, 2))
        # H2 = Gyy Gxy^-1 (2 x 2 inverse in closed form) where Gxy is not singular.
        det_xy = gxy[:, 0, 0] * gxy[:, 1, 1] - gxy[:, 0, 1] * gxy[:, 1, 0]
        good = np.abs(det_xy) > tiny
        h2_ok = np.full(h.shape, np.nan + 0j)
        if np.any(good):
            gg, dg = gxy[good], det_xy[good]
            inv_xy = np.empty(gg.shape, dtype=complex)
            inv_xy[:, 0, 0], inv_xy[:, 1, 1] = gg[:, 1, 1] / dg, gg[:, 0, 0] / dg
            inv_xy[:, 0, 1], inv_xy[:, 1, 0] = -gg[:, 0, 1] / dg, -gg[:, 1, 0] / dg
            h2_ok[good] = gyy[ok][good] @ inv_xy
        h2[ok] = h2_ok
        explained = np.real(np.einsum("fij,fji->fi", h, gxy))
        m = np.clip(explained / np.maximum(pyy[ok], tiny), 0.0, 1.0)
        mcoh[ok] = m
        gnn = gyy[ok] - h @ gxy  # residual output spectral matrix (nf, 2, 2)
        cv = np.einsum("fik,flj->fijkl", gnn, inv) / max(n_d, 1.0)
        cov[ok] = cv.reshape(-1, 4, 4)
        var[ok] = np.real(np.einsum("fijij->fij", cv))
    guu = 0.25 * (pxx[:, 0] + pxx[:, 1] + 2.0 * np.real(gxx[:, 0, 1]))
    gyu = 0.5 * (gyx[:, :, 0] + gyx[:, :, 1])
    guu_safe = np.maximum(guu, tiny)
    h_sym = gyu / guu_safe[:, None]
    coh_sym = np.clip(np.abs(gyu) ** 2 / np.maximum(guu[:, None] * pyy, tiny), 0.0, 1.0)
    gnn_sym = gyy - gyu[:, :, None] * gyu.conj()[:, None, :] / guu_safe[:, None, None]
    cov_sym = gnn_sym / guu_safe[:, None, None] / max(n_d, 1.0)
    var_sym = np.real(np.einsum("fii->fi", cov_sym))
    return {
        "h1": h1, "h2": h2, "coherence": coh, "multiple_coherence": mcoh,
        "input_coherence": input_coh, "condition": cond, "identifiable": ok, "var_h1": var,
        "cov_h1": cov, "h_sym": h_sym, "coherence_sym": coh_sym, "var_sym": var_sym,
        "cov_sym": cov_sym,
    }  # fmt: skip


class FrfEstimate:
    """The current estimate, in accelerance [m/s^2/N] (see :meth:`h1_as` for other forms).

    Shapes: nf lines; index [i, j] = output i (0 left, 1 right accel.), input j (0 Q1, 1 Q2).

    - ``freqs_hz`` (nf,); ``h1``, ``h2`` (nf, 2, 2), NaN where not identifiable;
    - ``coherence`` (nf, 2, 2) ordinary; ``multiple_coherence`` (nf, 2) (NaN where not
      identifiable); ``input_coherence`` (nf,) between Q1 and Q2; ``condition`` (nf,) of Gxx;
      ``identifiable`` (nf,) bool;
    - ``var_h1`` (nf, 2, 2): E|dH1|^2 (complex variance; real and imaginary parts each have half);
      ``cov_h1`` (nf, 4, 4): the full covariance E[dh dh^H] of h = vec(H1) = (H11, H12, H21, H22)
      (row-major), cov[(i,j),(k,l)] = Gnn_ik [Gxx^-1]_lj / n_d with the residual output matrix
      Gnn = Gyy - Gyx Gxx^-1 Gxy: errors of H_i1 and H_i2 are correlated when the forces are;
    - ``h_sym`` (nf, 2), ``coherence_sym`` (nf, 2), ``var_sym`` (nf, 2), ``cov_sym`` (nf, 2, 2):
      the symmetric FRF per unit of the mean wheel force, its coherence and error (co)variance;
    - ``n_averages``: independent averages n_d (overlap-corrected), ``segments``: segments used,
      ``averaged_time_s`` [s]: data time the average spans (linear) or its memory (exponential),
      ``t_end`` [s]: time of the last sample of the newest segment.

    The per-line fields are computed when first read, and :meth:`lines` computes only the
    lines asked for (the resonance fits read about 400 of 2000): the numbers are the same,
    bit for bit, however the lines were asked for.
    """

    freqs_hz: NDArray[np.float64]
    n_averages: float
    segments: int
    averaged_time_s: float
    t_end: float

    def __init__(
        self,
        freqs_hz: NDArray[np.float64],
        g: NDArray[np.complex128],
        n_averages: float,
        segments: int,
        averaged_time_s: float,
        t_end: float,
        max_condition: float,
    ) -> None:
        self.freqs_hz = freqs_hz
        self.n_averages = n_averages
        self.segments = segments
        self.averaged_time_s = averaged_time_s
        self.t_end = t_end
        self._g = g  # averaged spectral matrices (nf, 4, 4), owned by this estimate
        self._max_condition = max_condition
        self._done = np.zeros(freqs_hz.size, dtype=bool)
        self._all = False
        self._arrays: dict[str, NDArray[Any]] = {}

    def lines(self, sel: NDArray[np.intp]) -> None:
        """Compute the per-line fields at the line indices ``sel`` (if not done yet)."""
        if self._all:
            return
        need = sel[~self._done[sel]]
        if need.size == 0:
            return
        part = _line_estimates(self._g[need], self.n_averages, self._max_condition)
        if not self._arrays:
            nf = self.freqs_hz.size
            self._arrays = {k: np.empty((nf, *v.shape[1:]), v.dtype) for k, v in part.items()}
        for k, v in part.items():
            self._arrays[k][need] = v
        self._done[need] = True

    def _field(self, name: str) -> NDArray[Any]:
        if not self._all:
            self.lines(np.arange(self.freqs_hz.size))
            self._all = True
        return self._arrays[name]

    def at(self, name: str, sel: NDArray[np.intp]) -> NDArray[Any]:
        """Field ``name`` (one of :data:`LINE_FIELDS`) at the lines ``sel``, computing only
        those."""
        self.lines(sel)
        return self._arrays[name][sel]

    @property
    def h1(self) -> NDArray[np.complex128]:
        return self._field("h1")

    @property
    def h2(self) -> NDArray[np.complex128]:
        return self._field("h2")

    @property
    def coherence(self) -> NDArray[np.float64]:
        return self._field("coherence")

    @property
    def multiple_coherence(self) -> NDArray[np.float64]:
        return self._field("multiple_coherence")

    @property
    def input_coherence(self) -> NDArray[np.float64]:
        return self._field("input_coherence")

    @property
    def condition(self) -> NDArray[np.float64]:
        return self._field("condition")

    @property
    def identifiable(self) -> NDArray[np.bool_]:
        return self._field("identifiable")

    @property
    def var_h1(self) -> NDArray[np.float64]:
        return self._field("var_h1")

    @property
    def cov_h1(self) -> NDArray[np.complex128]:
        return self._field("cov_h1")

    @property
    def h_sym(self) -> NDArray[np.complex128]:
        return self._field("h_sym")

    @property
    def coherence_sym(self) -> NDArray[np.float64]:
        return self._field("coherence_sym")

    @property
    def var_sym(self) -> NDArray[np.float64]:
        return self._field("var_sym")

    @property
    def cov_sym(self) -> NDArray[np.complex128]:
        return self._field("cov_sym")

    def h1_as(self, kind: FrfKind) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        """(vec H1 (nf, 4), cov_h1 (nf, 4, 4)) in ``kind`` form."""
        f = kind_factor(self.freqs_hz, kind)
        h = self.h1.reshape(-1, 4) * f[:, None]
        return h, self.cov_h1 * (np.abs(f) ** 2)[:, None, None]

    def h_sym_as(self, kind: FrfKind) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        """(H_sym (nf, 2), cov_sym (nf, 2, 2)) in ``kind`` form."""
        f = kind_factor(self.freqs_hz, kind)
        return self.h_sym * f[:, None], self.cov_sym * (np.abs(f) ** 2)[:, None, None]


@dataclass(frozen=True)
class FrfAverages:
    """What a state file keeps of an :class:`FrfEstimator` (:meth:`FrfEstimator.snapshot`): the
    summed spectral matrices ``g`` (nf, 4, 4), their summed weight ``wsum``, the ``segments``
    averaged and the end time ``t_end`` [s] of the newest one."""

    g: NDArray[np.complex128]
    wsum: float
    segments: int
    t_end: float


class FrfEstimator:
    """Streaming Welch estimator of the 2 x 2 FRF (see the module docstring).

    ``push(t, x, y)`` takes contiguous samples (caller's job: split the stream at gaps and call
    :meth:`discard_partial`); ``estimate()`` returns the current :class:`FrfEstimate` or None
    before the first segment.
    """

    def __init__(self, config: FrfConfig) -> None:
        self.config = config
        self._seg = WelchSegments(config, 4)  # Q1, Q2, a_l, a_r
        self._keep = self._seg.keep
        self.freqs_hz: NDArray[np.float64] = self._seg.freqs_hz
        self._scale = self._seg.scale
        self._overlap_factor = self._seg.overlap_factor
        self._lam = config.forgetting_factor
        self.reset()

    def reset(self) -> None:
        """Forget everything (averages and the partial segment)."""
        nf = self._keep.size
        self._g: NDArray[np.complex128] = np.zeros((nf, 4, 4), dtype=complex)
        self._wsum = 0.0
        self._w2sum = 0.0
        self.segments = 0
        self._seg.fill = 0
        self._t_end = math.nan

    #: Segments whose spectra overflowed, left out of the averages.
    rejected_segments = 0

    def snapshot(self) -> FrfAverages:
        """The averages (not copies: save them before the next push)."""
        return FrfAverages(self._g, float(self._wsum), int(self.segments), float(self._t_end))

    def restore(self, averages: FrfAverages) -> None:
        """Take ``averages`` (of an estimator with these settings) as the current ones."""
        self._g = averages.g.astype(complex)
        self._wsum = float(averages.wsum)
        self.segments = int(averages.segments)
        self._t_end = float(averages.t_end)

    def discard_partial(self) -> int:
        """Drop the buffered partial segment (at a gap in the stream); returns samples dropped."""
        return self._seg.discard_partial()

    @property
    def samples_to_next_segment(self) -> int:
        """Samples still needed to complete the next segment."""
        return self._seg.samples_to_next_segment

    def push(self, t: ArrayLike, x: ArrayLike, y: ArrayLike) -> list[float]:
        """Add contiguous samples: ``t`` (n,) [s], ``x`` (n, 2) forces [N], ``y`` (n, 2) [m/s^2].

        Returns the end times [s] of the segments completed by this call. Raises
        :class:`InputError` on mismatched shapes or non-finite values (nothing is added then).
        """
        tt = np.asarray(t, dtype=float).reshape(-1)
        xx = np.asarray(x, dtype=float)
        yy = np.asarray(y, dtype=float)
        n = tt.size
        if xx.shape != (n, 2) or yy.shape != (n, 2):
            raise InputError(
                f"frf input: expected t (n,), x (n, 2), y (n, 2); got {tt.shape}, {xx.shape}, "
                f"{yy.shape}"
            )
        if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(xx)) and np.all(np.isfinite(yy))):
            raise InputError("frf input: non-finite sample (NaN or inf) in t, forces or outputs")
        return self.push_checked(tt, xx, yy)

    def push_checked(
        self, tt: NDArray[np.float64], xx: NDArray[np.float64], yy: NDArray[np.float64]
    ) -> list[float]:
        """:meth:`push` of samples already checked (float arrays of the right shapes, finite;
        the pipeline's rows)."""
        done: list[float] = []
        for buf in self._seg.push(tt, xx, yy):
            self._process(buf[:, 1:5])
            self._t_end = float(buf[-1, 0])
            done.append(self._t_end)
        return done

    def _process(self, seg: NDArray[np.float64]) -> None:
        spec = self._seg.spectrum(seg)  # (nf, 4): Q1, Q2, a_l, a_r
        g = spec[:, :, None] * spec.conj()[:, None, :] * self._scale
        if not math.isfinite(float(np.sum(np.abs(g)))):
            # (Not reached with plausible inputs.) An overflowing segment never enters the
            # averages: it counts as missing data.
            self.rejected_segments += 1
            return
        lam = self._lam
        if lam == 1.0:
            self._g += g
            self._wsum += 1.0
            self._w2sum += 1.0
        else:
            self._g *= lam
            self._g += (1.0 - lam) * g
            self._wsum = lam * self._wsum + (1.0 - lam)
            self._w2sum = lam * lam * self._w2sum + (1.0 - lam) ** 2
        self.segments += 1

    @property
    def n_averages(self) -> float:
        """Independent averages n_d: (sum w)^2 / sum w^2 over segments, overlap-corrected."""
        if self._w2sum == 0.0:
            return 0.0
        return self._wsum**2 / self._w2sum / self._overlap_factor

    @property
    def averaged_time_s(self) -> float:
        """Data time spanned by the average [s] (capped at memory_s when exponential)."""
        return self._seg.averaged_time_s(self.segments)

    def estimate(self) -> FrfEstimate | None:
        """The current estimate, or None before the first complete segment (its per-line
        fields are computed when read)."""
        if self.segments == 0:
            return None
        return FrfEstimate(
            self.freqs_hz,
            self._g / self._wsum,
            self.n_averages,
            self.segments,
            self.averaged_time_s,
            self._t_end,
            self.config.max_condition,
        )
