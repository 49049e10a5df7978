"""The deflection pipeline: forces in, deflections out (the core of the deflection node and of
the offline replay; no rclpy, no rosbags, no clocks).

:class:`DeflectionPipeline` pairs per-sample forces (``SampleAligner``), integrates the modal
equations (``ModalIntegrator``) and maps the modal coordinates to the wheel outputs and the axle
profile.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config.params import ModelParams, WheelsetParams
from ..config.schema import number
from ..errors import ParameterError
from ..model.modal import WheelsetModel, build_model
from ..signals.timebase import InputHealth, SampleAligner
from .integrator import ModalIntegrator
from .options import IntegratorOptions
from .schema import HORIZON_ABOVE_TOLERANCE, PARAMETERS

__all__ = [
    "STATIONS",
    "WHEEL_FIELDS",
    "DeflectionBlock",
    "DeflectionOptions",
    "DeflectionPipeline",
    "DeflectionProfile",
    "batch_labels",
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
_FloatArray = NDArray[np.float64]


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

    integrator: IntegratorOptions = field(default_factory=IntegratorOptions)
    pair_tolerance_s: float = PARAMETERS["pair_tolerance_s"].default
    pair_horizon_s: float = PARAMETERS["pair_horizon_s"].default
    profile_stations: tuple[float, ...] = ()
    profile_points: int = 21
    profile_interval_s: float | None = 0.05

    def __post_init__(self) -> None:
        values = {k: getattr(self, k) for k in ("pair_tolerance_s", "pair_horizon_s")}
        for name, value in values.items():
            object.__setattr__(self, name, PARAMETERS[name].check(value))
        HORIZON_ABOVE_TOLERANCE.check(values, PARAMETERS)
        if self.profile_interval_s is not None and self.profile_interval_s != 0.0:
            number("profile_interval_s", self.profile_interval_s, 0.0, lo_open=True)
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
        lim = opts.integrator.limits
        self.aligner = SampleAligner(
            ["left", "right"],
            opts.pair_tolerance_s,
            opts.pair_horizon_s,
            health=self.health,
            value_limits=(lim.max_abs_force_n, lim.max_abs_force_n),
            limits=lim,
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
            self.health.accepted("left", tt, also=("right",))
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
        integ = sum(self.integrator.guard.counts.values())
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
        # Row by row (a matrix-vector product each): a product over several rows at once may
        # round differently, and the profile must not depend on how the samples were blocked.
        s = self.profile_x.size
        pos, vel_p, eff = (np.empty((idx.size, s)) for _ in range(3))
        for r, i in enumerate(idx.tolist()):
            pos[r] = self._p_w @ eta[:, i]
            vel_p[r] = self._p_w @ vel[:, i]
            eff[r] = self._p_m @ eta[:, i]
        return DeflectionProfile(t[idx], self.profile_x, pos, vel_p, eff)


_EMPTY_2D = np.zeros((0, 0))
