"""The exact transfer-matrix reference against closed forms; FE and assumed modes against it.

The exact model (``model/exact.py``) shares no code with the assumed-modes or finite-element
models: the beam between bodies is solved exactly (Krylov-Duncan functions) and the natural
frequencies are roots of a 2x2 determinant. Closed forms check it (bare beam, rotary inertia at a
slope node, the infinite-inertia limit, Rayleigh's quotient and first-order sensitivity); then the
FE and the assumed-modes numbers are tested against it.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from scipy.optimize import brentq

from wheelset_monitor.config.params import ModelParams, WheelsetParams
from wheelset_monitor.model import AssumedModesModel, FiniteElementModel
from wheelset_monitor.model.exact import ExactBeamModel

PAPER = WheelsetParams()
NO_GEAR = WheelsetParams(gear_mass=0.0, gear_inertia=0.0)
CENTRED = WheelsetParams(gear_position=PAPER.axle_length / 2)
LAYOUTS = {"paper": PAPER, "no_gear": NO_GEAR, "centred": CENTRED}
L = PAPER.axle_length
EI = PAPER.youngs_modulus * math.pi * PAPER.axle_diameter**4 / 64.0
M_PER_L = PAPER.density * math.pi * PAPER.axle_diameter**2 / 4.0


def beam_hz(beta_l: float, length: float = L) -> float:
    """f = (beta l)^2 / (2 pi l^2) sqrt(EI / m)."""
    return beta_l**2 / (2.0 * math.pi * length**2) * math.sqrt(EI / M_PER_L)


def free_free_roots(n: int) -> list[float]:
    """Roots of cos z cosh z = 1, written here (not the package's beam module)."""
    return [
        brentq(lambda z: math.cos(z) * math.cosh(z) - 1.0, (k + 1.5) * math.pi - 0.5,
               (k + 1.5) * math.pi + 0.5, xtol=1e-14)
        for k in range(n)
    ]  # fmt: skip


CANTILEVER_BETA_L = [
    brentq(lambda z: math.cos(z) * math.cosh(z) + 1.0, lo, lo + 1.0, xtol=1e-14)
    for lo in (1.5, 4.2)
]


@cache
def exact(layout: str) -> ExactBeamModel:
    return ExactBeamModel(LAYOUTS[layout])


@cache
def fe(layout: str, elements: int) -> FiniteElementModel:
    return FiniteElementModel(LAYOUTS[layout], elements=elements)


# --- closed forms -------------------------------------------------------------------------------
def test_bare_beam_closed_form():
    f = ExactBeamModel(PAPER, bodies=[]).natural_frequencies_hz(fmax=1200.0)
    expected = [beam_hz(z) for z in free_free_roots(3)]
    np.testing.assert_allclose(f, expected, rtol=1e-10)
    np.testing.assert_allclose(f[:2], [205.907, 567.591], atol=5e-4)


def test_rotary_inertia_at_the_centre_leaves_symmetric_modes_and_clamps_antisymmetric_ones():
    # A symmetric mode has zero slope at the centre: a rotary inertia there changes nothing.
    # An antisymmetric mode has zero displacement there: as J grows the centre becomes clamped
    # and each half a cantilever of length l/2 (cos z cosh z = -1).
    bare = [beam_hz(z) for z in free_free_roots(3)]  # sym, anti, sym
    cantilever = [beam_hz(z, L / 2) for z in CANTILEVER_BETA_L]

    def limit(mass: float, inertia: float) -> np.ndarray:
        # The error falls as 1/J (1/M): Richardson-extrapolate J = 1e5, 1e6 to infinity.
        f5, f6 = (
            ExactBeamModel(PAPER, bodies=[(L / 2, mass * k, inertia * k)]).natural_frequencies_hz(
                1200.0
            )
            for k in (1e5, 1e6)
        )
        assert len(f5) == len(f6)
        return (10.0 * f6 - f5) / 9.0

    f_j = ExactBeamModel(PAPER, bodies=[(L / 2, 0.0, 1e6)]).natural_frequencies_hz(1200.0)
    np.testing.assert_allclose(f_j[[1, 3]], [bare[0], bare[2]], rtol=1e-8)
    np.testing.assert_allclose(limit(0.0, 1.0), sorted([*cantilever, bare[0], bare[2]]), rtol=1e-6)
    # A point mass at the centre: antisymmetric modes (w = 0 there) unchanged, symmetric ones
    # clamped as the mass grows.
    f_m = ExactBeamModel(PAPER, bodies=[(L / 2, 1e6, 0.0)]).natural_frequencies_hz(1200.0)
    np.testing.assert_allclose(f_m[1], bare[1], rtol=1e-8)
    np.testing.assert_allclose(limit(1.0, 0.0), sorted([*cantilever, bare[1]]), rtol=1e-6)


def _free_free_slope(beta_l: float, x: float) -> float:
    """X'(x) of X = cosh bx + cos bx - s (sinh bx + sin bx), int_0^l X^2 dx = l."""
    b = beta_l / L
    s = (math.cosh(beta_l) - math.cos(beta_l)) / (math.sinh(beta_l) - math.sin(beta_l))
    z = b * x
    return b * (math.sinh(z) - math.sin(z) - s * (math.cosh(z) + math.cos(z)))


@pytest.mark.parametrize("mode", [0, 1])
def test_small_rotary_inertia_first_order_closed_form(mode):
    # Rayleigh: d(omega^2)/dJ = -omega^2 sum_k X'(x_k)^2 / (m l) for the bare beam's mode X.
    bl = free_free_roots(2)[mode]
    a = PAPER.wheel_position
    j = 1e-3
    slope2 = _free_free_slope(bl, a) ** 2 + _free_free_slope(bl, L - a) ** 2
    f0 = beam_hz(bl)
    fj = ExactBeamModel(PAPER, bodies=[(a, 0.0, j), (L - a, 0.0, j)]).natural_frequencies_hz(
        700.0
    )[mode]
    # f = f0 sqrt(1 - J slope2 / (m l)) to first order.
    predicted = f0 * (1.0 - 0.5 * j * slope2 / (M_PER_L * L))
    np.testing.assert_allclose(fj - f0, predicted - f0, rtol=1e-4)


@pytest.mark.parametrize("layout", ["paper", "no_gear", "centred"])
def test_exact_modes_satisfy_rayleigh_quotient(layout):
    # The jump conditions' signs: omega^2 = int EI w''^2 / (int m w^2 + sum M w^2 + J w'^2).
    for f in exact(layout).natural_frequencies_hz(fmax=400.0):
        mode = exact(layout).mode(f)
        omega2 = mode.strain_stiffness / mode.generalised_mass
        np.testing.assert_allclose(omega2, (2 * math.pi * f) ** 2, rtol=1e-9)


@pytest.mark.parametrize("what", ["wheel_inertia", "gear_inertia", "wheel_mass"])
def test_sensitivity_to_the_bodies_is_rayleighs(what):
    # d f / d p = -f / 2 * sum_k (w'_k^2 or w_k^2) / M_gen: the rotary inertias' effect on the
    # coupled modes (the cause of the paper's +2.5 % / +7.6 %) at the paper's parameters.
    base = exact("paper").natural_frequencies_hz(fmax=300.0)
    h = 1e-3 * getattr(PAPER, what)
    up = ExactBeamModel(WheelsetParams(**{what: getattr(PAPER, what) + h})).natural_frequencies_hz(
        300.0
    )
    down = ExactBeamModel(
        WheelsetParams(**{what: getattr(PAPER, what) - h})
    ).natural_frequencies_hz(300.0)
    numeric = (up - down) / (2 * h)
    wheels = (PAPER.left_wheel_x, PAPER.right_wheel_x)
    for i, f in enumerate(base):
        mode = exact("paper").mode(f)
        if what == "gear_inertia":
            terms = [th**2 for x, _, th in mode.at_bodies if x == PAPER.gear_position]
        elif what == "wheel_inertia":
            terms = [th**2 for x, _, th in mode.at_bodies if x in wheels]
        else:
            terms = [w**2 for x, w, _ in mode.at_bodies if x in wheels]
        closed = -0.5 * f * sum(terms) / mode.generalised_mass
        assert closed < 0.0
        np.testing.assert_allclose(numeric[i], closed, rtol=1e-4)


# --- FE and assumed modes against the exact reference ----------------------------------------
CASES = [
    (layout, load) for layout in ("paper", "no_gear", "centred")
    for load in ("symmetric", "antisymmetric")
]  # fmt: skip


@pytest.mark.parametrize(("layout", "load"), CASES)
def test_fe_receptance_roots_match_exact(layout, load):
    ws = LAYOUTS[layout]
    for x in (ws.left_wheel_x, ws.right_wheel_x, 0.0, 0.8):
        res, anti = exact(layout).resonances(x, load, 10.0, 300.0)
        got = fe(layout, 50).resonances(x, load, 10.0, 300.0)
        # 50 Hermite elements: measured within 2e-5 Hz of the exact roots (h^4 convergence).
        np.testing.assert_allclose(got.resonances_hz, res, atol=1e-4)
        np.testing.assert_allclose(got.antiresonances_hz, anti, atol=1e-4)
    # The receptance itself (off the roots), to the FE's accuracy.
    f = np.array([20.0, 60.0, 120.0, 250.0])
    np.testing.assert_allclose(
        exact(layout).receptance(f, ws.right_wheel_x, load),
        fe(layout, 50).frf(f, [ws.right_wheel_x], load, damped=False)[:, 0].real,
        rtol=1e-5,
    )


@pytest.mark.parametrize("layout", ["paper", "no_gear", "centred"])
def test_fe_converges_to_exact_at_fourth_order(layout):
    ex = exact(layout).natural_frequencies_hz(fmax=400.0)
    e50 = fe(layout, 50).natural_frequencies_hz[: len(ex)] - ex
    e100 = fe(layout, 100).natural_frequencies_hz[: len(ex)] - ex
    # Consistent-mass FE is a Rayleigh-Ritz bound (above, to root-finding precision).
    assert np.all(e50 > -1e-8), e50
    assert np.max(np.abs(e50)) < 1e-4
    # The largest error (the highest mode) drops by ~2^4 = 16 when h halves.
    k = int(np.argmax(e50))
    assert 10.0 < e50[k] / e100[k] < 22.0, (e50, e100)


@pytest.mark.parametrize("layout", ["paper", "no_gear", "centred"])
def test_assumed_modes_are_upper_bounds_converging_as_one_over_n(layout):
    ex = exact(layout).natural_frequencies_hz(fmax=300.0)[:2]
    ns = [2, 4, 8, 16, 32, 64]
    am = np.array(
        [
            AssumedModesModel(
                LAYOUTS[layout], ModelParams(elastic_modes=n)
            ).natural_frequencies_hz[:2]
            for n in ns
        ]
    )
    err = am - ex
    assert np.all(err > 0.0)
    assert np.all(np.diff(err, axis=0) < 0.0)
    ratio = err[-2] / err[-1]  # N = 32 -> 64
    assert np.all((ratio > 1.8) & (ratio < 2.3)), ratio


def test_paper_model_is_2_5_and_7_6_percent_high():
    # The README's headline, against the exact reference (not the FE).
    ex = exact("paper").natural_frequencies_hz(fmax=300.0)
    am = AssumedModesModel(PAPER).natural_frequencies_hz[:2]
    np.testing.assert_allclose(ex, [87.3462, 177.8243], atol=1e-4)
    pct = 100.0 * (am / ex - 1.0)
    np.testing.assert_allclose(pct, [2.50, 7.60], atol=0.01)


@pytest.mark.parametrize("gear_mass", [350.0, 0.0])
def test_without_rotary_inertia_assumed_modes_converge_fast(gear_mass):
    ws = WheelsetParams(wheel_inertia=0.0, gear_inertia=0.0, gear_mass=gear_mass)
    ex = ExactBeamModel(ws).natural_frequencies_hz(fmax=300.0)
    am = AssumedModesModel(ws, ModelParams(elastic_modes=8)).natural_frequencies_hz
    assert len(ex) == 1
    assert 0.0 < am[0] - ex[0] < 0.05


# --- the paper's table at its printed precision -----------------------------------------------
# (layout, load, kind, printed values, half a unit of the last printed digit).
# "approximately 205", "approx. 90 Hz and 191 Hz": integers, +-0.5.
PAPER_TABLE = [
    ("no_gear", "symmetric", "res", [95.5], 0.05),
    ("no_gear", "symmetric", "anti", [94.0], 0.5),
    ("no_gear", "antisymmetric", "anti", [192.5], 0.05),
    ("no_gear", "antisymmetric", "res", [205.0], 0.5),
    ("paper", "symmetric", "res", [90.0, 191.0], 0.5),
    ("paper", "antisymmetric", "anti", [89.0, 187.0], 0.5),
    ("centred", "symmetric", "res", [83.0], 0.5),
    ("centred", "symmetric", "anti", [76.6], 0.05),
]


@pytest.mark.parametrize(("layout", "load", "what", "printed", "tol"), PAPER_TABLE)
def test_four_dof_model_reproduces_paper_at_printed_precision(layout, load, what, printed, tol):
    ws = LAYOUTS[layout]
    r = AssumedModesModel(ws).resonances(ws.left_wheel_x, load, 10.0, 300.0)
    got = r.resonances_hz if what == "res" else r.antiresonances_hz
    assert len(got) == len(printed)
    np.testing.assert_allclose(got, printed, atol=tol)


def test_paper_symmetric_antiresonances_with_gear_are_off_by_more_than_their_precision():
    # The paper prints 85.3 and 193.2 Hz; its own model gives 85.46 and 193.29 (the only two
    # printed numbers not reproduced to their last digit; read off a plot, most likely).
    r = AssumedModesModel(PAPER).resonances(PAPER.left_wheel_x, "symmetric", 10.0, 300.0)
    dev = np.array(r.antiresonances_hz) - [85.3, 193.2]
    np.testing.assert_allclose(dev, [0.16, 0.09], atol=0.01)
