"""simulate(..., speed_mps): the turning wheelset's vertical responses in the fixed frame."""

from __future__ import annotations

import numpy as np
import pytest

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.errors import ParameterError
from wheelset_monitor.model.modal import build_model
from wheelset_monitor.model.rotor import RotatingWheelset, kmh
from wheelset_monitor.model.simulate import SimulationSpec, simulate


@pytest.fixture(scope="module")
def model():
    return build_model(WheelsetParams())


def test_speed_zero_is_bit_for_bit_the_wheelset_at_rest(model) -> None:
    spec = SimulationSpec(duration_s=4.0, seed=3)
    a = simulate(model, spec)
    b = simulate(model, SimulationSpec(duration_s=4.0, seed=3, speed_mps=0.0))
    np.testing.assert_array_equal(a.accelerations, b.accelerations)
    np.testing.assert_array_equal(a.displacement, b.displacement)
    assert b.whirl_hz is None


def test_spectra_at_speed_are_the_rotor_frf_times_the_forces(model) -> None:
    """The run is exactly periodic: rfft(acceleration) = H_z(f) rfft(forces) line by line,
    with H_z the rotating model's vertical accelerance."""
    v = kmh(120)
    run = simulate(model, SimulationSpec(duration_s=4.0, seed=1, snr_db=None, speed_mps=v))
    fs = run.sample_rate_hz
    freqs = np.fft.rfftfreq(run.t.size, 1 / fs)
    fq = np.fft.rfft(run.forces - run.forces.mean(axis=0), axis=0)
    fa = np.fft.rfft(run.accelerations, axis=0)
    ws = model.wheelset
    h = RotatingWheelset(model).frf_matrix(
        freqs[1:], [ws.left_wheel_x, ws.right_wheel_x], v, "accelerance"
    )
    expect = np.einsum("fxj,fj->fx", h, fq[1:])
    np.testing.assert_allclose(fa[1:], expect, rtol=0, atol=1e-9 * np.max(np.abs(expect)))
    wf = RotatingWheelset(model).whirl_frequencies(v)
    np.testing.assert_allclose(run.whirl_hz[:, 0], wf.backward_hz)
    np.testing.assert_allclose(run.natural_frequencies_hz, model.natural_frequencies_hz)


def test_a_shift_at_speed_moves_the_pair(model) -> None:
    v = kmh(100)
    run = simulate(
        model, SimulationSpec(duration_s=1.0, speed_mps=v, mode_scale={1: 0.99}), kinematics=False
    )
    assert run.natural_frequencies_hz[0] == pytest.approx(0.99 * model.natural_frequencies_hz[0])
    b, f = run.whirl_hz[0]
    assert np.sqrt(b * f) == pytest.approx(run.natural_frequencies_hz[0], abs=0.01)


def test_negative_speed_is_named() -> None:
    with pytest.raises(ParameterError, match=r"simulation\.speed_mps.*-2"):
        SimulationSpec(speed_mps=-2.0)
