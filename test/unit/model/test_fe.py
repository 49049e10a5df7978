"""The finite-element reference against physics.md, closed forms and the assumed-modes model."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from scipy.linalg import eigh

from wheelset_monitor.config.params import ModelParams, WheelsetParams
from wheelset_monitor.errors import ParameterError
from wheelset_monitor.model.fe import (
    SHEAR_COEFFICIENT,
    SHEAR_MODULUS_RATIO,
    FiniteElementModel,
    StiffnessLoss,
)
from wheelset_monitor.model.modal import AssumedModesModel, build_model

PAPER = WheelsetParams()
NO_GEAR = WheelsetParams(gear_mass=0.0, gear_inertia=0.0)
CENTRED = WheelsetParams(gear_position=PAPER.axle_length / 2)
BARE = WheelsetParams(wheel_mass=1e-12, wheel_inertia=0.0, gear_mass=0.0, gear_inertia=0.0)
LAYOUTS = {"paper": PAPER, "no_gear": NO_GEAR, "centred": CENTRED, "bare": BARE}


@cache
def fe(layout: str, elements: int = 200, timoshenko: bool = False) -> FiniteElementModel:
    """Models are immutable: build each one once per test session."""
    return FiniteElementModel(LAYOUTS[layout], elements=elements, timoshenko=timoshenko)


# physics.md's reference table, FE (EB) column: left wheel, 10-300 Hz.
FE_TABLE = [
    ("no_gear", "symmetric", "res", [92.57]),
    ("no_gear", "symmetric", "anti", [91.33]),
    ("no_gear", "antisymmetric", "anti", [175.70]),
    ("no_gear", "antisymmetric", "res", [187.57]),
    ("paper", "symmetric", "res", [87.35, 177.82]),
    ("paper", "antisymmetric", "res", [87.35, 177.82]),
    ("paper", "symmetric", "anti", [83.68, 179.93]),
    ("paper", "antisymmetric", "anti", [87.12, 173.15]),
    ("centred", "symmetric", "res", [81.88]),
    ("centred", "symmetric", "anti", [76.03]),
    ("centred", "antisymmetric", "res", [180.02]),
]


@pytest.mark.parametrize(("layout", "load", "what", "expected"), FE_TABLE)
def test_fe_reproduces_physics_table(layout, load, what, expected):
    ws = LAYOUTS[layout]
    res = fe(layout).resonances(ws.left_wheel_x, load, 10.0, 300.0)
    got = res.resonances_hz if what == "res" else res.antiresonances_hz
    # The centred case has a spurious-looking but real symmetric antiresonance near 295 Hz
    # (above the table's scope): compare the table's entries, which are the lowest ones.
    assert len(got) >= len(expected)
    np.testing.assert_allclose(got[: len(expected)], expected, atol=0.05)


@pytest.mark.parametrize("layout", ["paper", "no_gear", "centred"])
def test_fe_converged(layout):
    coarse = fe(layout, 200).natural_frequencies_hz[:3]
    fine = fe(layout, 400).natural_frequencies_hz[:3]
    np.testing.assert_allclose(coarse, fine, atol=0.01)
    ws = LAYOUTS[layout]
    for load in ("symmetric", "antisymmetric"):
        a = fe(layout, 200).resonances(ws.left_wheel_x, load)
        b = fe(layout, 400).resonances(ws.left_wheel_x, load)
        np.testing.assert_allclose(a.resonances_hz, b.resonances_hz, atol=0.01)
        np.testing.assert_allclose(a.antiresonances_hz, b.antiresonances_hz, atol=0.01)


def test_bare_free_free_beam():
    # beta l = 4.73004, 7.85320: f = (beta l)^2 / (2 pi l^2) sqrt(EI / m).
    f = fe("bare").natural_frequencies_hz[:2]
    np.testing.assert_allclose(f, [205.907, 567.591], rtol=1e-4)
    ws = BARE
    closed = (
        np.array([4.730040745, 7.853204624]) ** 2
        / (2 * np.pi * ws.axle_length**2)
        * np.sqrt(ws.bending_stiffness / ws.mass_per_length)
    )
    np.testing.assert_allclose(f, closed, rtol=1e-6)


def test_exactly_two_rigid_modes():
    m = fe("paper")
    assert np.count_nonzero(m.omega == 0.0) == 2
    assert m.natural_frequencies_hz[0] > 50.0
    # The rigid modes really are rigid: no strain energy (round-off of a 1e14 N/m matrix aside,
    # a millionth of the first elastic mode's modal stiffness omega_1^2).
    rigid = m.mode_matrix[:, :2]
    assert np.max(np.abs(rigid.T @ m.stiffness_matrix @ rigid)) < 1e-6 * m.omega[2] ** 2
    # Mass-orthonormal modes.
    gram = m.mode_matrix.T @ m.mass_matrix @ m.mode_matrix
    np.testing.assert_allclose(gram, np.eye(m.n_dof), atol=1e-8)


@pytest.mark.parametrize("layout", ["paper", "no_gear"])
def test_assumed_modes_approach_fe(layout):
    ws = LAYOUTS[layout]
    ref = fe(layout).natural_frequencies_hz[:2]
    ns = [2, 4, 8, 16, 32, 64]
    freqs = np.array(
        [
            AssumedModesModel(ws, ModelParams(elastic_modes=n)).natural_frequencies_hz[:2]
            for n in ns
        ]
    )
    # Rayleigh-Ritz: every truncation lies above the converged value, decreasing with N.
    assert np.all(np.diff(freqs, axis=0) < 0.0)
    assert np.all(freqs > ref[None, :] - 0.005)
    err = freqs - ref[None, :]
    i32 = ns.index(32)
    # physics.md: N = 32 is 0.25 % (mode 1) and 1.0-1.1 % (mode 2) above the FE model.
    assert err[i32, 0] / ref[0] < 0.003
    assert err[i32, 1] / ref[1] < 0.012
    # About 1/N: doubling N from 16 to 32 and from 32 to 64 roughly halves the error.
    for i in (ns.index(16), i32):
        ratio = err[i] / err[i + 1]
        assert np.all((ratio > 1.5) & (ratio < 2.6)), ratio


@pytest.mark.parametrize("gear_mass", [350.0, 0.0])
def test_without_rotary_inertia_assumed_modes_converge_fast(gear_mass):
    # physics.md: with J = 0, N = 8 is already within 0.05 Hz of FE in the band (the slow
    # convergence is the wheels' point moments). With J = 0 only mode 1 is below 300 Hz.
    ws = WheelsetParams(wheel_inertia=0.0, gear_inertia=0.0, gear_mass=gear_mass)
    ref = FiniteElementModel(ws, elements=200).natural_frequencies_hz[:8]
    am = AssumedModesModel(ws, ModelParams(elastic_modes=8)).natural_frequencies_hz
    band = ref < 300.0
    assert np.count_nonzero(band) == 1
    np.testing.assert_allclose(am[band], ref[band], atol=0.05)
    # ... while the same N with the rotary inertias is 0.6 Hz (mode 1) off.
    with_j = AssumedModesModel(PAPER, ModelParams(elastic_modes=8)).natural_frequencies_hz[0]
    assert with_j - fe("paper").natural_frequencies_hz[0] > 0.5


@pytest.mark.parametrize("timoshenko", [False, True])
def test_centred_gear_decouples(timoshenko):
    m = fe("centred", 200, timoshenko)
    ws = CENTRED
    sym = m.resonances(ws.left_wheel_x, "symmetric").resonances_hz
    anti = m.resonances(ws.left_wheel_x, "antisymmetric").resonances_hz
    assert len(sym) == 1
    assert len(anti) == 1
    assert sym[0] < 100.0 < anti[0]
    # Mode shapes are symmetric or antisymmetric about the centre.
    x = np.linspace(0.0, ws.axle_length, 41)
    shapes = m.mode_shapes(x)[:, :4]
    mirrored = m.mode_shapes(x[::-1])[:, :4]
    for k, parity in enumerate([1, -1, 1, -1]):
        np.testing.assert_allclose(mirrored[:, k], parity * shapes[:, k], atol=1e-8)


def test_gear_off_centre_couples():
    m = fe("paper")
    ws = PAPER
    assert len(m.resonances(ws.left_wheel_x, "symmetric").resonances_hz) == 2
    assert len(m.resonances(ws.left_wheel_x, "antisymmetric").resonances_hz) == 2


def _pinned_frequencies_hz(m: FiniteElementModel, count: int) -> np.ndarray:
    """Natural frequencies with w = 0 at both ends (simply supported) [Hz]."""
    fixed = [m.dof(0, "w"), m.dof(m.nodes.size - 1, "w")]
    free = np.setdiff1d(np.arange(m.n_dof), fixed)
    kk = m.stiffness_matrix[np.ix_(free, free)]
    mm = m.mass_matrix[np.ix_(free, free)]
    lam = eigh(kk, mm, eigvals_only=True, subset_by_index=[0, count - 1])
    return np.sqrt(lam) / (2.0 * np.pi)


def test_simply_supported_euler_bernoulli_closed_form():
    ws = BARE
    n = np.arange(1, 5)
    closed = (
        (n * np.pi / ws.axle_length) ** 2
        * np.sqrt(ws.bending_stiffness / ws.mass_per_length)
        / (2 * np.pi)
    )
    np.testing.assert_allclose(_pinned_frequencies_hz(fe("bare"), 4), closed, rtol=1e-6)


def _timoshenko_simply_supported_hz(ws: WheelsetParams, n: int) -> float:
    """Lowest root of the simply supported Timoshenko beam's frequency equation, mode n [Hz].

    w = W sin(k x), psi = P cos(k x), k = n pi / l in rho A w_tt = kGA (w'' - psi') and
    rho I psi_tt = EI psi'' + kGA (w' - psi): a quadratic in omega^2.
    """
    k = n * np.pi / ws.axle_length
    rho, area, inertia, ei = ws.density, ws.area, ws.second_moment, ws.bending_stiffness
    kga = SHEAR_COEFFICIENT * ws.youngs_modulus / SHEAR_MODULUS_RATIO * area
    # (kGA k^2 - rho A w2)(EI k^2 + kGA - rho I w2) - (kGA k)^2 = 0
    a2 = rho * area * rho * inertia
    a1 = -(kga * k**2 * rho * inertia + rho * area * (ei * k**2 + kga))
    a0 = kga * k**2 * (ei * k**2 + kga) - (kga * k) ** 2
    w2 = np.min(np.roots([a2, a1, a0]).real)
    return float(np.sqrt(w2) / (2 * np.pi))


def test_simply_supported_timoshenko_closed_form():
    closed = np.array([_timoshenko_simply_supported_hz(BARE, n) for n in (1, 2, 3, 4)])
    err200 = _pinned_frequencies_hz(fe("bare", 200, True), 4) / closed - 1.0
    err400 = _pinned_frequencies_hz(fe("bare", 400, True), 4) / closed - 1.0
    assert np.all(np.abs(err200) < 5e-5), err200
    # The consistent mass of this element converges as h^2: twice the elements, 1/4 the error.
    np.testing.assert_allclose(err200 / err400, 4.0, rtol=0.05)
    # And the shear matters at this slenderness: the EB values are clearly higher.
    assert np.all(_pinned_frequencies_hz(fe("bare"), 4) > 1.01 * np.array(closed))


def test_timoshenko_element_stiffness_closed_form():
    # Friedman & Kosmatka (1993): K = EI / ((1 + phi) L^3) [[12, 6L, -12, 6L],
    # [6L, (4 + phi) L^2, -6L, (2 - phi) L^2], ...]; node 0 belongs to element 0 only.
    m = fe("paper", 200, True)
    ws = PAPER
    length = m.nodes[1] - m.nodes[0]
    kga = SHEAR_COEFFICIENT * ws.youngs_modulus / SHEAR_MODULUS_RATIO * ws.area
    phi = 12 * ws.bending_stiffness / (kga * length**2)
    c = ws.bending_stiffness / ((1 + phi) * length**3)
    top = c * np.array(
        [
            [12, 6 * length, -12, 6 * length],
            [6 * length, (4 + phi) * length**2, -6 * length, (2 - phi) * length**2],
        ]
    )
    np.testing.assert_allclose(m.stiffness_matrix[:2, :4], top, rtol=1e-10)


def test_timoshenko_lowers_frequencies_as_physics_md_says():
    eb = fe("paper").natural_frequencies_hz[:2]
    tim = fe("paper", 200, True).natural_frequencies_hz[:2]
    drop = eb - tim
    assert 0.25 < drop[0] < 0.35, drop  # "about 0.3 Hz"
    assert 3.2 < drop[1] < 3.6, drop  # "about 3.4 Hz"


def test_timoshenko_converged():
    a = fe("paper", 200, True).natural_frequencies_hz[:2]
    b = fe("paper", 400, True).natural_frequencies_hz[:2]
    np.testing.assert_allclose(a, b, atol=0.01)


def test_reciprocity():
    for m in (fe("paper"), fe("paper", 200, True)):
        ws = m.wheelset
        f = np.linspace(10, 300, 200)
        h = m.frf_matrix(f, [ws.left_wheel_x, ws.right_wheel_x])
        np.testing.assert_allclose(h[:, 0, 1], h[:, 1, 0], rtol=1e-9)


def _inertia_relief_moment(
    ws: WheelsetParams, q: tuple[float, float], x: np.ndarray, rotary: float = 0.0
):
    """Closed-form bending moment [N m] of the bare free beam under point loads at the wheels.

    The loads are balanced by the rigid-body inertia of the beam, translation a0 and rotation
    alpha (with the beam's rotary inertia ``rotary`` = rho I [kg m] per length if modelled):
    q(s) = -m (a0 + alpha (s - l/2)) and the distributed couple c = -rho I alpha. With
    M' = -V - c, V' = -q and free ends: M(x) = sum F_i (x - x_i)_+ + int_0^x q(s) (x - s) ds
    + rho I alpha x.
    """
    length, mbar = ws.axle_length, ws.mass_per_length
    xs = np.array([ws.left_wheel_x, ws.right_wheel_x])
    forces = np.asarray(q, dtype=float)
    a0 = forces.sum() / (mbar * length)
    alpha = np.sum(forces * (xs - length / 2)) / (mbar * length**3 / 12 + rotary * length)
    moment = np.sum(forces[None, :] * np.clip(x[:, None] - xs[None, :], 0.0, None), axis=1)
    moment -= mbar * a0 * x**2 / 2
    moment -= mbar * alpha * (x**3 / 6 - length * x**2 / 4)
    moment += rotary * alpha * x
    return moment


@pytest.mark.parametrize("timoshenko", [False, True])
@pytest.mark.parametrize("load", [(1.0, 1.0), (1.0, -1.0), (1.0, 0.0)])
def test_static_inertia_relief_moment_closed_form(load, timoshenko):
    m = fe("bare", 200, timoshenko)
    x = np.linspace(0.0, BARE.axle_length, 57)
    got = m.bending_moment_profile(x, load, 0.0)
    assert np.max(np.abs(got.imag)) == 0.0
    rotary = BARE.density * BARE.second_moment if timoshenko else 0.0
    expected = _inertia_relief_moment(BARE, load, x, rotary)
    np.testing.assert_allclose(got.real, expected, atol=2e-3 * np.max(np.abs(expected)))


def test_static_moment_does_not_depend_on_a_stiffness_loss():
    # Statics: the inertia-relief moment depends on the loads and the mass only, not on EI.
    m = FiniteElementModel(BARE, elements=200, stiffness_loss=[(0.8, 1.0, 0.5)])
    x = np.linspace(0.0, BARE.axle_length, 57)
    expected = _inertia_relief_moment(BARE, (1.0, 1.0), x)
    got = m.bending_moment_profile(x, "symmetric").real
    np.testing.assert_allclose(got, expected, atol=2e-3 * np.max(np.abs(expected)))
    # ... while the curvature does, by 1 / factor inside the span.
    inside = np.array([0.9])
    curv = m.static_elastic_profile(inside, "symmetric", derivative=2)
    intact = fe("bare").static_elastic_profile(inside, "symmetric", derivative=2)
    np.testing.assert_allclose(curv, 2.0 * intact, rtol=5e-3)


def test_harmonic_profile_matches_direct_solve():
    # Modal superposition against a dense solve of (K - w^2 M) q = B Q, undamped.
    ws = PAPER
    m = FiniteElementModel(ws, ModelParams(damping_ratio=0.0), elements=60)
    x = np.linspace(0.0, ws.axle_length, 23)
    for f in (30.0, 120.0, 250.0):
        w = 2 * np.pi * f
        qv = np.linalg.solve(
            m.stiffness_matrix - w**2 * m.mass_matrix, m.input_matrix @ np.array([1.0, -0.4])
        )
        for d in (0, 1, 2):
            direct = m.output_rows(x, d) @ qv
            modal = m.harmonic_profile(x, f, (1.0, -0.4), derivative=d)
            scale = np.max(np.abs(direct))
            np.testing.assert_allclose(modal.real, direct, atol=1e-7 * scale)
            assert np.max(np.abs(modal.imag)) < 1e-12 * scale


def test_static_profile_of_paper_wheelset_is_consistent_with_assumed_modes():
    # The two models agree on the static inertia-relief deflection at the wheels and the gear
    # to the assumed-modes truncation (a few per cent at N = 32).
    ws = PAPER
    x = [ws.left_wheel_x, ws.gear_position, ws.right_wheel_x, ws.axle_length / 2]
    ref = fe("paper").static_elastic_profile(x, "symmetric")
    am = AssumedModesModel(ws, ModelParams(elastic_modes=32)).static_elastic_profile(
        x, "symmetric"
    )
    np.testing.assert_allclose(am, ref, rtol=0.03, atol=0.03 * np.max(np.abs(ref)))


@pytest.mark.parametrize("timoshenko", [False, True])
def test_output_rows_derivatives_are_consistent(timoshenko):
    m = fe("paper", 50, timoshenko)
    x = np.linspace(0.013, 2.09, 37)
    h = 1e-6
    d_slope = (m.output_rows(x + h, 1) - m.output_rows(x - h, 1)) / (2 * h)
    np.testing.assert_allclose(d_slope, m.output_rows(x, 2), atol=1e-4 * np.max(d_slope))
    if not timoshenko:  # Euler-Bernoulli: the slope is w'
        d_w = (m.output_rows(x + h, 0) - m.output_rows(x - h, 0)) / (2 * h)
        np.testing.assert_allclose(d_w, m.output_rows(x, 1), atol=1e-6)
    # At the nodes the rows pick the nodal coordinates.
    rows = m.output_rows(m.nodes, 0)
    np.testing.assert_allclose(rows[:, 0::2], np.eye(m.nodes.size), atol=1e-12)
    np.testing.assert_allclose(rows[:, 1::2], 0.0, atol=1e-12)


def test_mesh_has_nodes_at_bodies_and_proportional_elements():
    loss = (1.2, 1.23, 0.9)
    m = FiniteElementModel(PAPER, elements=200, stiffness_loss=[loss])
    assert m.elements == 200
    for x in (0.0, PAPER.left_wheel_x, PAPER.gear_position, PAPER.right_wheel_x, 1.2, 1.23):
        assert np.min(np.abs(m.nodes - x)) < 1e-12
    assert m.nodes[-1] == PAPER.axle_length
    h = np.diff(m.nodes)
    # Segments of 0.305, 0.215, 0.68, 0.03, 0.575, 0.305 m share 200 elements by length.
    assert np.all(h > 0.5 * PAPER.axle_length / 200)
    assert np.all(h < 1.6 * PAPER.axle_length / 200)
    inside = (m.nodes[:-1] >= 1.2 - 1e-12) & (m.nodes[1:] <= 1.23 + 1e-12)
    np.testing.assert_array_equal(m.element_ei_factor[inside], 0.9)
    np.testing.assert_array_equal(m.element_ei_factor[~inside], 1.0)


def test_gear_at_a_wheel_merges_nodes():
    ws = WheelsetParams(gear_position=PAPER.wheel_position)
    m = FiniteElementModel(ws, elements=100)
    assert m.elements == 100
    assert np.all(np.diff(m.nodes) > 0)
    # Wheel and gear share one node: the same mesh as without gear, 350 kg and 17 kg m^2 more.
    base = FiniteElementModel(NO_GEAR, elements=100)
    np.testing.assert_array_equal(m.nodes, base.nodes)
    node = m.node_index(ws.left_wheel_x)
    dm = m.mass_matrix - base.mass_matrix
    assert dm[m.dof(node, "w"), m.dof(node, "w")] == pytest.approx(350.0)
    assert dm[m.dof(node, "psi"), m.dof(node, "psi")] == pytest.approx(17.0)


def test_uniform_stiffness_loss_scales_frequencies():
    # EI x 0.81 everywhere: every frequency x 0.9 exactly (closed form, any layout).
    m = FiniteElementModel(PAPER, elements=100, stiffness_loss=[(0.0, PAPER.axle_length, 0.81)])
    np.testing.assert_allclose(
        m.natural_frequencies_hz[:4], 0.9 * fe("paper", 100).natural_frequencies_hz[:4], rtol=1e-9
    )
    np.testing.assert_allclose(m.bending_stiffness_at([0.3, 1.5]), 0.81 * PAPER.bending_stiffness)


def test_local_stiffness_loss_shifts_resonances_down():
    intact = fe("paper").natural_frequencies_hz[:2]
    cracked = FiniteElementModel(
        PAPER, elements=200, stiffness_loss=[StiffnessLoss(1.0, 1.1, 0.7)]
    ).natural_frequencies_hz[:2]
    assert np.all(cracked < intact)
    assert np.all(intact - cracked < 0.1 * intact)
    same = FiniteElementModel(PAPER, elements=200, stiffness_loss=[(1.0, 1.1, 1.0)])
    np.testing.assert_allclose(same.natural_frequencies_hz[:2], intact, atol=0.01)


@pytest.mark.parametrize(
    ("loss", "match"),
    [
        ((1.0, 0.9, 0.5), "x_start < x_end"),
        ((-0.1, 0.5, 0.5), "x_start < x_end"),
        ((1.0, 2.2, 0.5), "x_start < x_end"),
        ((1.0, 1.1, 0.0), "factor must be > 0, got 0.0"),
        ((1.0, 1.1, float("nan")), "finite"),
        ((1.0, 1.1), "expected finite"),
        ("abc", "stiffness_loss\\[0\\]"),
    ],
)
def test_bad_stiffness_loss(loss, match):
    with pytest.raises(ParameterError, match=match):
        FiniteElementModel(PAPER, elements=20, stiffness_loss=[loss])


@pytest.mark.parametrize("elements", [0, -5, 2001, 1.5, True, "200"])
def test_bad_element_count(elements):
    with pytest.raises(ParameterError, match=r"fe elements: expected an integer in 1\.\.2000"):
        FiniteElementModel(PAPER, elements=elements)


def test_station_off_the_axle():
    with pytest.raises(ParameterError, match=r"station x: .* got 2\.5"):
        fe("paper").output_rows([1.0, 2.5])


def test_build_model_dispatch():
    m = build_model(PAPER, fe_elements=40, timoshenko=True)
    assert isinstance(m, FiniteElementModel)
    assert m.timoshenko
    assert m.elements == 40
    with pytest.raises(ParameterError, match="Timoshenko"):
        build_model(PAPER, timoshenko=True)


def test_fine_mesh_keeps_low_modes_and_high_modes_positive():
    # 600 Euler-Bernoulli elements span 1e15 in eigenvalue: the flexibility form keeps the low
    # modes and the symmetric/antisymmetric separation exact, the re-solved top stays positive.
    m = FiniteElementModel(NO_GEAR, elements=600)
    np.testing.assert_allclose(
        m.natural_frequencies_hz[:2], fe("no_gear").natural_frequencies_hz[:2], atol=0.01
    )
    assert np.all(np.diff(m.omega[2:]) >= 0.0)
    a = m.modal_residues([NO_GEAR.left_wheel_x], "symmetric")[0]
    assert abs(a[3]) < 1e-8 * np.max(np.abs(a))  # first antisymmetric mode, symmetric load
