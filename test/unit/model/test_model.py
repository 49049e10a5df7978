"""The assumed-modes model against the paper's table and physics.md's 4-DOF column."""

from __future__ import annotations

import numpy as np
import pytest

from wheelset_monitor.config.params import ModelParams, WheelsetParams
from wheelset_monitor.model.modal import AssumedModesModel

PAPER = WheelsetParams()
NO_GEAR = WheelsetParams(gear_mass=0.0, gear_inertia=0.0)
CENTRED = WheelsetParams(gear_position=PAPER.axle_length / 2)

# (wheelset, load, quantity, paper, 4-DOF): physics.md's reference table, left wheel.
TABLE = [
    (NO_GEAR, "symmetric", "res", [95.5], [95.51]),
    (NO_GEAR, "symmetric", "anti", [94.0], [93.97]),
    (NO_GEAR, "antisymmetric", "anti", [192.5], [192.50]),
    (NO_GEAR, "antisymmetric", "res", [205.0], [204.67]),
    (PAPER, "symmetric", "res", [90.0, 191.0], [89.53, 191.33]),
    (PAPER, "symmetric", "anti", [85.3, 193.2], [85.46, 193.29]),
    (PAPER, "antisymmetric", "anti", [89.0, 187.0], [89.35, 186.93]),
    (CENTRED, "symmetric", "res", [83.0], [82.92]),
    (CENTRED, "symmetric", "anti", [76.6], [76.63]),
    # The paper gives no number here, only "the same as with the gear near the wheel" (~191):
    # checked against that within 1 Hz in test_centred_antisymmetric_same_as_gear_near_wheel.
    (CENTRED, "antisymmetric", "res", None, [192.07]),
]


@pytest.mark.parametrize(("ws", "load", "what", "paper", "four_dof"), TABLE)
def test_four_dof_reproduces_paper(ws, load, what, paper, four_dof):
    res = AssumedModesModel(ws).resonances(ws.left_wheel_x, load, 10.0, 300.0)
    got = res.resonances_hz if what == "res" else res.antiresonances_hz
    assert len(got) == len(four_dof)
    np.testing.assert_allclose(got, four_dof, atol=0.05)
    if paper is not None:
        np.testing.assert_allclose(got, paper, atol=0.5)


def test_centred_antisymmetric_same_as_gear_near_wheel():
    centred = AssumedModesModel(CENTRED).resonances(CENTRED.left_wheel_x, "antisymmetric")
    near = AssumedModesModel(PAPER).resonances(PAPER.left_wheel_x, "antisymmetric")
    assert abs(centred.resonances_hz[0] - near.resonances_hz[1]) < 1.0


def test_right_wheel_antiresonances():
    m = AssumedModesModel(PAPER)
    sym = m.resonances(PAPER.right_wheel_x, "symmetric").antiresonances_hz
    anti = m.resonances(PAPER.right_wheel_x, "antisymmetric").antiresonances_hz
    np.testing.assert_allclose(sym, [86.65, 187.67], atol=0.05)
    np.testing.assert_allclose(anti, [89.67, 183.04], atol=0.05)


@pytest.mark.parametrize(
    ("ws", "expected"),
    [
        (
            NO_GEAR,
            {
                2: (95.51, 204.67),
                4: (93.93, 199.95),
                8: (93.49, 194.53),
                16: (93.00, 191.22),
                32: (92.80, 189.64),
            },
        ),
        (
            PAPER,
            {
                2: (89.53, 191.33),
                4: (88.38, 188.15),
                8: (87.98, 183.34),
                16: (87.70, 180.84),
                32: (87.53, 179.52),
            },
        ),
    ],
)
def test_truncation_table(ws, expected):
    for n, (f1, f2) in expected.items():
        f = AssumedModesModel(ws, ModelParams(elastic_modes=n)).natural_frequencies_hz
        np.testing.assert_allclose(f[:2], [f1, f2], atol=0.006)


def test_bare_beam_closed_form():
    bare = WheelsetParams(wheel_mass=1e-12, wheel_inertia=0.0, gear_mass=0.0, gear_inertia=0.0)
    f = AssumedModesModel(bare, ModelParams(elastic_modes=4)).natural_frequencies_hz
    np.testing.assert_allclose(f[:2], [205.907, 567.591], rtol=1e-4)


def test_gear_centred_decouples():
    m = AssumedModesModel(CENTRED)
    sym = m.resonances(CENTRED.left_wheel_x, "symmetric", 10, 300).resonances_hz
    anti = m.resonances(CENTRED.left_wheel_x, "antisymmetric", 10, 300).resonances_hz
    assert len(sym) == 1
    assert len(anti) == 1
    assert sym[0] < 100 < anti[0]


def test_reciprocity():
    m = AssumedModesModel(PAPER, ModelParams(elastic_modes=8))
    f = np.linspace(10, 300, 200)
    h = m.frf_matrix(f, [PAPER.left_wheel_x, PAPER.right_wheel_x])
    np.testing.assert_allclose(h[:, 0, 1], h[:, 1, 0], rtol=1e-10)


def test_mass_line_at_low_frequency():
    # Far below the first elastic mode the wheelset moves as a rigid body: the receptance of
    # the symmetric load at the centre of mass tends to -2/(M_total w^2) (closed form).
    ws = NO_GEAR
    m = AssumedModesModel(ws)
    total = ws.mass_per_length * ws.axle_length + 2 * ws.wheel_mass
    f = 0.5
    h = m.frf([f], [ws.axle_length / 2], "symmetric", damped=False)[0, 0]
    w = 2 * np.pi * f
    np.testing.assert_allclose(h.real, -2.0 / (total * w**2), rtol=1e-4)


def test_high_mode_count_is_accurate():
    m = AssumedModesModel(PAPER, ModelParams(elastic_modes=64))
    assert np.all(np.isfinite(m.mass_matrix))
    f = m.natural_frequencies_hz
    assert 87.35 < f[0] < 87.53
    assert 177.82 < f[1] < 179.52


def _rigid_accelerance(ws: WheelsetParams, x: float, xload: float) -> float:
    """Rigid-body accelerance at x for a force at xload: 1/M + (x - xc)(xload - xc)/J_c."""
    beam = ws.mass_per_length * ws.axle_length
    bodies = ws.bodies()
    total = beam + sum(mk for _, mk, _ in bodies)
    xc = (beam * ws.axle_length / 2 + sum(xk * mk for xk, mk, _ in bodies)) / total
    j = beam * ws.axle_length**2 / 12 + beam * (ws.axle_length / 2 - xc) ** 2
    j += sum(mk * (xk - xc) ** 2 + jk for xk, mk, jk in bodies)
    return 1.0 / total + (x - xc) * (xload - xc) / j


@pytest.mark.parametrize("fe", [None, 40])
def test_frf_at_zero_frequency(fe):
    # At f = 0 the accelerance of a free-free body is its (finite) mass line, the receptance
    # and mobility are infinite: never NaN.
    from wheelset_monitor.model.modal import build_model

    m = build_model(PAPER, fe_elements=fe)
    x = [PAPER.left_wheel_x, PAPER.right_wheel_x]
    with np.errstate(all="raise"):
        acc = m.frf_matrix([0.0], x, "accelerance")[0]
        rec = m.frf([0.0], x, "left")[0]
        mob = m.frf([0.0], x, "left", kind="mobility")[0]
    for i, xi in enumerate(x):
        for j, xj in enumerate(x):
            assert acc[i, j] == pytest.approx(_rigid_accelerance(PAPER, xi, xj), rel=1e-9)
    assert np.all(np.isinf(rec.real))
    assert np.all(rec.imag == 0.0)
    assert np.all(np.isinf(mob.imag))
    assert np.all(mob.real == 0.0)
    # The signs are those of the mass line just above 0 Hz.
    near = m.frf([1e-3], x, "left")[0]
    assert np.all(np.sign(rec.real) == np.sign(near.real))


def test_undamped_frf_at_a_natural_frequency_is_infinite_not_nan():
    m = AssumedModesModel(PAPER, ModelParams(damping_ratio=0.0))
    fn = float(m.natural_frequencies_hz[0])
    x = [PAPER.left_wheel_x]
    with np.errstate(all="raise"):
        for kind in ("receptance", "mobility", "accelerance"):
            h = m.frf([fn], x, "left", kind=kind)[0, 0]
            below = m.frf([fn * (1 - 1e-9)], x, "left", kind=kind)[0, 0]
            part = (h.imag, below.imag) if kind == "mobility" else (h.real, below.real)
            assert np.isinf(part[0]), kind
            assert np.sign(part[0]) == np.sign(part[1]), kind
        hm = m.frf_matrix([fn], x)
    assert not np.any(np.isnan(hm))
    # The damped model at the same frequency stays finite.
    assert np.isfinite(AssumedModesModel(PAPER).frf([fn], x)[0, 0])


def test_bending_moment_frf_at_zero_frequency_is_the_static_inertia_relief_moment():
    # The rigid modes do not bend the axle: the moment FRF at f = 0 is finite (no NaN, no
    # warning) and equals the static inertia-relief moment computed from the elastic modes.
    m = AssumedModesModel(PAPER, ModelParams(elastic_modes=8))
    x = np.linspace(0.0, PAPER.axle_length, 9)
    with np.errstate(all="raise"):
        h = m.moment_frf([0.0], x, "symmetric")[0]
    np.testing.assert_allclose(h.real, m.bending_moment_profile(x, "symmetric").real, rtol=1e-12)
    np.testing.assert_array_equal(h.imag, 0.0)


def _module_imports(path):
    """Modules a source file imports at module level (relative ones resolved in its package)."""
    import ast

    out = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.ImportFrom):
            out.add(("." * node.level) + (node.module or ""))
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def test_fe_and_modal_do_not_import_each_other():
    """Both build on model.base; fe never imports modal (modal may use fe for build_model)."""
    import inspect
    from pathlib import Path

    import wheelset_monitor.model.fe as fe
    import wheelset_monitor.model.modal as modal

    fe_src = Path(inspect.getfile(fe)).read_text()
    assert "modal" not in {m.lstrip(".") for m in _module_imports(Path(inspect.getfile(fe)))}
    assert "from .modal" not in fe_src  # not even inside a function
    assert ".base" in _module_imports(Path(inspect.getfile(modal)))
    from wheelset_monitor.model import WheelsetModel, build_model

    assert isinstance(build_model(PAPER, fe_elements=20), WheelsetModel)
    assert isinstance(build_model(PAPER), AssumedModesModel)
