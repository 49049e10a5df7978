"""Benchmark: model assembly and FRF evaluation, modal superposition vs dense solves.

Run: ``python bench/bench_model.py`` (about 20-40 s on 2 cores). For each model (assumed modes
with N = 2, 16, 64 elastic modes; finite elements with 200 elements) it times

- assembly: construct the model and solve the eigenproblem (best of 3);
- the full FRF matrix (Q1, Q2) -> displacement at both wheels at 10,000 frequencies in
  10-300 Hz by modal superposition (``WheelsetModel.frf_matrix``) and of the left wheel under
  symmetric load (``WheelsetModel.frf``);
- the same FRF matrix by a plain dense solve of (K - w^2 M + i w C) X = B per frequency, in a
  Python loop and as one batched ``np.linalg.solve`` over a stack of matrices (C is the
  physical damping matrix of the model's modal damping, C = M Phi diag(2 zeta w) Phi^T M);

and checks that both give the same FRF (max relative difference over frequencies and entries).
For the finite-element model the dense solves run on every 50th frequency (200) and their time
is scaled by 50 (marked ``*``): 10,000 dense 402 x 402 solves would take minutes.
"""

from __future__ import annotations

import os

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# One BLAS thread for every peer: fair, and stable on a shared 2-core machine.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from functools import partial  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from wheelset_monitor.config.params import ModelParams, WheelsetParams  # noqa: E402
from wheelset_monitor.model.fe import FiniteElementModel  # noqa: E402
from wheelset_monitor.model.modal import AssumedModesModel, WheelsetModel  # noqa: E402

N_FREQ = 10_000
#: The FE model's dense solves run on every STRIDE_FE-th frequency only.
STRIDE_FE = 50
WS = WheelsetParams()


def best_of(fn: Callable[[], Any], repeat: int = 3) -> tuple[float, Any]:
    """Smallest wall time [s] of ``repeat`` calls, and the last result."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def damping_matrix(model: WheelsetModel) -> np.ndarray:
    """Physical C with the model's modal damping: Phi^T C Phi = diag(2 zeta_r w_r)."""
    phi, m = model.mode_matrix, model.mass_matrix
    c_modal = 2.0 * model.modal_damping * model.omega
    mp = m @ phi
    return (mp * c_modal[None, :]) @ mp.T


def dense_loop(model: WheelsetModel, freqs: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(nf, 2, 2) by one np.linalg.solve per frequency."""
    k, m, b = model.stiffness_matrix, model.mass_matrix, model.input_matrix
    rows = model.output_rows([WS.left_wheel_x, WS.right_wheel_x])
    out = np.empty((freqs.size, 2, 2), dtype=complex)
    for i, f in enumerate(freqs):
        w = 2.0 * np.pi * f
        out[i] = rows @ np.linalg.solve(k - w * w * m + 1j * w * c, b)
    return out


def dense_batched(model: WheelsetModel, freqs: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(nf, 2, 2) by one batched np.linalg.solve over a (nf, n, n) stack (chunked)."""
    k, m, b = model.stiffness_matrix, model.mass_matrix, model.input_matrix
    rows = model.output_rows([WS.left_wheel_x, WS.right_wheel_x])
    n = k.shape[0]
    chunk = max(1, int(2e7 // (n * n)))  # keep the stack below ~300 MB
    out = np.empty((freqs.size, 2, 2), dtype=complex)
    for s in range(0, freqs.size, chunk):
        w = 2.0 * np.pi * freqs[s : s + chunk, None, None]
        a = k[None] - w * w * m[None] + 1j * w * c[None]
        x = np.linalg.solve(a, np.broadcast_to(b, (a.shape[0], n, 2)))
        out[s : s + chunk] = rows[None] @ x
    return out


def main() -> None:
    freqs = np.linspace(10.0, 300.0, N_FREQ)
    builders: list[tuple[str, Callable[[], WheelsetModel]]] = [
        (f"assumed modes N={n}", lambda n=n: AssumedModesModel(WS, ModelParams(elastic_modes=n)))
        for n in (2, 16, 64)
    ]
    builders.append(("FE 200 elements", lambda: FiniteElementModel(WS, elements=200)))
    rows = []
    for name, build in builders:

        def assemble(build: Callable[[], WheelsetModel] = build) -> WheelsetModel:
            model = build()
            _ = model.omega  # eigen-solution (cached on the object)
            return model

        t_asm, model = best_of(assemble)
        left, both = [WS.left_wheel_x], [WS.left_wheel_x, WS.right_wheel_x]
        t_frf, _ = best_of(partial(model.frf, freqs, left, "symmetric"))
        t_mat, h_modal = best_of(partial(model.frf_matrix, freqs, both))
        c = damping_matrix(model)
        stride = STRIDE_FE if model.n_dof > 100 else 1
        sub = freqs[::stride]
        t_loop, h_loop = best_of(partial(dense_loop, model, sub, c), 1 if stride > 1 else 3)
        t_batch, h_batch = best_of(partial(dense_batched, model, sub, c), 1)
        t_loop, t_batch = t_loop * stride, t_batch * stride
        ref = h_modal[::stride]
        scale = np.max(np.abs(h_loop), axis=(1, 2), keepdims=True)
        diff = max(
            float(np.max(np.abs(ref - h_loop) / scale)),
            float(np.max(np.abs(ref - h_batch) / scale)),
        )
        rows.append((name, model.n_dof, t_asm, t_frf, t_mat, t_loop, t_batch, stride, diff))

    threads = os.environ["OPENBLAS_NUM_THREADS"]
    print(
        f"FRF at {N_FREQ} frequencies (10-300 Hz), paper's wheelset, damping ratio 0.02,"
        f" {threads} BLAS thread(s), best of 3"
    )
    head = (
        f"{'model':<22}{'n_dof':>6}{'assembly':>11}{'frf':>10}{'frf_matrix':>12}"
        f"{'dense loop':>13}{'dense batch':>13}{'loop/modal':>12}{'batch/modal':>13}"
        f"{'max rel diff':>14}"
    )
    print(head)
    print("-" * len(head))
    for name, n, t_asm, t_frf, t_mat, t_loop, t_batch, stride, diff in rows:
        mark = "*" if stride > 1 else " "
        print(
            f"{name:<22}{n:>6}{t_asm * 1e3:>9.2f}ms{t_frf * 1e3:>8.2f}ms{t_mat * 1e3:>10.2f}ms"
            f"{t_loop * 1e3:>10.0f}ms{mark}{t_batch * 1e3:>11.0f}ms{mark}"
            f"{t_loop / t_mat:>11.0f}x{t_batch / t_mat:>12.0f}x{diff:>14.1e}"
        )
    print(
        "assembly = construct + eigen-solution; frf = left wheel, symmetric load; frf_matrix ="
        " (Q1, Q2) -> both wheels;\nratios = dense time / frf_matrix time; * = timed on every"
        f" {STRIDE_FE}th frequency and scaled by {STRIDE_FE}"
    )


if __name__ == "__main__":
    main()
