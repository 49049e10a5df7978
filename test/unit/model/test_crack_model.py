"""The crack model against independent references: the compliance's closed-form shallow limit
and an independent numerical integration, the zero-length spring against a short span of
reduced EI, the cracked uniform beam's frequency equation (free-free and simply supported),
the kink-Ritz reduction and the assumed-modes model against the FE reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.integrate import dblquad
from scipy.optimize import brentq

from wheelset_monitor.config.params import ModelParams, WheelsetParams, with_changes
from wheelset_monitor.errors import ParameterError
from wheelset_monitor.model.crack import (
    CrackedAssumedModesModel,
    CrackedFiniteElementModel,
    KinkRitz,
    crack_compliance,
    dimensionless_compliance,
    parse_crack,
    shallow_crack_compliance,
)
from wheelset_monitor.model.fe import FiniteElementModel
from wheelset_monitor.model.modal import AssumedModesModel

WS = WheelsetParams()
EI = WS.bending_stiffness


def comp(d: float) -> float:
    return crack_compliance(d, WS.axle_diameter, WS.youngs_modulus)


def test_compliance_tends_to_the_shallow_closed_form() -> None:
    for d, tol in ((1e-4, 3e-4), (1e-3, 3e-3)):
        ratio = comp(d) / shallow_crack_compliance(d, WS.axle_diameter, WS.youngs_modulus)
        assert ratio == pytest.approx(1.0, abs=tol)
    # deeper cracks fall below the shallow law (the front's curvature, the factor's growth)
    assert comp(0.2) < shallow_crack_compliance(0.2, WS.axle_diameter, WS.youngs_modulus)


def test_compliance_against_an_independent_integration() -> None:
    def f_tada(s: float) -> float:
        t = 0.5 * math.pi * s
        return math.sqrt(math.tan(t) / t) * (0.923 + 0.199 * (1 - math.sin(t)) ** 4) / math.cos(t)

    for d in (0.05, 0.2, 0.35, 0.45):
        e = 1 - 2 * d
        b = math.sqrt(1 - e * e)
        val, _ = dblquad(
            lambda al, xi: (1 - xi * xi) * al * f_tada(al / (2 * math.sqrt(1 - xi * xi))) ** 2,
            -b, b, 0.0, lambda xi, e=e: math.sqrt(1 - xi * xi) - e,
            epsabs=1e-13, epsrel=1e-10,
        )  # fmt: skip
        assert dimensionless_compliance(d) == pytest.approx(val, rel=1e-6)


def test_zero_length_spring_equals_a_short_span_of_reduced_ei() -> None:
    f0 = FiniteElementModel(WS, elements=40).natural_frequencies_hz[:2]
    worst = 0.0
    for x, d in ((0.42, 0.12), (0.61, 0.25), (1.3, 0.3), (1.72, 0.2)):
        hinge = CrackedFiniteElementModel(WS, elements=40, cracks=[(x, d)])
        delta = 1e-3  # the span's EI' gives the same added rotation: c = delta (1/EI' - 1/EI)
        factor = 1.0 / (1.0 + EI * comp(d) / delta)
        span = FiniteElementModel(
            WS, elements=40, stiffness_loss=[(x - delta / 2, x + delta / 2, factor)]
        )
        s_h = hinge.natural_frequencies_hz[:2] / f0 - 1
        s_s = span.natural_frequencies_hz[:2] / f0 - 1
        worst = max(worst, float(np.max(np.abs(s_h - s_s) / np.abs(s_h))))
    assert worst < 1e-4  # measured 1.7e-6: the span's own length, ~ (delta / wavelength)^2


def _uniform_cracked_beam_hz(xc: float, c: float, support: str, count: int) -> list[float]:
    """Roots of the cracked uniform beam's frequency equation (two segments, 8 x 8)."""
    ws = WS
    length, mbar = ws.axle_length, ws.mass_per_length

    def basis(b: float, x: float) -> NDArray[np.float64]:
        ch, sh, co, si = math.cosh(b * x), math.sinh(b * x), math.cos(b * x), math.sin(b * x)
        return np.array(
            [
                [ch, sh, co, si],
                [b * sh, b * ch, -b * si, b * co],
                [b * b * ch, b * b * sh, -b * b * co, -b * b * si],
                [b**3 * sh, b**3 * ch, b**3 * si, -(b**3) * co],
            ]
        )

    ends = (2, 3) if support == "free" else (0, 2)

    def det(bl: float) -> float:
        b = bl / length
        a = np.zeros((8, 8))
        p0, p1 = basis(b, 0.0), basis(b, xc)  # segment 1 at x = 0 and at the crack
        q0, q1 = basis(b, 0.0), basis(b, length - xc)  # segment 2 (local) at the crack, end
        a[0, :4], a[1, :4] = p0[ends[0]], p0[ends[1]]
        a[2, 4:], a[3, 4:] = q1[ends[0]], q1[ends[1]]
        for r, k in ((4, 0), (5, 2), (6, 3)):
            a[r, :4], a[r, 4:] = p1[k], -q0[k]
        a[7, :4] = -p1[1] - c * EI * p1[2]
        a[7, 4:] = q0[1]
        return float(np.linalg.det(a / np.max(np.abs(a), axis=1, keepdims=True)))

    grid = np.linspace(1.0, 12.0, 600)
    vals = [det(g) for g in grid]
    roots = [
        brentq(det, grid[i], grid[i + 1], xtol=1e-14)
        for i in range(grid.size - 1)
        if vals[i] * vals[i + 1] < 0
    ]
    lam = [(r / length) ** 4 * EI / mbar for r in roots[:count]]
    return [math.sqrt(v) / (2 * math.pi) for v in lam]


@pytest.mark.parametrize("support", ["free", "pinned"])
def test_cracked_uniform_beam_against_its_frequency_equation(support: str) -> None:
    bare = with_changes(WS, wheel_mass=1e-9, wheel_inertia=0.0, gear_mass=0.0, gear_inertia=0.0)
    for xc, d in ((0.8, 0.3), (1.3, 0.15)):
        exact = _uniform_cracked_beam_hz(xc, comp(d), support, 2)
        fe = CrackedFiniteElementModel(bare, elements=60, cracks=[(xc, d)])
        if support == "free":
            got = fe.natural_frequencies_hz[:2]
        else:
            from scipy.linalg import eigh

            keep = np.setdiff1d(
                np.arange(fe.n_dof), [fe.dof(0, "w"), fe.dof(fe.nodes.size - 1, "w")]
            )
            k = fe.stiffness_matrix[np.ix_(keep, keep)]
            m = fe.mass_matrix[np.ix_(keep, keep)]
            got = np.sqrt(eigh(k, m, eigvals_only=True)[:2]) / (2 * math.pi)
        assert np.allclose(got, exact, rtol=5e-7), (support, xc, d, got, exact)  # 2e-7 at 60
    if support == "free":  # and the intact limit: the bare beam's 205.907 Hz (physics.md)
        tiny = CrackedFiniteElementModel(bare, elements=60, cracks=[(0.8, 1e-4)])
        assert tiny.natural_frequencies_hz[0] == pytest.approx(205.907, abs=2e-3)


def test_kink_ritz_equals_the_hinged_fe() -> None:
    base = FiniteElementModel(WS, elements=40)
    ritz = KinkRitz(base, modes=16)
    f0 = base.natural_frequencies_hz[:2]
    worst = 0.0
    for x in (0.305, 0.52, 0.77, 1.5):  # at the bodies too
        fr = ritz.frequencies_hz(x, [comp(0.1), comp(0.3)])
        for j, d in enumerate((0.1, 0.3)):
            ref = CrackedFiniteElementModel(WS, elements=40, cracks=[(x, d)])
            s_ref = ref.natural_frequencies_hz[:2] / f0 - 1
            s_r = fr[j] / f0 - 1
            worst = max(worst, float(np.max(np.abs(s_r - s_ref)) / np.max(np.abs(s_ref))))
    assert worst < 1e-4


def test_assumed_modes_with_kinks_converge_to_the_fe_reference() -> None:
    fe0 = FiniteElementModel(WS, elements=60).natural_frequencies_hz[:2]
    fe = CrackedFiniteElementModel(WS, elements=60, cracks=[(1.7, 0.25)]).natural_frequencies_hz
    ref = fe[:2] / fe0 - 1
    errs = []
    for n in (2, 8, 32):
        mp = ModelParams(elastic_modes=n)
        a0 = AssumedModesModel(WS, mp).natural_frequencies_hz[:2]
        a = CrackedAssumedModesModel(WS, mp, cracks=[(1.7, 0.25)]).natural_frequencies_hz[:2]
        errs.append(float(np.max(np.abs((a / a0 - 1) - ref) / np.abs(ref))))
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 0.02  # the paper's 2 modes overstate the shift by ~15 %; 32 by < 2 %
    # no crack: the intact model exactly
    plain = CrackedAssumedModesModel(WS, ModelParams(), cracks=[])
    assert np.allclose(plain.natural_frequencies_hz, AssumedModesModel(WS).natural_frequencies_hz)


def test_two_cracks_and_bodies_at_a_crack() -> None:
    one = CrackedFiniteElementModel(WS, elements=40, cracks=[(0.6, 0.2)]).natural_frequencies_hz
    two = CrackedFiniteElementModel(WS, elements=40, cracks=[(0.6, 0.2), (1.5, 0.2)])
    assert np.all(two.natural_frequencies_hz[:2] < one[:2])
    at_gear = CrackedFiniteElementModel(WS, elements=40, cracks=[(WS.gear_position, 0.2)])
    rows = at_gear.output_rows([WS.gear_position - 1e-3, WS.gear_position, 0.53], 1)
    assert rows.shape == (3, at_gear.n_dof)
    assert np.all(np.isfinite(at_gear.natural_frequencies_hz[:2]))


@pytest.mark.parametrize(
    "text", ["0.4", "x:0.2", "0.4:0.5", "0.4:0", "0:0.2", "2.11:0.2", "nan:0.1", "0.4:-0.1"]
)
def test_bad_cracks_are_refused_naming_the_item(text: str) -> None:
    with pytest.raises(ParameterError, match="--crack"):
        parse_crack(text, WS.axle_length)
