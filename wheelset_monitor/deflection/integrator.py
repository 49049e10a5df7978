"""Streaming integration of the wheelset's modal equations, and the deflection pipeline.

No rclpy, no rosbags, no clocks: callers pass blocks of samples with their times. The same
objects run in the deflection node and in the offline replay, so both give the same numbers.

Discretisation
--------------
In modal coordinates ``q = Phi eta`` (mass-normalised modes of the coupled free-free model) each
elastic mode is a damped oscillator ``eta'' + 2 zeta w eta' + w^2 eta = p``,
``p = Phi^T B [Q1, Q2]^T``. Its discrete filter keeps the exact poles ``z = exp(s T)`` of the
oscillator (the exact 2x2 transition matrix, so stable and exact in its free response at any
sample rate) and a numerator fitted so that the response to a *band-limited* sampled force
matches the continuous FRF over ``[0, band_fraction / T]`` (weighted linear least squares on the
relative error, with the static gain imposed exactly). A zero- or first-order hold would treat
the force as piecewise constant or linear and err by 2.5-7 % at 250 Hz with 2 kHz sampling;
the fitted numerator brings that below 0.1 % (displacement, bending moment) and 0.6 % / 0.8
degree (velocity) up to 0.15 of the sample rate, without delay: outputs are stamped with the
time of the input sample they belong to. A mode above the Nyquist frequency cannot be
resolved: its exact poles would alias into the band (with ``model.elastic_modes`` 16 at 2 kHz
that put 8 % into the bending moment at 280 Hz), so its filter has a double real pole at
``-w`` instead and a four-tap numerator fitted to its (quasi-static) continuous response.

How the filters run
-------------------
The forces enter as one complex signal ``Q1 + j Q2``: a filter with real coefficients filters
both in one pass. The all-pole parts run as ``scipy.signal.sosfilt`` cascades over it (state
carried between calls): one for the rigid modes (which share their filters) and one per pair of
elastic modes (the pair's common denominator ``a_r a_s`` as two sections; in sosfilt the second
section costs little). Each mode takes ``y_r = g_r1 Re(v) + g_r2 Im(v)`` of its cascade's
output, ``g`` the participation of the two forces, and two short FIRs over ``y_r`` (its
numerators times the partner's denominator) give ``eta_r`` and ``eta_r'``. For the 4-DOF model
that is two complex passes instead of six real ones (1.3x). A block that goes on from the last
sample on the grid takes a fast path (one vectorised check); long blocks run in chunks of
65536 samples (cache).

Rigid-body modes
----------------
The free-free model turns a static load into unbounded rigid-body motion. The elastic
(bending) outputs are the sum over the elastic modes only: under a static load they give the
inertia-relief solution (:meth:`WheelsetModel.static_elastic_profile`) and stay bounded. In the
total outputs each rigid mode ``1 / s^2`` is seen through a fourth-order high-pass, two
second-order sections ``s^2 / (s^2 + 2 zeta_h w_h s + w_h^2)`` (``rigid_highpass_hz``, default
0.2 Hz, ``rigid_highpass_damping``, default 0.125): the rigid part then has no static offset and
no drift, and its receptance differs from ``1 / s^2`` by less than 0.02 % in magnitude and 0.3
degree in phase at 20 Hz (less above), so the total receptance matches the free-free model from
20 to 300 Hz.

Bad input
---------
Each block is screened sample by sample against the last accepted sample (reasons counted in
:attr:`ModalIntegrator.counts`): NaN or Inf (``nonfinite``: rejected, state kept), a repeated time
(``duplicate``) or a slightly earlier one (``out_of_order``): rejected. A time more than
``gap_limit_s`` later (``gap``) resets the state. A time more than ``gap_limit_s`` earlier may
be a new time base (a looped bag) or stale samples (a resent batch, a per-sample copy lagging
behind a batch topic, an unstamped sample): the samples from it on are *held*
(:attr:`ModalIntegrator.held_samples`, no output yet) until either the old time base goes on
(they were stale: rejected as ``out_of_order``, the state untouched) or they have gone on for
``jump_confirm_s`` (``time_jump``: reset, then the held samples are processed as by a fresh
integrator, so nothing of the new pass is lost; its outputs come out at confirmation). An
interval of about m sample intervals (m >= 2, within ``interval_tolerance``) is bridged by linear
interpolation of the force over the m - 1 missing samples (``interpolated``); an interval off
that grid is jitter (``jitter``: counted, the sample is placed on the nearest grid step); 16
off-grid intervals in a row that agree with each other mean a new sample rate: the filters are
re-designed for their median interval (``interval_change``) and restart from the steady state
of the current force. After a reset (and at the start) the state is the steady state under the
current force, so a static load gives no start-up transient. The grid interval starts as the
first interval and is refined over the run (the mean interval since the run's first sample, at
the first sample on the grid to float resolution 16, 32, 64 ... steps on, the same samples
whatever the blocks): ROS time near 1.8e9 s is a float with 0.24 us steps, so one interval is
off by up to 5e-4 of it at 2 kHz (5e-3 at 20 kHz) and a grid that kept it drifted off the
samples (jitter, then bogus re-designs with restarts). When the refined interval differs from
the design's by more than 1e-5, the filters are re-designed for it with their state kept.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import sosfilt, sosfilt_zi

from ..config.params import ModelParams, WheelsetParams
from ..errors import InputError, ParameterError
from ..model.modal import WheelsetModel, build_model
from ..signals.timebase import InputHealth, SampleAligner

__all__ = [
    "STATIONS",
    "WHEEL_FIELDS",
    "DeflectionBlock",
    "DeflectionOptions",
    "DeflectionPipeline",
    "DeflectionProfile",
    "IntegratorOptions",
    "ModalIntegrator",
    "batch_labels",
    "fit_numerator",
]

#: Output stations of the wheel outputs, in column order.
STATIONS: tuple[str, str, str] = ("left_wheel", "right_wheel", "gear")
#: The wheel output arrays of :class:`DeflectionBlock`, in the column order of the batch output.
WHEEL_FIELDS: tuple[str, ...] = (
    "position",
    "velocity",
    "effort",
    "bending_position",
    "bending_velocity",
    "bending_effort",
)
#: Integrator counters (see the module docstring).
COUNT_REASONS: tuple[str, ...] = (
    "nonfinite",
    "duplicate",
    "out_of_order",
    "time_jump",
    "gap",
    "interval_change",
    "interpolated",
    "jitter",
)
_STREAK = 16  # consecutive off-grid intervals that mean a new sample rate
_RETUNE = 1e-5  # the refined grid interval differs this much (relative): filters re-designed

_TAPS = 4  # numerator length of every output filter (padded with zeros)
_CHUNK = 65536  # samples filtered per pass (cache-sized)
_FIR = _TAPS + 2  # taps of the FIR stage of a chain (a numerator times a partner's denominator)
_FloatArray = NDArray[np.float64]
_ComplexArray = NDArray[np.complex128]
_Response = Callable[[NDArray[np.complex128]], NDArray[np.complex128]]


def _check_number(name: str, value: float, lo: float, hi: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"parameter {name}: expected a number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and lo < v < hi):
        raise ParameterError(f"parameter {name}: must be in ({lo}, {hi}), got {value!r}")
    return v


@dataclass(frozen=True)
class IntegratorOptions:
    """Options of :class:`ModalIntegrator` (SI units)."""

    gap_limit_s: float = 0.005  # intervals longer than this reset the state [s]
    interval_tolerance: float = 0.1  # accepted jitter of the interval, relative [1]
    rigid_highpass_hz: float = 0.2  # corner of the rigid-mode high-pass [Hz]
    rigid_highpass_damping: float = 0.125  # damping ratio of each high-pass section [1]
    band_fraction: float = 0.15  # fitted band, fraction of the sample rate [1]
    jump_confirm_s: float = 1.0  # a jump back resets once the new times go on this long [s]

    def __post_init__(self) -> None:
        _check_number("gap_limit_s", self.gap_limit_s, 0.0)
        _check_number("jump_confirm_s", self.jump_confirm_s, 0.0)
        _check_number("interval_tolerance", self.interval_tolerance, 0.0, 0.5)
        _check_number("rigid_highpass_hz", self.rigid_highpass_hz, 0.0, 10.0)
        _check_number("rigid_highpass_damping", self.rigid_highpass_damping, 0.0, 1.0)
        _check_number("band_fraction", self.band_fraction, 0.0, 0.45)


def fit_numerator(
    poles_s: Sequence[complex],
    response: Callable[[NDArray[np.complex128]], NDArray[np.complex128]],
    interval_s: float,
    band_hz: float,
    taps: int,
    dc_zeros: int = 0,
    dc_gain: float | None = None,
    n_grid: int = 400,
    core: bool = False,
) -> tuple[_FloatArray, _FloatArray]:
    """Discrete filter ``b(z) / a(z)`` with the exact poles ``exp(s T)`` of ``poles_s``.

    ``response(s)`` is the continuous transfer function; the numerator
    ``b(z) = (1 - z^-1)^dc_zeros c(z)``, ``c`` with ``taps`` coefficients, minimises the
    relative error of ``b / a`` against ``response(j w)`` on ``n_grid`` frequencies in
    ``(0, band_hz]``; ``dc_gain`` (if given) is imposed at w = 0. Returns ``(b, a)``, powers of
    ``z^-1`` (with ``core``: ``(c, a)``, the numerator without its DC zeros).
    """
    t = float(interval_s)
    p = np.exp(np.asarray(poles_s, dtype=complex) * t)
    a = np.real(np.poly(p)) if p.size else np.array([1.0])
    w = np.linspace(2.0 * np.pi * band_hz / n_grid, 2.0 * np.pi * band_hz, n_grid)
    z1 = np.exp(-1j * w * t)
    a_z = np.polyval(a[::-1], z1)
    target = response(np.asarray(1j * w, dtype=np.complex128)) * a_z / (1.0 - z1) ** dc_zeros
    basis = z1[:, None] ** np.arange(taps)[None, :]
    weight = 1.0 / np.abs(target)
    rows = [basis.real * weight[:, None], basis.imag * weight[:, None]]
    rhs = [(target * weight).real, (target * weight).imag]
    if dc_gain is not None:
        if dc_zeros:
            raise ValueError("dc_gain needs dc_zeros = 0")
        big = 1e6 * math.sqrt(n_grid)
        gain = dc_gain * float(np.sum(a))
        rows.append(np.full((1, taps), big / abs(gain)))
        rhs.append(np.array([big * math.copysign(1.0, gain)]))
    c = np.linalg.lstsq(np.concatenate(rows), np.concatenate(rhs), rcond=None)[0]
    if core:
        return c, a
    b = c
    for _ in range(dc_zeros):
        b = np.convolve(b, [1.0, -1.0])
    return b, a


@dataclass(frozen=True)
class _Chain:
    """One recursive pass of the filter bank: modes ``lo:hi`` from the complex input Q1 + j Q2.

    The all-pole cascade ``sos`` (second-order sections) runs over ``Q1 + j Q2`` (two real
    signals in one pass); mode r takes ``y_r = g_r1 Re(v) + g_r2 Im(v)`` of its output ``v`` and
    the FIR taps ``disp[r - lo]`` (eta) and ``vel[r - lo]`` (eta') over ``y_r``. Each FIR holds
    the mode's own numerator times the denominators of the other modes in the cascade, so that
    ``b_r / a_r`` is what mode r sees.
    """

    lo: int
    hi: int
    sos: _FloatArray  # (n_sections, 6)
    sos_c: _ComplexArray  # the same as complex (for the sosfilt kernel)
    zi_unit: _FloatArray  # (n_sections, 2): sosfilt state under a unit constant input
    dc_gain: float  # the cascade's static gain (0 with the rigid high-pass)
    disp: tuple[_FloatArray, ...]  # per mode, at most _FIR taps (trailing zeros trimmed)
    vel: tuple[_FloatArray, ...]


@dataclass(frozen=True)
class _Design:
    """Filters of all modes for one sample interval, as they run (see :class:`_Chain`)."""

    interval_s: float
    chains: tuple[_Chain, ...]


def _pad(b: _FloatArray, taps: int = _TAPS) -> _FloatArray:
    if b.size > taps:
        raise AssertionError(f"filter longer than {taps} taps")
    return np.concatenate([b, np.zeros(taps - b.size)])


def _sosfilt_kernel() -> Callable[..., None] | None:
    """scipy's own sosfilt loop without its Python wrapper, if this scipy has it as expected.

    ``scipy.signal.sosfilt`` spends about 23 of its 25 us per call validating and copying (the
    live node filters blocks of a few samples, 2 calls each); its Cython loop
    ``scipy.signal._sosfilt._sosfilt(sos, x, zi)`` filters ``x`` (n, m) and ``zi`` (n, s, 2) in
    place. It is private, so it is used only if it exists, takes those arguments and gives
    bit for bit what ``sosfilt`` gives on a test case; otherwise ``sosfilt`` itself is used.
    """
    try:
        from scipy.signal._sosfilt import _sosfilt as kernel

        sos = np.array([[0.5, 0.2, 0.1, 1.0, -1.2, 0.5], [1.0, -0.3, 0.0, 1.0, 0.4, 0.1]])
        x = np.arange(7) + 1j * np.arange(7)[::-1]
        zi = np.array([[0.1 + 0.2j, -0.3j], [0.5, 0.25 + 1j]])
        want, want_zf = sosfilt(sos, x, zi=zi)
        got, got_zf = x.reshape(1, -1).copy(), zi.reshape(1, 2, 2).copy()
        kernel(sos.astype(np.complex128), got, got_zf)
        if np.array_equal(got[0], want) and np.array_equal(got_zf[0], want_zf):
            return kernel
    except Exception:  # any failure (missing, other signature): the public function
        pass
    return None


_SOSFILT = _sosfilt_kernel()


def _refinement_due(k0: int) -> int:
    """Grid steps from the anchor at which the grid is refined next: 16, 32, 64, ..."""
    return max(16, 1 << k0.bit_length())


def _on_grid(dev: _FloatArray, t: _FloatArray) -> NDArray[np.bool_]:
    """Samples at times ``t`` whose distance ``dev`` from the grid is within float resolution."""
    return np.asarray(dev <= 64.0 * np.spacing(np.abs(t)))


def _refined_interval(
    g: float, anchor_t: float, t_on_grid: float, steps: int, tol: float
) -> float | None:
    """The mean interval over ``steps`` grid steps from the anchor to an on-grid sample, or
    None if it is off the current interval ``g`` by more than half the tolerance."""
    g_new = (t_on_grid - anchor_t) / steps
    return g_new if abs(g_new - g) <= 0.5 * tol * g else None


def _trim(b: _FloatArray) -> _FloatArray:
    """FIR taps without trailing zeros (each costs time in np.convolve), at most _FIR."""
    nz = np.flatnonzero(b)
    out = b[: int(nz[-1]) + 1] if nz.size else b[:1]
    if out.size > _FIR:
        raise AssertionError(f"FIR longer than {_FIR} taps")
    return np.ascontiguousarray(out)


def _chain(
    lo: int, hi: int, sections: list[tuple[_FloatArray, _FloatArray]], disp: list, vel: list
) -> _Chain:
    """A :class:`_Chain` of the sections ``(b, a)`` (each b with at most 3 taps)."""
    sos = np.array([np.concatenate([_pad(b, 3), a]) for b, a in sections])
    dc = 1.0
    for b, a in sections:
        dc *= float(np.sum(b)) / float(np.sum(a))
    return _Chain(
        lo,
        hi,
        sos,
        np.ascontiguousarray(sos, dtype=np.complex128),
        np.asarray(sosfilt_zi(sos), dtype=np.float64),
        dc,
        tuple(_trim(np.asarray(b, dtype=float)) for b in disp),
        tuple(_trim(np.asarray(b, dtype=float)) for b in vel),
    )


def _oscillator_poles(w: float, zeta: float) -> list[complex]:
    wd = w * math.sqrt(1.0 - zeta * zeta)
    return [complex(-zeta * w, wd), complex(-zeta * w, -wd)]


class ModalIntegrator:
    """Streaming response of the modal coordinates to the wheel forces (Q1, Q2).

    ``process(t, q1, q2)`` takes a block of any length and returns the accepted sample times and
    the modal displacements ``eta`` and velocities ``eta'`` (each (n_modes, n)); the state is
    carried between calls, so any split of a record gives the same output (to round-off). Modes
    are in the model's order (two rigid ones first; their outputs high-passed, see the module
    docstring). Counters of rejected, interpolated and reset events: :attr:`counts`.
    """

    def __init__(self, model: WheelsetModel, options: IntegratorOptions | None = None) -> None:
        self.model = model
        self.options = options if options is not None else IntegratorOptions()
        self.n_modes = model.n_dof
        self.n_rigid = model.N_RIGID
        self.omega = np.asarray(model.omega, dtype=float)
        self.zeta = np.asarray(model.modal_damping, dtype=float)
        #: (n_modes, 2): modal force per (Q1, Q2).
        self.participation = np.ascontiguousarray(model.mode_matrix.T @ model.input_matrix)
        self.counts: dict[str, int] = dict.fromkeys(COUNT_REASONS, 0)
        self.resets = 0
        self._streak: list[float] = []  # consecutive off-grid intervals [s]
        self._last_nominal = -math.inf  # grid time of the last accepted sample [s]
        # The sample grid: anchor time, grid steps from it to the last sample, and its interval
        # refined over the run (stamps near 1.8e9 s are floats with 0.24 us steps, so one
        # interval alone is off by up to 1e-3 T at 2 kHz and the grid would drift).
        self._anchor_t = math.nan
        self._anchor_steps = 0
        self._grid_T = math.nan
        self._designs: dict[float, _Design] = {}
        self._design: _Design | None = None
        self._last_t = -math.inf
        self._last_p: complex | None = None  # forces Q1 + j Q2 of the last accepted sample
        # Per chain (see _Chain): the sosfilt state of its cascade over Q1 + j Q2, (1, s, 2).
        self._zc: list[_ComplexArray] = []
        self._hist = np.zeros((self.n_modes, _FIR - 1))  # last y_r (the FIR taps' memory)
        # Samples (t, q1, q2) of an unconfirmed jump back in time, and their first time.
        self._held: list[tuple[_FloatArray, _FloatArray, _FloatArray]] = []
        self._held_first = math.nan
        self._ramp = np.arange(1, 2, dtype=np.float64)  # 1, 2, ... (grown on demand)
        self._dev = np.empty(2)  # work buffer of the fast path
        self._yext = np.empty((self.n_modes, _FIR))  # work buffers of the filters
        self._tmp = np.empty(_FIR)
        self._vbuf = np.empty((1, _FIR), dtype=np.complex128)

    # --- design -----------------------------------------------------------------------------
    def design(self, interval_s: float) -> _Design:
        """The filters for sample interval ``interval_s`` [s] (cached)."""
        key = float(f"{interval_s:.12g}")
        d = self._designs.get(key)
        if d is None:
            d = self._make_design(key)
            if len(self._designs) > 32:
                self._designs.clear()
            self._designs[key] = d
        return d

    def _make_design(self, t: float) -> _Design:
        band = self.options.band_fraction / t
        n = self.n_modes
        a = np.zeros((n, 3))
        disp = np.zeros((n, _TAPS))
        vel = np.zeros((n, _TAPS))
        wh = 2.0 * np.pi * self.options.rigid_highpass_hz
        zh = self.options.rigid_highpass_damping
        ph = _oscillator_poles(wh, zh)

        def osc(w: float, z: float, num_power: int) -> _Response:
            return lambda s: s**num_power / (s * s + 2.0 * z * w * s + w * w)

        for r in range(n):
            if r < self.n_rigid:
                # Output stage of a rigid mode: 1/D (displacement) and s/D (velocity).
                bd, ar = fit_numerator(ph, osc(wh, zh, 0), t, band, 3, dc_gain=1.0 / wh**2)
                bv, _ = fit_numerator(ph, osc(wh, zh, 1), t, band, 3, dc_zeros=1)
            else:
                w, z = float(self.omega[r]), float(self.zeta[r])
                if w * t <= math.pi:
                    poles, taps = _oscillator_poles(w, z), 3
                else:
                    # Above the Nyquist frequency the exact poles alias into the band: the
                    # filter keeps non-oscillating poles and fits the quasi-static response.
                    poles, taps = [complex(-w), complex(-w)], _TAPS
                bd, ar = fit_numerator(poles, osc(w, z, 0), t, band, taps, dc_gain=1.0 / w**2)
                bv, _ = fit_numerator(poles, osc(w, z, 1), t, band, 3, dc_zeros=1)
            a[r] = ar
            disp[r] = _pad(bd)
            vel[r] = _pad(bv)
        pre_c, pre_a = fit_numerator(ph, osc(wh, zh, 2), t, band, 2, dc_zeros=2, core=True)
        # The filters as run: the rigid modes in one chain (the high-pass zeros (1 - z^-1)^2
        # over pre_a, then 1/a; the rest of the high-pass numerator, pre_c, in the FIR), the
        # elastic modes in pairs (1/a_r, then 1/a_s; each FIR times the partner's a).
        chains: list[_Chain] = []
        nr = self.n_rigid
        if nr:
            dc2 = np.array([1.0, -2.0, 1.0])
            chains.append(
                _chain(
                    0,
                    nr,
                    [(dc2, pre_a), (np.ones(1), a[0])],
                    [np.convolve(pre_c, disp[r]) for r in range(nr)],
                    [np.convolve(pre_c, vel[r]) for r in range(nr)],
                )
            )
        for lo in range(nr, n, 2):
            hi = min(lo + 2, n)
            group = range(lo, hi)
            sections = [(np.ones(1), a[r]) for r in group]

            def partners(r: int, group: range = group) -> _FloatArray:
                out = np.ones(1)
                for s in group:
                    if s != r:
                        out = np.convolve(out, a[s])
                return out

            chains.append(
                _chain(
                    lo,
                    hi,
                    sections,
                    [np.convolve(disp[r], partners(r)) for r in group],
                    [np.convolve(vel[r], partners(r)) for r in group],
                )
            )
        return _Design(t, tuple(chains))

    # --- state --------------------------------------------------------------------------------
    @property
    def interval_s(self) -> float | None:
        """Sample interval of the current design [s] (None before the second sample)."""
        return None if self._design is None else self._design.interval_s

    @property
    def held_samples(self) -> int:
        """Samples held after an unconfirmed jump back in time (see the module docstring)."""
        return sum(h[0].size for h in self._held)

    def reset(self) -> None:
        """Forget the state: the next sample starts again from the steady state.

        Held samples of an unconfirmed jump back are dropped too (not counted).
        """
        self._last_t = -math.inf
        self._last_nominal = -math.inf
        self._streak.clear()
        self._last_p = None
        self._held = []
        self._held_first = math.nan

    def _steady_state(self, x: complex) -> None:
        """Filter state for the forces ``x`` = Q1 + j Q2 held constant forever."""
        d = self._design
        if d is None:
            raise AssertionError("no design")
        g = self.participation
        self._zc = []
        for c in d.chains:
            self._zc.append(np.ascontiguousarray((c.zi_unit * x)[None], dtype=np.complex128))
            v = x * c.dc_gain  # the cascade's steady output (0 through the rigid high-pass)
            y = g[c.lo : c.hi, 0] * v.real + g[c.lo : c.hi, 1] * v.imag
            self._hist[c.lo : c.hi] = y[:, None]

    def steady_response(self, q: _FloatArray) -> tuple[_FloatArray, _FloatArray]:
        """(eta, eta') (n_modes,) in the steady state under constant forces ``q`` = (Q1, Q2)."""
        p = self.participation @ np.asarray(q, dtype=float)
        eta = np.zeros(self.n_modes)
        nr = self.n_rigid
        eta[nr:] = p[nr:] / self.omega[nr:] ** 2
        return eta, np.zeros(self.n_modes)

    # --- processing ---------------------------------------------------------------------------
    def process(
        self, t: ArrayLike, q1: ArrayLike, q2: ArrayLike
    ) -> tuple[_FloatArray, _FloatArray, _FloatArray]:
        """Integrate a block: times ``t`` [s], forces ``q1``, ``q2`` [N], each shape (n,).

        Returns ``(t_out, eta, eta_dot)``: the accepted times (m,) and the modal displacements
        and velocities (n_modes, m), one column per accepted input sample.
        """
        ta = np.asarray(t, dtype=np.float64).reshape(-1)
        f1 = np.asarray(q1, dtype=np.float64).reshape(-1)
        f2 = np.asarray(q2, dtype=np.float64).reshape(-1)
        if not ta.size == f1.size == f2.size:
            raise InputError(
                f"integrator input: t, q1, q2 must have the same length, got "
                f"{ta.size}, {f1.size}, {f2.size}"
            )
        n = self.n_modes
        if ta.size == 0:
            return ta, np.zeros((n, 0)), np.zeros((n, 0))
        if self._held:
            return self._process_held(ta, f1, f2)
        if (self._last_p is None or self._design is None) and ta.size > 2:
            # Starting: the first two samples set the state and the design, the rest can then
            # take the fast path (the same output as one pass: the filters are block-invariant).
            head = self._process_block(ta[:2], f1[:2], f2[:2])
            rest = (ta[2:], f1[2:], f2[2:])
            if self._last_p is None or self._design is None:
                return self._join(head, self._process_block(*rest))
            return self._join(head, self.process(*rest))
        if self._last_p is not None and self._design is not None:
            # The usual case first: the block continues the last sample on the grid.
            x = np.empty(ta.size, dtype=np.complex128)  # the forces as Q1 + j Q2
            x.real, x.imag = f1, f2
            fast = self._fast_run(ta, x, self._design.interval_s, self.options.interval_tolerance)
            if fast is not None:
                eta, vel = self._run(*fast)
                return ta, eta, vel
        # A jump back by more than the gap limit: the samples before it are processed, those
        # from it on held until confirmed (a new time base) or refuted (stale samples).
        gap = self.options.gap_limit_s
        last = self._last_t if self._last_p is not None else -math.inf
        t0 = float(ta[0])
        if t0 >= last - gap and (ta.size == 1 or bool(np.all(ta[1:] > ta[:-1]))):
            return self._process_block(ta, f1, f2)  # increasing: no jump back possible
        finite = np.isfinite(ta) & np.isfinite(f1) & np.isfinite(f2)
        ft = np.where(finite, ta, -np.inf)
        running = np.maximum.accumulate(np.concatenate(([last], ft[:-1])))
        jumps = np.flatnonzero(ft < running - gap)
        if jumps.size:
            j = int(jumps[0])
            head = self._process_block(ta[:j], f1[:j], f2[:j])
            return self._join(head, self._process_held(ta[j:], f1[j:], f2[j:]))
        return self._process_block(ta, f1, f2)

    def _join(
        self,
        a: tuple[_FloatArray, _FloatArray, _FloatArray],
        b: tuple[_FloatArray, _FloatArray, _FloatArray],
    ) -> tuple[_FloatArray, _FloatArray, _FloatArray]:
        if a[0].size == 0:
            return b
        if b[0].size == 0:
            return a
        return np.concatenate([a[0], b[0]]), np.hstack([a[1], b[1]]), np.hstack([a[2], b[2]])

    def _process_held(
        self, t: _FloatArray, f1: _FloatArray, f2: _FloatArray
    ) -> tuple[_FloatArray, _FloatArray, _FloatArray]:
        """Samples while a jump back is unconfirmed (``t[0]`` is held or goes on from it)."""
        n_modes = self.n_modes
        empty = (np.empty(0), np.zeros((n_modes, 0)), np.zeros((n_modes, 0)))
        finite = np.isfinite(t) & np.isfinite(f1) & np.isfinite(f2)
        if not finite.all():
            self.counts["nonfinite"] += int(t.size - np.count_nonzero(finite))
            t, f1, f2 = t[finite], f1[finite], f2[finite]
        n = t.size
        if n == 0:
            return empty
        later = np.flatnonzero(t > self._last_t)
        cont = int(later[0]) if later.size else n  # the old time base goes on from here
        first = self._held_first if self._held else float(t[0])
        span = np.maximum.accumulate(t[:cont]) - first
        confirmed = np.flatnonzero(span >= self.options.jump_confirm_s)
        if confirmed.size:  # a new time base: start afresh with the held samples
            k = int(confirmed[0]) + 1
            held = [*self._held, (t[:k], f1[:k], f2[:k])]
            rows = [np.concatenate(parts) for parts in zip(*held, strict=True)]
            self.reset()
            self.counts["time_jump"] += 1
            self.resets += 1
            out = self.process(rows[0], rows[1], rows[2])
            return self._join(out, self.process(t[k:], f1[k:], f2[k:])) if k < n else out
        if cont < n:  # the old time base goes on: the held samples were stale
            self.counts["out_of_order"] += self.held_samples + cont
            self._held = []
            self._held_first = math.nan
            return self.process(t[cont:], f1[cont:], f2[cont:])
        if not self._held:
            self._held_first = first
        self._held.append((t.copy(), f1.copy(), f2.copy()))
        return empty

    def _process_block(
        self, ta: _FloatArray, f1: _FloatArray, f2: _FloatArray
    ) -> tuple[_FloatArray, _FloatArray, _FloatArray]:
        """Samples on the current time base (no jump back beyond the gap limit)."""
        n = self.n_modes
        if ta.size == 0:
            return ta, np.zeros((n, 0)), np.zeros((n, 0))
        x = np.empty(ta.size, dtype=np.complex128)  # the forces as Q1 + j Q2
        x.real, x.imag = f1, f2
        runs = self._runs(ta, f1, f2, x)
        outs = [self._run(*run) for run in runs]
        if not outs:
            return np.empty(0), np.zeros((n, 0)), np.zeros((n, 0))
        if len(outs) == 1:
            return runs[0].t, outs[0][0], outs[0][1]
        return (
            np.concatenate([r.t for r in runs]),
            np.hstack([o[0] for o in outs]),
            np.hstack([o[1] for o in outs]),
        )

    def _runs(
        self, t: _FloatArray, f1: _FloatArray, f2: _FloatArray, p: _ComplexArray
    ) -> list[_Run]:
        """Screen a block and split it into runs on one uniform grid (vectorised).

        Non-finite samples are dropped first (they do not move the time reference); a backward
        jump beyond the gap limit splits the block (a safeguard: :meth:`process` takes such
        jumps out first and holds them); duplicates and out-of-order samples are those not
        later than every earlier time.
        """
        opts = self.options
        tol = opts.interval_tolerance
        design_T = self._design.interval_s if self._design is not None else math.nan
        if self._last_p is not None and self._design is not None:
            fast = self._fast_run(t, p, design_T, tol)
            if fast is not None:
                return [fast]
        finite = np.isfinite(t) & np.isfinite(f1) & np.isfinite(f2)
        if not finite.all():
            self.counts["nonfinite"] += int(t.size - np.count_nonzero(finite))
            t, p = t[finite], p[finite]
        runs: list[_Run] = []
        have_prev = self._last_p is not None
        last = self._last_t if have_prev else -math.inf
        T = design_T
        while t.size:
            # Split at the first backward jump beyond the gap limit (a looped bag).
            before = np.maximum.accumulate(np.concatenate([[last], t[:-1]]))
            jump = np.flatnonzero(t < before - opts.gap_limit_s)
            cut = int(jump[0]) if jump.size else t.size
            part_t, part_p = t[:cut], p[:cut]
            later = part_t > before[:cut]
            if not later.all():
                dup = int(np.count_nonzero(part_t == before[:cut]))
                self.counts["duplicate"] += dup
                self.counts["out_of_order"] += int(part_t.size - np.count_nonzero(later)) - dup
                part_t, part_p = part_t[later], part_p[later]
            last, T, have_prev = self._split_uniform(part_t, part_p, last, T, have_prev, runs, tol)
            if cut < t.size:
                self.counts["time_jump"] += 1
                self.resets += 1
                have_prev, last = False, -math.inf
            t, p = t[cut:], p[cut:]
        return runs

    def _fast_run(
        self, t: _FloatArray, p: _ComplexArray, design_T: float, tol: float
    ) -> _Run | None:
        """The block as one run if it continues the last sample on the grid (the usual case).

        Every sample one grid step after the previous within the tolerance, all finite, the
        design tuned to the grid; grid refinements due in the block (see the module docstring)
        are made here exactly as :meth:`_split_uniform` makes them, unless one needs a re-tune.
        None (and nothing changed): the general path has to split the block.
        """
        g = self._grid_T
        if not abs(g - design_T) <= _RETUNE * design_T:
            return None
        anchor = self._anchor_t
        k0 = self._anchor_steps
        n = t.size
        # Grid times from the anchor (not accumulated: near 1.8e9 s each addition rounds).
        if self._ramp.size < n:
            self._ramp = np.arange(1, max(n, 2 * self._ramp.size) + 1, dtype=np.float64)
            self._dev = np.empty(2 * self._ramp.size)
        steps = np.add(self._ramp[:n], float(k0), out=self._dev[n : 2 * n])  # 1 .. n steps on
        dev = np.multiply(steps, g, out=self._dev[:n])
        dev += anchor
        np.subtract(t, dev, out=dev)
        np.abs(dev, out=dev)
        # (NaN anywhere fails both tests; a finite sum means finite forces.)
        if not (float(dev.max()) <= tol * g and math.isfinite(float(np.sum(p.view(np.float64))))):
            return None
        j = 0  # samples before j are on the grid g (refined up to there)
        while True:
            j_due = j + (_refinement_due(k0) - k0) - 1
            if j_due >= n:
                break
            # The first sample from the due one on that lies on the grid to float resolution
            # (looked for near the due one first: it usually is the due one).
            hit = np.empty(0, dtype=np.intp)
            for lo, hi in ((j_due, min(n, j_due + 64)), (j_due + 64, n)):
                if lo < hi:
                    hit = lo + np.flatnonzero(_on_grid(dev[lo:hi], t[lo:hi]))
                    if hit.size:
                        break
            if not hit.size:
                break
            j_ref = int(hit[0])
            k_ref = k0 + (j_ref - j) + 1
            g_new = _refined_interval(g, anchor, float(t[j_ref]), k_ref, tol)
            if g_new is not None:
                if not abs(g_new - design_T) <= _RETUNE * design_T:
                    return None  # a re-tune: the general path splits the run there
                g = g_new
                rest = slice(j_ref + 1, n)
                dev[rest] = np.abs(t[rest] - (anchor + steps[rest] * g))
                if not bool(np.all(dev[rest] <= tol * g)):
                    return None
            k0, j = k_ref, j_ref + 1
        self._grid_T = g
        self._anchor_steps = self._anchor_steps + n
        self._last_nominal = anchor + float(self._anchor_steps) * g
        return _Run(t, p, None, None, design_T)

    def _split_uniform(
        self,
        t: _FloatArray,
        p: _ComplexArray,
        last: float,
        T: float,
        have_prev: bool,
        runs: list[_Run],
        tol: float,
    ) -> tuple[float, float, bool]:
        """Split strictly increasing samples into runs; returns the new (last, T, have_prev).

        Each interval is placed on the grid as m = max(1, round(dt / T)) steps (m > 1: missing
        samples, interpolated). An interval off the grid by more than ``tol`` T is jitter
        (counted, still placed on the grid); ``_STREAK`` off-grid intervals in a row that agree
        with each other mean the rate has changed: the filters are re-designed for their median.
        """
        gap = self.options.gap_limit_s
        n = t.size
        i = 0
        while i < n:
            mode: str | None = None
            if not have_prev:
                mode = "start"
            else:
                d0 = float(t[i]) - last
                if d0 > gap:
                    self.counts["gap"] += 1
                    self.resets += 1
                    mode = "start"
                elif not math.isfinite(T):
                    mode, T = "redesign", d0  # second sample of the record
            run_mode = mode
            if mode is None and have_prev and abs(self._grid_T - T) > _RETUNE * T:
                # The refined grid interval: re-designed filters, state kept (no transient).
                run_mode, T = "retune", self._grid_T
            parts: list[NDArray[np.intp]] = []
            if mode is not None:
                self._streak.clear()
                parts.append(np.ones(1, dtype=np.intp))
                j, prev, nom = i + 1, float(t[i]), float(t[i])
                self._anchor_t, self._anchor_steps, self._grid_T = float(t[i]), 0, T
            else:
                j, prev, nom = i, last, self._last_nominal
            next_mode: str | None = None
            next_T = T
            while j < n and math.isfinite(T):
                G = self._grid_T
                hi = min(n, j + 8192)
                seg = t[j:hi]
                dt = np.diff(np.concatenate([[prev], seg]))
                # Grid steps from the nominal (grid) time of the previous sample: jitter does
                # not accumulate, missing samples show as steps > 1.
                k0 = self._anchor_steps
                anchor = self._anchor_t
                idx = np.rint((seg - anchor) / G)  # grid steps from the anchor
                m = np.maximum(np.diff(np.concatenate([[float(k0)], idx])), 1.0)
                csf = k0 + np.cumsum(m)
                nominal = anchor + csf * G
                jit = np.abs(seg - nominal) > tol * G
                gaps = np.flatnonzero(dt > gap)
                upto = int(gaps[0]) if gaps.size else dt.size
                # The grid interval is refined at the first sample 16, 32, 64 ... steps from
                # the anchor that is on the grid to float resolution (not jittered): the same
                # samples whatever the blocks.
                cs = csf[:upto]
                exact = _on_grid(np.abs(seg[:upto] - nominal[:upto]), seg[:upto])
                ref = np.flatnonzero((cs >= _refinement_due(k0)) & exact)
                k_ref = int(ref[0]) if ref.size else -1
                if k_ref >= 0:
                    upto = k_ref + 1
                k_redesign = self._streak_scan(jit, dt, upto)
                stop = upto if k_redesign is None else k_redesign
                self.counts["jitter"] += int(np.count_nonzero(jit[:stop]))
                self.counts["jitter"] += 0 if k_redesign is None else 1
                if stop:
                    parts.append(m[:stop].astype(np.intp))
                    prev = float(t[j + stop - 1])
                    nom = float(nominal[stop - 1])
                    self._anchor_steps = int(cs[stop - 1])
                    if k_redesign is None and k_ref == stop - 1:
                        self._last_nominal = nom
                        self._refine_grid(0, float(seg[k_ref]))
                        nom = self._last_nominal
                j += stop
                if k_redesign is None and abs(self._grid_T - T) > _RETUNE * T:
                    break  # re-tune from the next sample on
                if k_redesign is not None:
                    self.counts["interval_change"] += 1
                    next_mode, next_T = "redesign", float(np.median(self._streak))
                    self._streak.clear()
                    break
                if stop < dt.size:
                    break  # a gap: the next run starts there
            if j > i:
                steps = np.concatenate(parts)
                self.counts["interpolated"] += int(np.sum(steps - 1))
                uniform = bool(np.all(steps == 1))
                runs.append(_Run(t[i:j], p[i:j], None if uniform else steps, run_mode, T))
                last = float(t[j - 1])
                self._last_nominal = nom
                have_prev = True
            if next_mode == "redesign" and j < n:
                # The sample that completed the streak starts a run at the new interval.
                T = next_T
                runs.append(_Run(t[j : j + 1], p[j : j + 1], None, "redesign", T))
                last = self._last_nominal = float(t[j])
                self._anchor_t, self._anchor_steps, self._grid_T = last, 0, T
                j += 1
            i = j
        return last, T, have_prev

    def _refine_grid(self, steps: int, t_on_grid: float) -> None:
        """``steps`` more grid steps to an on-grid sample at ``t_on_grid`` [s]: refine the grid.

        The grid interval becomes the mean interval since the anchor (once 16 steps long), and
        the last nominal time moves onto the refined grid.
        """
        self._anchor_steps += steps
        k = self._anchor_steps
        if k >= 16 and math.isfinite(self._anchor_t):
            tol = self.options.interval_tolerance
            g = _refined_interval(self._grid_T, self._anchor_t, t_on_grid, k, tol)
            if g is not None:
                self._grid_T = g
                self._last_nominal = self._anchor_t + k * g

    def _streak_scan(self, jit: NDArray[np.bool_], dt: _FloatArray, upto: int) -> int | None:
        """Track consecutive off-grid intervals; index (< upto) where a re-design is due.

        Due when the last ``_STREAK`` intervals were all off the grid and agree with their
        median within the tolerance (a new rate, not random jitter).
        """
        if not jit[:upto].any():
            if upto:
                self._streak.clear()
            return None
        tol = self.options.interval_tolerance
        for k in range(upto):
            if jit[k]:
                self._streak.append(float(dt[k]))
                if len(self._streak) >= _STREAK:
                    # A new rate only if the intervals agree with each other (not jitter).
                    med = float(np.median(self._streak))
                    if max(abs(d - med) for d in self._streak) <= tol * med:
                        return k
                    del self._streak[0]
            else:
                self._streak.clear()
        return None

    def _run(
        self,
        t: _FloatArray,
        p: _ComplexArray,
        steps: NDArray[np.intp] | None,
        restart: str | None,
        interval_s: float,
    ) -> tuple[_FloatArray, _FloatArray]:
        """Filter one run; returns (eta, eta') at its samples."""
        head: tuple[_FloatArray, _FloatArray] | None = None
        if restart == "start":
            # First sample of a record or after a reset: the steady state under its force.
            first = complex(p[0])
            head = self.steady_response(np.array([first.real, first.imag]))
            self._last_p = first
            self._last_t = float(t[0])
            if self._design is not None:
                self._steady_state(first)
            p, t = p[1:], t[1:]
            if steps is not None:
                steps = steps[1:]
            if p.size == 0:
                return head[0][:, None], head[1][:, None]
        elif restart == "retune":
            self._design = self.design(interval_s)
        elif restart == "redesign":
            if self._last_p is None:
                raise AssertionError("redesign without a previous sample")
            self._design = self.design(interval_s)
            self._steady_state(self._last_p)
        eta, vel = self._filter(p, steps)
        self._last_p = complex(p[-1])
        self._last_t = float(t[-1])
        if head is not None:
            return np.hstack([head[0][:, None], eta]), np.hstack([head[1][:, None], vel])
        return eta, vel

    def _filter(
        self, q: _ComplexArray, steps: NDArray[np.intp] | None
    ) -> tuple[_FloatArray, _FloatArray]:
        """Run the filters from the current state over the forces ``q`` = Q1 + j Q2 (m,).

        ``steps``: grid steps from the previous sample to each sample (None: all 1); over
        missing samples the force is interpolated linearly.
        """
        d = self._design
        if d is None or self._last_p is None:
            raise AssertionError("filter without state")
        sel: NDArray[np.intp] | None = None
        if steps is not None:
            pos = np.cumsum(steps)
            grid = np.arange(1, int(pos[-1]) + 1)
            xp = np.concatenate([[0], pos])
            x = np.empty(grid.size, dtype=np.complex128)
            last = self._last_p
            x.real = np.interp(grid, xp, np.concatenate([[last.real], q.real]))
            x.imag = np.interp(grid, xp, np.concatenate([[last.imag], q.imag]))
            sel = pos - 1
        else:
            x = q
        m = x.size
        n = self.n_modes
        eta = np.empty((n, m))
        vel = np.empty((n, m))
        # In chunks that stay in the cache (long blocks were up to 2x slower per sample).
        for lo in range(0, m, _CHUNK):
            hi = min(m, lo + _CHUNK)
            self._filter_chunk(d, x[lo:hi], eta[:, lo:hi], vel[:, lo:hi])
        if sel is not None:
            eta, vel = eta[:, sel], vel[:, sel]
        return eta, vel

    def _filter_chunk(
        self, d: _Design, x: _ComplexArray, eta: _FloatArray, vel: _FloatArray
    ) -> None:
        """The filters over ``x`` (m,) from the current state, into ``eta``, ``vel`` (n, m)."""
        m = x.size
        n = self.n_modes
        k = _FIR - 1
        g = self.participation
        # Each chain: one pass of its all-pole cascade over Q1 + j Q2 (sosfilt, carried state),
        # y_r = g_r1 Re(v) + g_r2 Im(v) per mode, then the short FIRs of eta and eta' over y_r.
        # Work buffers kept between calls (fresh ones each block cost page faults).
        if self._yext.shape[1] < k + m:
            self._yext = np.empty((n, k + max(m, 2 * (self._yext.shape[1] - k))))
            self._tmp = np.empty(self._yext.shape[1])
        yext = self._yext[:, : k + m]
        tmp = self._tmp[:m]
        yext[:, :k] = self._hist
        if self._vbuf.shape[1] < m:
            self._vbuf = np.empty((1, max(m, 2 * self._vbuf.shape[1])), dtype=np.complex128)
        vbuf = self._vbuf[:, :m]
        for i, c in enumerate(d.chains):
            if _SOSFILT is not None:  # in place, on a copy of the input
                np.copyto(vbuf[0], x)
                _SOSFILT(c.sos_c, vbuf, self._zc[i])
                v = vbuf[0]
            else:
                v, zf = sosfilt(c.sos, x, zi=self._zc[i][0])
                self._zc[i] = np.ascontiguousarray(zf[None])
            # y_r = g_r1 Re(v) + g_r2 Im(v), straight into the FIRs' input rows (elementwise:
            # the same rounding whatever the block length).
            vr, vi = v.real, v.imag
            for r in range(c.lo, c.hi):
                y = yext[r, k:]
                np.multiply(vr, g[r, 0], out=y)
                np.multiply(vi, g[r, 1], out=tmp)
                y += tmp
        for c in d.chains:
            for j, r in enumerate(range(c.lo, c.hi)):
                bd, bv = c.disp[j], c.vel[j]
                eta[r] = np.convolve(yext[r, k + 1 - bd.size :], bd, "valid")
                vel[r] = np.convolve(yext[r, k + 1 - bv.size :], bv, "valid")
        self._hist = yext[:, m:].copy()


class _Run(NamedTuple):
    """A run of samples on one uniform grid (see :meth:`ModalIntegrator._runs`)."""

    t: _FloatArray
    p: _ComplexArray  # the forces Q1 + j Q2
    steps: NDArray[np.intp] | None
    restart: str | None
    interval_s: float


# --- the deflection pipeline ------------------------------------------------------------------
def batch_labels() -> tuple[str, ...]:
    """Column labels of the deflection batch output: ``t`` then ``<station>.<field>``.

    Stations :data:`STATIONS`, fields :data:`WHEEL_FIELDS` (19 columns).
    """
    return ("t", *(f"{s}.{f}" for f in WHEEL_FIELDS for s in STATIONS))


@dataclass(frozen=True)
class DeflectionOptions:
    """Node-independent options of :class:`DeflectionPipeline` (SI units).

    ``pair_tolerance_s``: left/right samples closer than this in time are paired (keep it below
    half the sample interval). ``pair_horizon_s``: how long an unpaired sample waits.
    ``profile_stations``: axle stations x [m] of the profile (empty: ``profile_points`` evenly
    spaced from 0 to l). ``profile_interval_s``: data-time spacing of the profiles (0: every
    sample, None: no profiles).
    """

    integrator: IntegratorOptions = IntegratorOptions()
    pair_tolerance_s: float = 1e-4
    pair_horizon_s: float = 0.5
    profile_stations: tuple[float, ...] = ()
    profile_points: int = 21
    profile_interval_s: float | None = 0.05

    def __post_init__(self) -> None:
        _check_number("pair_tolerance_s", self.pair_tolerance_s, 0.0)
        _check_number("pair_horizon_s", self.pair_horizon_s, self.pair_tolerance_s)
        if self.profile_interval_s is not None and self.profile_interval_s != 0.0:
            _check_number("profile_interval_s", self.profile_interval_s, 0.0)
        n = self.profile_points
        if isinstance(n, bool) or not isinstance(n, int) or not 2 <= n <= 1000:
            raise ParameterError(f"parameter profile_points: expected 2..1000, got {n!r}")
        for x in self.profile_stations:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise ParameterError(
                    f"parameter profile_stations: expected numbers, got {self.profile_stations!r}"
                )


@dataclass(frozen=True)
class DeflectionProfile:
    """Elastic deflection along the axle at some samples.

    ``t`` (m,) [s], ``x`` (S,) [m]; ``position`` [m], ``velocity`` [m/s] and ``effort``
    (bending moment EI w'') [N m], each (m, S).
    """

    t: _FloatArray
    x: _FloatArray
    position: _FloatArray
    velocity: _FloatArray
    effort: _FloatArray

    def __len__(self) -> int:
        return int(self.t.size)


@dataclass(frozen=True)
class DeflectionBlock:
    """Outputs of :class:`DeflectionPipeline` for a block of accepted samples.

    ``t`` (n,) [s]; each field of :data:`WHEEL_FIELDS` is (n, 3), columns :data:`STATIONS`:
    ``position`` total displacement [m] (rigid part high-passed), ``velocity`` [m/s],
    ``effort`` bending moment EI w'' [N m]; ``bending_*``: the elastic (bending) part only (the
    bending moment is all elastic). ``profile``: the profiles due in this block.
    """

    t: _FloatArray
    position: _FloatArray
    velocity: _FloatArray
    effort: _FloatArray
    bending_position: _FloatArray
    bending_velocity: _FloatArray
    bending_effort: _FloatArray
    profile: DeflectionProfile

    def __len__(self) -> int:
        return int(self.t.size)

    def columns(self) -> _FloatArray:
        """(n, 19) matrix in the column order of :func:`batch_labels`."""
        parts = [self.t[:, None]] + [getattr(self, f) for f in WHEEL_FIELDS]
        return np.hstack(parts)


class DeflectionPipeline:
    """Forces in, deflections out: the core of the deflection node and of the offline replay.

    Construction: ``DeflectionPipeline(wheelset, model_params, options)`` (or pass a built
    ``model``). Input, either:

    - ``process(t, q1, q2)``: blocks of paired samples (a batch message, or a bag's batch
      topic): times [s], left and right wheel forces [N], each (n,);
    - ``push(channel, t, value)``: separate samples of ``"left"`` or ``"right"`` (per-sample
      messages), paired by time within ``pair_tolerance_s`` (:class:`SampleAligner`).

    Both return a :class:`DeflectionBlock` (possibly empty). State is carried between calls:
    the same record gives the same numbers whatever the blocks. Counters: :attr:`health`
    (per-channel samples, rates, gaps, pairing rejections), :attr:`integrator` ``.counts``
    (non-finite, duplicate, out-of-order, gaps, resets ...), both in :meth:`key_values`.
    """

    def __init__(
        self,
        wheelset: WheelsetParams,
        model_params: ModelParams | None = None,
        options: DeflectionOptions | None = None,
        model: WheelsetModel | None = None,
    ) -> None:
        self.options = options if options is not None else DeflectionOptions()
        self.model = model if model is not None else build_model(wheelset, model_params)
        ws = self.model.wheelset
        opts = self.options
        self.integrator = ModalIntegrator(self.model, opts.integrator)
        self.health = InputHealth(["left", "right"], gap_limit_s=opts.integrator.gap_limit_s)
        self.aligner = SampleAligner(
            ["left", "right"], opts.pair_tolerance_s, opts.pair_horizon_s, health=self.health
        )
        length = ws.axle_length
        if opts.profile_stations:
            xs = np.asarray(opts.profile_stations, dtype=float)
            bad = xs[(xs < 0.0) | (xs > length)]
            if bad.size:
                raise ParameterError(
                    f"parameter profile_stations: station off the axle (0..{length} m), "
                    f"got {float(bad[0])!r}"
                )
        else:
            xs = np.linspace(0.0, length, opts.profile_points)
        self.profile_x = xs
        nr = self.model.N_RIGID
        phi = self.model.mode_matrix
        ei = ws.bending_stiffness
        stations = [ws.left_wheel_x, ws.right_wheel_x, ws.gear_position]

        def rows(x: Sequence[float] | _FloatArray, deriv: int, elastic: bool) -> _FloatArray:
            r = self.model.output_rows(np.asarray(x, dtype=float), deriv) @ phi
            if elastic:
                r[:, :nr] = 0.0
            return np.ascontiguousarray(r)

        w_tot, w_el = rows(stations, 0, False), rows(stations, 0, True)
        m_el = ei * rows(stations, 2, True)
        #: eta -> [position, effort, bending_position] (9, n); eta' -> [velocity, bending_vel].
        self._c_eta = np.vstack([w_tot, m_el, w_el])
        self._c_vel = np.vstack([w_tot, w_el])
        self._p_w = rows(xs, 0, True)
        self._p_m = ei * rows(xs, 2, True)
        self._next_profile_k = -math.inf

    # --- input ------------------------------------------------------------------------------
    def process(self, t: ArrayLike, q1: ArrayLike, q2: ArrayLike) -> DeflectionBlock:
        """Paired samples: times [s] and left/right forces [N], each (n,)."""
        tt, eta, vel = self.integrator.process(t, q1, q2)
        if tt.size:
            self.health.accepted("left", tt)
            self.health.accepted("right", tt)
        return self._outputs(tt, eta, vel)

    def push(self, channel: str, t: ArrayLike, value: ArrayLike) -> DeflectionBlock:
        """Samples of one wheel (``"left"`` or ``"right"``): times [s] and forces [N]."""
        rows = self.aligner.push(channel, t, value)
        if len(rows) == 0:
            return self._outputs(rows.t, np.zeros((self.integrator.n_modes, 0)), _EMPTY_2D)
        tt, eta, vel = self.integrator.process(rows.t, rows.values[:, 0], rows.values[:, 1])
        return self._outputs(tt, eta, vel)

    def reset(self) -> None:
        """Forget the state (integrator and pairing)."""
        self.integrator.reset()
        self.aligner.reset()
        self._next_profile_k = -math.inf

    def key_values(self) -> list[tuple[str, str]]:
        """Diagnostics pairs: input health, integrator counters, sample interval."""
        out = self.health.key_values()
        out.extend((f"integrator.{k}", str(v)) for k, v in self.integrator.counts.items())
        out.append(("integrator.resets", str(self.integrator.resets)))
        out.append(("integrator.held", str(self.integrator.held_samples)))
        out.append(("aligner.held", str(sum(self.aligner.held.values()))))
        dt = self.integrator.interval_s
        out.append(("sample_rate_hz", f"{1.0 / dt:.3f}" if dt else "0"))
        return out

    @property
    def rejected_total(self) -> int:
        """Samples rejected or dropped so far (pairing and integrator)."""
        c = self.integrator.counts
        integ = c["nonfinite"] + c["duplicate"] + c["out_of_order"]
        return self.health.rejected_total + integ

    # --- output -----------------------------------------------------------------------------
    def _outputs(self, t: _FloatArray, eta: _FloatArray, vel: _FloatArray) -> DeflectionBlock:
        n = t.size
        if n == 0:
            e3 = np.zeros((0, 3))
            s = self.profile_x.size
            prof = DeflectionProfile(
                np.empty(0), self.profile_x, np.zeros((0, s)), np.zeros((0, s)), np.zeros((0, s))
            )
            return DeflectionBlock(np.empty(0), e3, e3, e3, e3, e3, e3, prof)
        ye = (self._c_eta @ eta).T  # (n, 9)
        yv = (self._c_vel @ vel).T  # (n, 6)
        return DeflectionBlock(
            t,
            ye[:, 0:3],
            yv[:, 0:3],
            ye[:, 3:6],
            ye[:, 6:9],
            yv[:, 3:6],
            ye[:, 3:6],
            self._profile(t, eta, vel),
        )

    def _profile(self, t: _FloatArray, eta: _FloatArray, vel: _FloatArray) -> DeflectionProfile:
        dt = self.options.profile_interval_s
        if dt is None:
            idx = np.empty(0, dtype=np.intp)
        elif dt > 0.0:
            k = np.floor(t / dt)
            prev = np.concatenate([[self._next_profile_k], k[:-1]])
            idx = np.flatnonzero(k != prev)
            if t.size:
                self._next_profile_k = float(k[-1])
        else:
            idx = np.arange(t.size)
        e, v = eta[:, idx], vel[:, idx]
        return DeflectionProfile(
            t[idx], self.profile_x, (self._p_w @ e).T, (self._p_w @ v).T, (self._p_m @ e).T
        )


_EMPTY_2D = np.zeros((0, 0))
