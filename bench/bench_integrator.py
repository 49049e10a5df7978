"""Speed and accuracy of the streaming integrator against scipy's lsim and solve_ivp.

The same system for all: the modal equations of the paper's 4-DOF wheelset model (2 rigid and
2 elastic modes, 2 % damping) driven by the two wheel forces (Q1, Q2) at 2 kHz. Throughput in
samples/s counts time steps (each step takes both forces); measured side by side in one run.
The integrator streams blocks of 65536 samples (state carried); the peers get the whole record
in one call. Accuracy: amplitude and phase error of the steady-state response to a sampled
250 Hz sinusoid against the continuous FRF, for each method.

Run: python bench/bench_integrator.py
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import interp1d
from scipy.signal import cont2discrete, dlsim, lsim

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.deflection.integrator import ModalIntegrator
from wheelset_monitor.model.modal import AssumedModesModel

FS = 2000.0
ROUNDS = 7


def modal_state_space(model):
    """Continuous modal state space: x = [eta_r, eta_r'] per mode; y = elastic eta (n_el)."""
    w, z = model.omega, model.modal_damping
    n = w.size
    a = np.zeros((2 * n, 2 * n))
    b = np.zeros((2 * n, 2))
    g = model.mode_matrix.T @ model.input_matrix
    for r in range(n):
        a[2 * r, 2 * r + 1] = 1.0
        a[2 * r + 1, 2 * r] = -(w[r] ** 2)
        a[2 * r + 1, 2 * r + 1] = -2.0 * z[r] * w[r]
        b[2 * r + 1] = g[r]
    c = np.zeros((n, 2 * n))
    for r in range(n):
        c[r, 2 * r] = 1.0
    return a, b, c, np.zeros((n, 2))


def best_time(fn, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def tone_error(response_fn, model, f=250.0):
    """(amplitude error, phase error [deg]) at the left wheel, elastic part, 250 Hz."""
    dur = 1.5
    t = np.arange(int(dur * FS)) / FS
    u = np.cos(2 * np.pi * f * t)
    eta = response_fn(t, u, u)  # (n_modes, N)
    ws = model.wheelset
    rows = model.output_rows([ws.left_wheel_x]) @ model.mode_matrix
    rows[:, : model.N_RIGID] = 0.0
    y = (rows @ eta)[0]
    sel = t >= 1.0
    basis = np.stack([np.cos(2 * np.pi * f * t[sel]), np.sin(2 * np.pi * f * t[sel])], axis=1)
    c = np.linalg.lstsq(basis, y[sel], rcond=None)[0]
    got = c[0] - 1j * c[1]
    want = model.harmonic_profile([ws.left_wheel_x], f, (1.0, 1.0), elastic_only=True)[0]
    ratio = got / want
    return abs(abs(ratio) - 1.0), abs(np.angle(ratio, deg=True))


def main() -> None:
    model = AssumedModesModel(WheelsetParams())
    a, b, _, _ = modal_state_space(model)
    c_full = np.eye(a.shape[0])[::2]  # all modal displacements
    rng = np.random.default_rng(0)

    n_big = 2_000_000
    t_big = np.arange(n_big) / FS
    q = 1e5 + 5000.0 * rng.standard_normal((2, n_big))

    def ours():
        # Streaming: a fresh integrator fed blocks of 65536 samples (the first one starts it).
        it = ModalIntegrator(model)
        for k in range(0, n_big, 65536):
            it.process(t_big[k : k + 65536], q[0, k : k + 65536], q[1, k : k + 65536])

    n_lsim = 40_000
    t_l = t_big[:n_lsim]
    u_l = q[:, :n_lsim].T
    sysd = cont2discrete((a, b, c_full, np.zeros((c_full.shape[0], 2))), 1.0 / FS, method="foh")

    # Interleaved rounds (this, lsim, dlsim, this, ...): the speed of a shared host drifts by
    # up to 1.5x within a minute here, so a ratio is only taken between neighbours in time.
    # Rates: the best of all rounds; ratios: the median (and range) of the rounds' ratios.
    rounds = []
    for _ in range(ROUNDS):
        t1 = best_time(ours, 2)
        t2 = best_time(lambda: lsim((a, b, c_full, np.zeros((c_full.shape[0], 2))), u_l, t_l), 1)
        t3 = best_time(lambda: dlsim(sysd, u_l, t=t_l), 1)
        rounds.append((t1, t2, t3))
    times = np.array(rounds)
    t_ours, t_lsim, t_dlsim = times.min(axis=0)
    per_round = {
        "scipy.signal.lsim": (times[:, 1] / n_lsim) / (times[:, 0] / n_big),
        "scipy.signal.dlsim (foh)": (times[:, 2] / n_lsim) / (times[:, 0] / n_big),
    }

    n_ivp = 2000
    t_i = t_big[:n_ivp]
    u_i = interp1d(t_i, q[:, :n_ivp], kind="linear", axis=1, fill_value="extrapolate")

    def ivp():
        solve_ivp(
            lambda tt, x: a @ x + b @ u_i(tt),
            (t_i[0], t_i[-1]),
            np.zeros(a.shape[0]),
            t_eval=t_i,
            max_step=0.5 / FS,
            rtol=1e-8,
            atol=1e-12,
        )

    t_ivp = best_time(ivp, 1)

    # Accuracy at 250 Hz, 2 kHz (elastic displacement at the left wheel, symmetric load).
    def r_ours(t, u1, u2):
        return ModalIntegrator(model).process(t, u1, u2)[1]

    def r_lsim(t, u1, u2):
        return lsim((a, b, c_full, np.zeros((c_full.shape[0], 2))), np.stack([u1, u2], 1), t)[1].T

    def r_disc(method):
        s = cont2discrete((a, b, c_full, np.zeros((c_full.shape[0], 2))), 1.0 / FS, method=method)
        return lambda t, u1, u2: dlsim(s, np.stack([u1, u2], 1), t=t)[1].T

    rows = [
        ("ModalIntegrator (this)", n_big / t_ours, tone_error(r_ours, model)),
        ("scipy.signal.lsim", n_lsim / t_lsim, tone_error(r_lsim, model)),
        ("scipy.signal.dlsim (foh)", n_lsim / t_dlsim, tone_error(r_disc("foh"), model)),
        ("scipy.signal.dlsim (zoh)", np.nan, tone_error(r_disc("zoh"), model)),
        ("scipy.integrate.solve_ivp", n_ivp / t_ivp, (np.nan, np.nan)),
    ]
    ref = rows[0][1]
    print(
        f"Modal integration, 4-DOF model, 2 forces, {FS:.0f} Hz "
        f"({ROUNDS} interleaved rounds; steps/s: the best; ratios: the median round)"
    )
    print(
        f"{'method':28s} {'steps/s':>12s} {'ours / it':>10s} {'|H| err 250Hz':>14s} "
        f"{'phase err':>10s}"
    )
    for name, rate, (amp, deg) in rows:
        ratio = ref / rate if np.isfinite(rate) else np.nan
        if name in per_round:
            ratio = float(np.median(per_round[name]))
        rate_s = f"{rate:12.3e}" if np.isfinite(rate) else f"{'-':>12s}"
        ratio_s = f"{ratio:10.1f}" if np.isfinite(ratio) else f"{'-':>10s}"
        amp_s = f"{100 * amp:13.3f}%" if np.isfinite(amp) else f"{'-':>14s}"
        deg_s = f"{deg:9.3f}d" if np.isfinite(deg) else f"{'-':>10s}"
        print(f"{name:28s} {rate_s} {ratio_s} {amp_s} {deg_s}")
    print(f"(input samples/s of the integrator: 2 x {ref:.3e} = {2 * ref:.3e})")
    for name, r in per_round.items():
        print(
            f"ours / {name}, per round: median {np.median(r):.1f}, {r.min():.1f} to {r.max():.1f}"
        )


if __name__ == "__main__":
    main()
