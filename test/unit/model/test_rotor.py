"""The rotating wheelset (model.rotor) against closed forms, the at-rest model and the FE model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import ArrayLike, NDArray

from wheelset_monitor.config.params import ModelParams, WheelsetParams
from wheelset_monitor.errors import ParameterError
from wheelset_monitor.model.modal import WheelsetModel, build_model
from wheelset_monitor.model.rotor import RotatingWheelset, kmh, spin_rad_s

# A disc at the tip of a massless cantilever shaft (steel, 0.6 m, 50 mm) in one plane:
# coordinates [w, theta] of the disc.
E, D, L = 2.1e11, 0.05, 0.6
EI = E * math.pi * D**4 / 64.0
M_DISC, ID, IP = 20.0, 0.3, 0.6


class DiscOnShaft(WheelsetModel):
    """One plane of the overhung disc: K from the cantilever's tip flexibility, no rigid modes."""

    N_RIGID = 0

    @property
    def mass_matrix(self) -> NDArray[np.float64]:
        return np.diag([M_DISC, ID])

    @property
    def stiffness_matrix(self) -> NDArray[np.float64]:
        flex = np.array([[L**3 / (3 * EI), L**2 / (2 * EI)], [L**2 / (2 * EI), L / EI]])
        return np.asarray(np.linalg.inv(flex))

    def output_rows(self, x: ArrayLike, derivative: int = 0) -> NDArray[np.float64]:
        n = np.atleast_1d(np.asarray(x, dtype=float)).size
        row = np.array([1.0, 0.0]) if derivative == 0 else np.array([0.0, 1.0])
        return np.tile(row, (n, 1))


@pytest.fixture(scope="module")
def disc() -> RotatingWheelset:
    base = DiscOnShaft(WheelsetParams(), ModelParams(damping_ratio=0.01))
    return RotatingWheelset(base, polar=[(0.0, IP)])


@pytest.fixture(scope="module")
def fe_rotor() -> RotatingWheelset:
    return RotatingWheelset(build_model(WheelsetParams(), fe_elements=200))


def exact_whirls(spin: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Roots of det(K - w^2 M +- w Omega G) = 0 for the overhung disc: the frequency equation
    (k11 - m w^2)(k22 - Id w^2 +- Ip Omega w) - k12^2 = 0 (a quartic in w)."""
    k = DiscOnShaft(WheelsetParams()).stiffness_matrix
    out = []
    for sign in (+1.0, -1.0):
        p1 = np.array([-M_DISC, 0.0, k[0, 0]])
        p2 = np.array([-ID, sign * IP * spin, k[1, 1]])
        poly = np.polysub(np.polymul(p1, p2), [k[0, 1] ** 2])
        r = np.roots(poly)
        out.append(np.sort(r[(np.abs(r.imag) < 1e-6 * np.abs(r)) & (r.real > 0)].real))
    fwd, bwd = out
    return bwd / (2 * math.pi), fwd / (2 * math.pi)


@pytest.mark.parametrize("spin", [0.0, 50.0, 300.0, 2000.0])
def test_disc_whirls_match_the_frequency_equation(disc: RotatingWheelset, spin: float) -> None:
    wf = disc.whirl_frequencies(spin * disc.wheelset_radius_m)
    bwd, fwd = exact_whirls(spin)
    np.testing.assert_allclose(wf.backward_hz, bwd, rtol=1e-10)
    np.testing.assert_allclose(wf.forward_hz, fwd, rtol=1e-10)
    if spin > 0:
        assert np.all(wf.forward_hz > wf.at_rest_hz)
        assert np.all(wf.backward_hz < wf.at_rest_hz)


def test_pure_tilt_closed_form_and_geometric_mean() -> None:
    """A disc that can only tilt: w = (+-Ip Omega + sqrt(Ip^2 Omega^2 + 4 Id k)) / (2 Id), so
    that backward x forward = k / Id exactly at any speed."""
    kt = 4.0e5

    class Tilt(DiscOnShaft):
        @property
        def mass_matrix(self) -> NDArray[np.float64]:
            return np.array([[ID]])

        @property
        def stiffness_matrix(self) -> NDArray[np.float64]:
            return np.array([[kt]])

        def output_rows(self, x: ArrayLike, derivative: int = 0) -> NDArray[np.float64]:
            n = np.atleast_1d(np.asarray(x, dtype=float)).size
            return np.full((n, 1), 0.0 if derivative == 0 else 1.0)

    rot = RotatingWheelset(Tilt(WheelsetParams()), polar=[(0.0, IP)])
    for spin in (10.0, 400.0, 3000.0):
        wf = rot.whirl_frequencies(spin * rot.wheelset_radius_m)
        root = math.sqrt((IP * spin) ** 2 + 4 * ID * kt)
        assert wf.forward_hz[0] == pytest.approx((IP * spin + root) / (2 * ID) / (2 * math.pi))
        assert wf.backward_hz[0] == pytest.approx((-IP * spin + root) / (2 * ID) / (2 * math.pi))
        assert wf.geometric_mean_hz[0] == pytest.approx(math.sqrt(kt / ID) / (2 * math.pi))


def test_disc_frf_equals_the_two_plane_real_system(disc: RotatingWheelset) -> None:
    """The complex-coordinate FRF against the full real system of both planes:
    [w_z, th_z, w_y, th_y] with M, K, C block-diagonal and the gyroscopic coupling of the tilts
    (the sign only chooses which whirl is called forward)."""
    base = disc.base
    m, k = base.mass_matrix, base.stiffness_matrix
    phi, om, zr = base.mode_matrix, base.omega, base.modal_damping
    c = m @ phi @ np.diag(2 * zr * om) @ phi.T @ m
    spin = 400.0
    z2 = np.zeros((2, 2))
    g = np.zeros((4, 4))
    g[1, 3], g[3, 1] = IP, -IP
    mm, kk, cc = (np.block([[a, z2], [z2, a]]) for a in (m, k, c))
    freqs = np.linspace(1.0, 400.0, 157)
    h = disc.frf_matrix(freqs, [0.0], spin * disc.wheelset_radius_m, "accelerance")
    f = np.array([1.0, 0.0, 0.0, 0.0])  # vertical force at the disc
    for i, fr in enumerate(freqs):
        w = 2 * math.pi * fr
        x = np.linalg.solve(kk - w**2 * mm + 1j * w * (cc + spin * g), f)
        assert h[i, 0, 0] == pytest.approx(-(w**2) * x[0], rel=1e-9)


def test_speed_zero_is_the_at_rest_model() -> None:
    model = build_model(WheelsetParams())
    rot = RotatingWheelset(model)
    wf = rot.whirl_frequencies(0.0)
    np.testing.assert_array_equal(wf.backward_hz, model.natural_frequencies_hz)
    np.testing.assert_array_equal(wf.all_hz(), model.natural_frequencies_hz)
    f = np.linspace(1.0, 300.0, 600)
    x = [model.wheelset.left_wheel_x, model.wheelset.right_wheel_x]
    for kind in ("receptance", "accelerance"):
        h0 = model.frf_matrix(f, x, kind)
        h1 = rot.frf_matrix(f, x, 0.0, kind)
        np.testing.assert_allclose(h1, h0, rtol=1e-9, atol=1e-12 * np.max(np.abs(h0)))


def test_fe_wheelset_reproduces_the_issue_table(fe_rotor: RotatingWheelset) -> None:
    """060EA, Euler-Bernoulli FE (200 elements), polar inertias 48.82 / 17 kg m^2: the table
    of the rotation issue (confirmed there with ROSS to 0.05-0.1 Hz), to 0.01 Hz."""
    table = {
        0: ((87.35, 87.35), (177.82, 177.82)),
        100: ((84.76, 90.01), (175.12, 180.60)),
        200: ((82.26, 92.74), (172.47, 183.44)),
        300: ((79.83, 95.56), (169.90, 186.34)),
    }
    for v, pairs in table.items():
        wf = fe_rotor.whirl_frequencies(kmh(v))
        for r, (b, f) in enumerate(pairs):
            assert wf.backward_hz[r] == pytest.approx(b, abs=0.01)
            assert wf.forward_hz[r] == pytest.approx(f, abs=0.01)


def test_fe_truncated_basis_converges() -> None:
    model = build_model(WheelsetParams(), fe_elements=40)
    full = RotatingWheelset(model, modes=model.n_dof).whirl_frequencies(kmh(300))
    cut = RotatingWheelset(model, modes=12).whirl_frequencies(kmh(300))
    np.testing.assert_allclose(cut.backward_hz[:2], full.backward_hz[:2], atol=1e-3)
    np.testing.assert_allclose(cut.forward_hz[:2], full.forward_hz[:2], atol=1e-3)


def test_geometric_mean_against_speed(fe_rotor: RotatingWheelset) -> None:
    """What holds of sqrt(backward forward) (docs/rotation.md): mode_1 within 0.01 Hz of its
    at-rest frequency up to 300 km/h; mode_2 drifts up, +0.11 Hz at 300 km/h."""
    drift = [
        fe_rotor.whirl_frequencies(kmh(v)).geometric_mean_hz[:2]
        - fe_rotor.base.natural_frequencies_hz[:2]
        for v in (50, 100, 200, 300)
    ]
    d = np.array(drift)
    assert np.all(np.abs(d[:, 0]) < 0.01)
    assert 0.09 < d[-1, 1] < 0.13
    assert np.all(np.diff(d[:, 1]) > 0)


def test_nutation_is_the_rigid_precession(fe_rotor: RotatingWheelset) -> None:
    """The rigid forward precession Ip_total Omega / Id_total [rad/s]."""
    ws = fe_rotor.base.wheelset
    bodies = ws.bodies()
    xc = (ws.mass_per_length * ws.axle_length**2 / 2 + sum(m * x for x, m, _ in bodies)) / (
        ws.mass_per_length * ws.axle_length + sum(m for _, m, _ in bodies)
    )
    idt = ws.mass_per_length * ((ws.axle_length - xc) ** 3 + xc**3) / 3.0 + sum(
        m * (x - xc) ** 2 + j for x, m, j in bodies
    )
    ipt = 2 * ws.wheel_polar_inertia + ws.gear_polar_inertia
    v = kmh(200)
    wf = fe_rotor.whirl_frequencies(v)
    expect = ipt * spin_rad_s(v, ws.wheel_radius) / idt / (2 * math.pi)
    assert wf.nutation_hz == pytest.approx(expect, rel=1e-6)


def test_bad_speed_is_named() -> None:
    rot = RotatingWheelset(build_model(WheelsetParams()))
    with pytest.raises(ParameterError, match=r"speed_mps.*-1"):
        rot.whirl_frequencies(-1.0)
    with pytest.raises(ParameterError, match="speed_mps"):
        rot.frf_matrix([10.0], [0.3], math.nan)
