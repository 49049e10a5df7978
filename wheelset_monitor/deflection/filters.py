"""Filter design of the modal integrator: exact poles, fitted numerators, the filter chains.

See :mod:`wheelset_monitor.deflection.integrator` for how the filters run. Pure functions of the
sample interval and the modal parameters (no state).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.signal import sosfilt_zi

__all__ = ["Chain", "Design", "fit_numerator", "make_design", "oscillator_poles"]

TAPS = 4  # numerator length of every output filter (padded with zeros)
FIR = TAPS + 2  # taps of the FIR stage of a chain (a numerator times a partner's denominator)
_FloatArray = NDArray[np.float64]
_ComplexArray = NDArray[np.complex128]
_Response = Callable[[NDArray[np.complex128]], NDArray[np.complex128]]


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
class Chain:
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
    disp: tuple[_FloatArray, ...]  # per mode, at most FIR taps (trailing zeros trimmed)
    vel: tuple[_FloatArray, ...]


@dataclass(frozen=True)
class Design:
    """Filters of all modes for one sample interval, as they run (see :class:`Chain`)."""

    interval_s: float
    chains: tuple[Chain, ...]


def _pad(b: _FloatArray, taps: int = TAPS) -> _FloatArray:
    if b.size > taps:
        raise AssertionError(f"filter longer than {taps} taps")
    return np.concatenate([b, np.zeros(taps - b.size)])


def _trim(b: _FloatArray) -> _FloatArray:
    """FIR taps without trailing zeros (each costs time in np.convolve), at most FIR."""
    nz = np.flatnonzero(b)
    out = b[: int(nz[-1]) + 1] if nz.size else b[:1]
    if out.size > FIR:
        raise AssertionError(f"FIR longer than {FIR} taps")
    return np.ascontiguousarray(out)


def _chain(
    lo: int,
    hi: int,
    sections: list[tuple[_FloatArray, _FloatArray]],
    disp: list[_FloatArray],
    vel: list[_FloatArray],
) -> Chain:
    """A :class:`Chain` of the sections ``(b, a)`` (each b with at most 3 taps)."""
    sos = np.array([np.concatenate([_pad(b, 3), a]) for b, a in sections])
    dc = 1.0
    for b, a in sections:
        dc *= float(np.sum(b)) / float(np.sum(a))
    return Chain(
        lo,
        hi,
        sos,
        np.ascontiguousarray(sos, dtype=np.complex128),
        np.asarray(sosfilt_zi(sos), dtype=np.float64),
        dc,
        tuple(_trim(np.asarray(b, dtype=float)) for b in disp),
        tuple(_trim(np.asarray(b, dtype=float)) for b in vel),
    )


def oscillator_poles(w: float, zeta: float) -> list[complex]:
    wd = w * math.sqrt(1.0 - zeta * zeta)
    return [complex(-zeta * w, wd), complex(-zeta * w, -wd)]


def make_design(
    interval_s: float,
    omega: _FloatArray,
    zeta: _FloatArray,
    n_rigid: int,
    band_fraction: float,
    highpass_hz: float,
    highpass_damping: float,
) -> Design:
    """The filters of all modes (natural frequencies ``omega`` [rad/s], damping ratios
    ``zeta``, the ``n_rigid`` rigid ones first) for the sample interval ``interval_s`` [s]."""
    t = float(interval_s)
    band = band_fraction / t
    n = int(omega.size)
    a = np.zeros((n, 3))
    disp = np.zeros((n, TAPS))
    vel = np.zeros((n, TAPS))
    wh = 2.0 * np.pi * highpass_hz
    zh = highpass_damping
    ph = oscillator_poles(wh, zh)

    def osc(w: float, z: float, num_power: int) -> _Response:
        return lambda s: s**num_power / (s * s + 2.0 * z * w * s + w * w)

    for r in range(n):
        if r < n_rigid:
            # Output stage of a rigid mode: 1/D (displacement) and s/D (velocity).
            bd, ar = fit_numerator(ph, osc(wh, zh, 0), t, band, 3, dc_gain=1.0 / wh**2)
            bv, _ = fit_numerator(ph, osc(wh, zh, 1), t, band, 3, dc_zeros=1)
        else:
            w, z = float(omega[r]), float(zeta[r])
            if w * t <= math.pi:
                poles, taps = oscillator_poles(w, z), 3
            else:
                # Above the Nyquist frequency the exact poles alias into the band: the
                # filter keeps non-oscillating poles and fits the quasi-static response.
                poles, taps = [complex(-w), complex(-w)], TAPS
            bd, ar = fit_numerator(poles, osc(w, z, 0), t, band, taps, dc_gain=1.0 / w**2)
            bv, _ = fit_numerator(poles, osc(w, z, 1), t, band, 3, dc_zeros=1)
        a[r] = ar
        disp[r] = _pad(bd)
        vel[r] = _pad(bv)
    pre_c, pre_a = fit_numerator(ph, osc(wh, zh, 2), t, band, 2, dc_zeros=2, core=True)
    # The filters as run: the rigid modes in one chain (the high-pass zeros (1 - z^-1)^2
    # over pre_a, then 1/a; the rest of the high-pass numerator, pre_c, in the FIR), the
    # elastic modes in pairs (1/a_r, then 1/a_s; each FIR times the partner's a).
    chains: list[Chain] = []
    nr = n_rigid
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
    return Design(t, tuple(chains))
