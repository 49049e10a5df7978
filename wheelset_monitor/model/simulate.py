"""Synthetic forces and responses of a wheelset model, computed exactly in the frequency domain.

The dynamic contact forces are drawn as random spectra on the FFT grid of the run, so every
signal is exactly periodic over ``duration_s`` and the circular convolution done by multiplying
spectra is the exact steady-state response (no transient, no leakage in the simulation itself).
Responses come from modal superposition of the model's modes, with optional per-mode frequency
scale factors (a resonance shift that keeps the mode shapes) and damping overrides.

Conventions (docs/interface.md): Q1 loads the left wheel (x = a), Q2 the right (x = l - a),
forces and responses positive up, SI units, time in seconds.

The mean (static) force is taken as balanced by gravity: the rigid-body response to it is left
out, while the elastic deflection under it is the inertia-relief solution
(:meth:`WheelsetModel.static_elastic_profile`). Dynamic rigid-body motion is included.

No rclpy, no rosbags: this is core code, used by tests, by ``wheelset-monitor synth`` and as an
independent reference for the deflection node.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config.params import finite_number
from ..config.steel import youngs_modulus_at
from ..errors import InputError, ParameterError
from .modal import FrfKind, WheelsetModel, kind_factor

__all__ = [
    "STATIONS",
    "SimulatedRun",
    "SimulationSpec",
    "band_shape",
    "fft_response",
    "modal_frf_matrix",
    "simulate",
    "wheel_order_forces",
    "youngs_modulus_at",
]

#: Names of the stations of :attr:`SimulatedRun.displacement` and friends, in column order.
STATIONS: tuple[str, str, str] = ("left_wheel", "right_wheel", "gear")


def _finite(name: str, value: Any) -> float:
    return finite_number(f"simulation.{name}", value)


@dataclass(frozen=True)
class SimulationSpec:
    """What to simulate. All fields are validated; errors name ``simulation.<field>``.

    - ``duration_s`` [s], ``sample_rate_hz`` [Hz]: N = round(duration * rate) samples.
    - ``static_load_n`` [N]: static vertical load per wheel (added to both forces).
    - ``force_rms_n`` [N]: rms of the dynamic (broadband) force of each wheel.
    - ``force_band_hz`` (lo, hi) [Hz]: band of the dynamic force, smooth 4th-order (Butterworth
      magnitude) edges.
    - ``force_correlation`` (0..1): correlation coefficient rho of the two dynamic forces
      (Q_k = sqrt(rho) C + sqrt(1 - rho) I_k with a common part C, the same track, and
      independent parts I_k); the ordinary coherence between Q1 and Q2 is rho^2. 1 = identical
      forces (the 2 x 2 FRF is then not identifiable).
    - ``snr_db``: accelerometer noise, white, per channel, rms = rms(dynamic acceleration) /
      10^(snr/20); ``None`` = no noise.
    - ``seed``: seed of numpy's default generator (forces first, then noise).
    - ``mode_scale``: {elastic mode number (1-based): frequency factor}, e.g. {1: 0.995} lowers
      mode_1 by 0.5 % keeping its shape.
    - ``mode_damping``: {elastic mode number: damping ratio} overriding the model's.
    - ``start_time_s`` [s]: time of the first sample.
    - ``speed_mps`` [m/s]: vehicle speed; > 0 simulates the turning wheelset
      (:class:`model.rotor.RotatingWheelset`: gyroscopic whirl pairs, vertical forces and
      responses in the fixed frame); 0 is the wheelset at rest, exactly as without it.
    - ``force_colour`` (p_left, p_right): the dynamic force density of each wheel falls off as
      (f / 50 Hz)^-p inside the band (rail roughness; 0 = flat, as without it); the wheels'
      correlation stays ``force_correlation``.
    - ``wheel_orders``: {order k: amplitude [N]}: a sinusoidal force at k times the wheel's
      rotation frequency V / (2 pi wheel_radius_m) on each wheel (out-of-round wheels, gear
      mesh), independent phases per wheel and order (from their own generator: the random
      forces and the noise are those of the same seed without lines).
    - ``speed_profile`` ((t, V), ...): speed [m/s] at times [s] from the first sample, linear
      between, held outside; drives the wheel-order lines (default: ``speed_mps``). It does not
      change the structural model (the turning wheelset uses ``speed_mps``).
    - ``wheel_radius_m`` [m]: rolling radius for the wheel orders.
    """

    duration_s: float = 60.0
    sample_rate_hz: float = 2000.0
    static_load_n: float = 1e5
    force_rms_n: float = 5e3
    force_band_hz: tuple[float, float] = (5.0, 400.0)
    force_correlation: float = 0.5
    snr_db: float | None = 20.0
    seed: int = 0
    mode_scale: Mapping[int, float] = field(default_factory=dict)
    mode_damping: Mapping[int, float] = field(default_factory=dict)
    start_time_s: float = 0.0
    speed_mps: float = 0.0
    force_colour: tuple[float, float] = (0.0, 0.0)
    wheel_orders: Mapping[int, float] = field(default_factory=dict)
    speed_profile: tuple[tuple[float, float], ...] = ()
    wheel_radius_m: float = 0.625

    def __post_init__(self) -> None:
        self._check_lines()
        for name in (
            "duration_s",
            "sample_rate_hz",
            "static_load_n",
            "force_rms_n",
            "force_correlation",
            "start_time_s",
            "speed_mps",
        ):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
        if not self.speed_mps >= 0.0:
            raise ParameterError(
                f"parameter simulation.speed_mps: must be >= 0 (m/s), got {self.speed_mps!r}"
            )
        if not self.duration_s > 0.0:
            raise ParameterError(
                f"parameter simulation.duration_s: must be > 0, got {self.duration_s!r}"
            )
        if not self.sample_rate_hz > 0.0:
            raise ParameterError(
                f"parameter simulation.sample_rate_hz: must be > 0, got {self.sample_rate_hz!r}"
            )
        if round(self.duration_s * self.sample_rate_hz) < 16:
            raise ParameterError(
                "parameter simulation.duration_s: fewer than 16 samples at "
                f"{self.sample_rate_hz} Hz, got {self.duration_s!r}"
            )
        if not self.force_rms_n >= 0.0:
            raise ParameterError(
                f"parameter simulation.force_rms_n: must be >= 0, got {self.force_rms_n!r}"
            )
        if not 0.0 <= self.force_correlation <= 1.0:
            raise ParameterError(
                "parameter simulation.force_correlation: must be in [0, 1], got "
                f"{self.force_correlation!r}"
            )
        band = self.force_band_hz
        try:
            lo, hi = (float(b) for b in band)
        except (TypeError, ValueError):
            raise ParameterError(
                f"parameter simulation.force_band_hz: expected (lo, hi) in Hz, got {band!r}"
            ) from None
        if not (0.0 < lo < hi and math.isfinite(hi)) or hi >= self.sample_rate_hz / 2.0:
            raise ParameterError(
                "parameter simulation.force_band_hz: need 0 < lo < hi < sample_rate_hz / 2 = "
                f"{self.sample_rate_hz / 2.0}, got {band!r}"
            )
        object.__setattr__(self, "force_band_hz", (lo, hi))
        if self.snr_db is not None:
            object.__setattr__(self, "snr_db", _finite("snr_db", self.snr_db))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise ParameterError(
                f"parameter simulation.seed: expected an integer, got {self.seed!r}"
            )
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "mode_scale", self._modes("mode_scale", self.mode_scale))
        object.__setattr__(self, "mode_damping", self._modes("mode_damping", self.mode_damping))
        for mode, z in self.mode_damping.items():
            if not 0.0 <= z < 1.0:
                raise ParameterError(
                    f"parameter simulation.mode_damping[{mode}]: must be in [0, 1), got {z!r}"
                )
        for mode, s in self.mode_scale.items():
            if not s > 0.0:
                raise ParameterError(
                    f"parameter simulation.mode_scale[{mode}]: must be > 0, got {s!r}"
                )

    @staticmethod
    def _modes(name: str, value: Any) -> dict[int, float]:
        if not isinstance(value, Mapping):
            raise ParameterError(
                f"parameter simulation.{name}: expected {{mode number: value}}, got {value!r}"
            )
        out: dict[int, float] = {}
        for k, v in value.items():
            if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
                raise ParameterError(
                    f"parameter simulation.{name}: mode numbers are integers >= 1, got {k!r}"
                )
            out[int(k)] = _finite(f"{name}[{k}]", v)
        return out

    def _check_lines(self) -> None:
        try:
            colour = tuple(_finite("force_colour", float(c)) for c in self.force_colour)
        except (TypeError, ValueError):
            raise ParameterError(
                f"parameter simulation.force_colour: expected (p_left, p_right), got "
                f"{self.force_colour!r}"
            ) from None
        if len(colour) != 2 or not all(-6.0 <= c <= 6.0 for c in colour):
            raise ParameterError(
                "parameter simulation.force_colour: two slopes in [-6, 6], got "
                f"{self.force_colour!r}"
            )
        object.__setattr__(self, "force_colour", colour)
        orders = self._modes("wheel_orders", self.wheel_orders)
        for k, amp in orders.items():
            if not amp >= 0.0:
                raise ParameterError(
                    f"parameter simulation.wheel_orders[{k}]: amplitude must be >= 0 N, got "
                    f"{amp!r}"
                )
        object.__setattr__(self, "wheel_orders", orders)
        try:
            prof = tuple((float(t), float(v)) for t, v in self.speed_profile)
        except (TypeError, ValueError):
            raise ParameterError(
                f"parameter simulation.speed_profile: expected ((t, V), ...), got "
                f"{self.speed_profile!r}"
            ) from None
        for t, v in prof:
            if not (math.isfinite(t) and math.isfinite(v) and v >= 0.0):
                raise ParameterError(
                    f"parameter simulation.speed_profile: need finite t and V >= 0, got ({t}, {v})"
                )
        if any(b[0] <= a[0] for a, b in itertools.pairwise(prof)):
            raise ParameterError(
                f"parameter simulation.speed_profile: times must increase, got {prof!r}"
            )
        object.__setattr__(self, "speed_profile", prof)
        r = _finite("wheel_radius_m", self.wheel_radius_m)
        if not r > 0.0:
            raise ParameterError(f"parameter simulation.wheel_radius_m: must be > 0, got {r!r}")
        object.__setattr__(self, "wheel_radius_m", r)

    def speed_at(self, t_rel: ArrayLike) -> NDArray[np.float64]:
        """Vehicle speed [m/s] at times [s] from the first sample (profile, else speed_mps)."""
        tt = np.asarray(t_rel, dtype=float)
        if not self.speed_profile:
            return np.full(tt.shape, float(self.speed_mps))
        pt = np.array([p[0] for p in self.speed_profile])
        pv = np.array([p[1] for p in self.speed_profile])
        return np.asarray(np.interp(tt, pt, pv))

    @property
    def n_samples(self) -> int:
        return round(self.duration_s * self.sample_rate_hz)


@dataclass(frozen=True)
class SimulatedRun:
    """A simulated run. Arrays are (N,) or (N, k), float64, SI units.

    - ``t`` (N,) [s]; ``forces`` (N, 2) [N]: Q1 (left), Q2 (right), static load included.
    - ``accelerations`` (N, 2) [m/s^2] at the left and right wheels, with sensor noise;
      ``accelerations_clean`` the same without noise.
    - ``displacement``, ``velocity`` (N, 3) [m, m/s] of the axle at :data:`STATIONS`
      (left wheel, right wheel, gear): dynamic rigid + elastic motion plus the static elastic
      (inertia-relief) deflection.
    - ``elastic_displacement`` (N, 3) [m]: the elastic (bending) part only, static included.
    - ``bending_moment`` (N, 3) [N m]: EI w'' at the stations, static included.
    - ``natural_frequencies_hz``, ``damping_ratios``: of the simulated elastic modes (after
      ``mode_scale`` / ``mode_damping``): the truth an estimator should find.
    - ``stations_x`` (3,) [m].
    """

    spec: SimulationSpec
    t: NDArray[np.float64]
    forces: NDArray[np.float64]
    accelerations: NDArray[np.float64]
    accelerations_clean: NDArray[np.float64]
    displacement: NDArray[np.float64]
    velocity: NDArray[np.float64]
    elastic_displacement: NDArray[np.float64]
    bending_moment: NDArray[np.float64]
    natural_frequencies_hz: NDArray[np.float64]
    damping_ratios: NDArray[np.float64]
    stations_x: NDArray[np.float64]
    #: At speed: (n_elastic, 2) backward and forward whirl [Hz] of each simulated mode.
    whirl_hz: NDArray[np.float64] | None = None

    @property
    def sample_rate_hz(self) -> float:
        return self.spec.sample_rate_hz


def _modal_parameters(
    model: WheelsetModel,
    mode_scale: Mapping[int, float] | None,
    mode_damping: Mapping[int, float] | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """omega [rad/s] and zeta of every mode (rigid first), with elastic overrides applied."""
    wr = np.array(model.omega, dtype=float)
    zr = np.array(model.modal_damping, dtype=float)
    n_el = wr.size - model.N_RIGID
    for name, table in (("mode_scale", mode_scale), ("mode_damping", mode_damping)):
        for mode in table or {}:
            if not 1 <= mode <= n_el:
                raise ParameterError(
                    f"parameter simulation.{name}: mode {mode} out of range (the model has "
                    f"{n_el} elastic modes)"
                )
    for mode, s in (mode_scale or {}).items():
        wr[model.N_RIGID + mode - 1] *= s
    for mode, z in (mode_damping or {}).items():
        zr[model.N_RIGID + mode - 1] = z
    return wr, zr


def modal_frf_matrix(
    model: WheelsetModel,
    freqs_hz: ArrayLike,
    x: ArrayLike,
    kind: FrfKind = "receptance",
    derivative: int = 0,
    elastic_only: bool = False,
    mode_scale: Mapping[int, float] | None = None,
    mode_damping: Mapping[int, float] | None = None,
) -> NDArray[np.complex128]:
    """FRF matrix (n_freq, n_x, 2) from (Q1, Q2) to w^(derivative) at ``x`` [m].

    Modal superposition ``sum_r out_r gen_r^T / (w_r^2 - w^2 + 2 i z_r w_r w)`` of the model's
    mass-normalised modes, with elastic frequencies scaled by ``mode_scale`` and damping
    overridden by ``mode_damping`` (1-based elastic mode numbers). ``kind`` receptance,
    mobility or accelerance multiplies by 1, i w, -w^2. At f = 0 the rigid modes contribute
    nothing (their static response is undefined; see the module docstring).
    """
    f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    w = 2.0 * np.pi * f
    xs = np.atleast_1d(np.asarray(x, dtype=float))
    wr, zr = _modal_parameters(model, mode_scale, mode_damping)
    phi = model.mode_matrix
    out = model.output_rows(xs, derivative) @ phi  # (nx, n)
    gen = phi.T @ model.input_matrix  # (n, 2)
    den = wr[None, :] ** 2 - w[:, None] ** 2 + 2j * zr[None, :] * wr[None, :] * w[:, None]
    rigid = slice(0, model.N_RIGID)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / den
    inv[:, rigid][w == 0.0, :] = 0.0
    if elastic_only:
        inv[:, rigid] = 0.0
    res = (out[:, :, None] * gen[None, :, :]).transpose(1, 0, 2)  # (n, nx, 2)
    r2 = res.reshape(res.shape[0], -1)
    h = (inv.real @ r2 + 1j * (inv.imag @ r2)).reshape(f.size, xs.size, 2)
    factor = kind_factor(w, kind)  # also rejects an unknown kind
    if kind == "receptance":
        return np.asarray(h)
    # Real -w^2 for accelerance (as before): a complex factor with a 0 imaginary part would
    # turn an infinite part into NaN.
    return np.asarray(h * (factor if kind == "mobility" else factor.real)[:, None, None])


def fft_response(
    model: WheelsetModel,
    forces: ArrayLike,
    sample_rate_hz: float,
    x: ArrayLike,
    kind: FrfKind = "receptance",
    derivative: int = 0,
    elastic_only: bool = False,
    mode_scale: Mapping[int, float] | None = None,
    mode_damping: Mapping[int, float] | None = None,
) -> NDArray[np.float64]:
    """Exact steady-state response (N, n_x) of ``forces`` (N, 2) [N], taken as periodic.

    rfft of the forces, times :func:`modal_frf_matrix`, irfft. ``kind`` and ``derivative`` as
    there (``derivative`` 2 with ``elastic_only`` times EI is the bending moment). The mean
    force gives the inertia-relief elastic deflection and no rigid-body motion. Exact only for
    signals periodic over their length (as :func:`simulate` makes them); for other signals
    expect wrap-around at the ends.
    """
    q = np.asarray(forces, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2 or q.shape[0] < 2:
        raise InputError(f"forces: expected an (N, 2) array, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InputError("forces: contain NaN or inf")
    fs = float(sample_rate_hz)
    if not (math.isfinite(fs) and fs > 0.0):
        raise ParameterError(f"sample_rate_hz: must be > 0, got {sample_rate_hz!r}")
    n = q.shape[0]
    spec = np.fft.rfft(q, axis=0)
    h = modal_frf_matrix(
        model,
        np.fft.rfftfreq(n, 1.0 / fs),
        x,
        kind,
        derivative,
        elastic_only,
        mode_scale,
        mode_damping,
    )
    y = np.einsum("fxj,fj->fx", h, spec)
    return np.fft.irfft(y, n=n, axis=0)


def band_shape(freqs_hz: ArrayLike, band_hz: tuple[float, float]) -> NDArray[np.float64]:
    """Amplitude shape of the force spectrum: 4th-order Butterworth band-pass magnitude."""
    lo, hi = band_hz
    f = np.asarray(freqs_hz, dtype=float)
    with np.errstate(divide="ignore"):
        low = 1.0 / np.sqrt(1.0 + (lo / np.where(f > 0, f, np.inf)) ** 8)
    return np.asarray(low / np.sqrt(1.0 + (f / hi) ** 8))


def wheel_order_forces(spec: SimulationSpec) -> NDArray[np.float64]:
    """The wheel-order line forces (N, 2) [N] of ``spec`` (see :class:`SimulationSpec`): for
    each order k, A_k cos(k theta(t) + phi_kw), theta the wheel's rotation angle (the integral
    of V / r, trapezoidal at the sample rate), phases phi uniform from a generator of its own."""
    n, fs = spec.n_samples, spec.sample_rate_hz
    t_rel = np.arange(n) / fs
    omega = spec.speed_at(t_rel) / spec.wheel_radius_m
    theta = np.concatenate(([0.0], np.cumsum(0.5 * (omega[1:] + omega[:-1]) / fs)))
    rng = np.random.default_rng([spec.seed, 7])
    out = np.zeros((n, 2))
    for k in sorted(spec.wheel_orders):
        phases = rng.uniform(0.0, 2.0 * np.pi, 2)
        amp = spec.wheel_orders[k]
        if amp > 0.0:
            out += amp * np.cos(k * theta[:, None] + phases[None, :])
    return out


def simulate(
    model: WheelsetModel, spec: SimulationSpec | None = None, *, kinematics: bool = True
) -> SimulatedRun:
    """Simulate forces at both wheels and the responses of ``model`` (see :class:`SimulatedRun`).

    ``kinematics=False`` skips the displacement, velocity, elastic displacement and bending
    moment (left as empty (0, 3) arrays): about 3 times faster, for Monte Carlo runs that only
    need forces and accelerations. Cost: a few rfft/irfft of length N; 60 s at 2 kHz with
    everything takes about 50 ms, forces and accelerations about 15 ms.
    """
    spec = spec if spec is not None else SimulationSpec()
    n, fs = spec.n_samples, spec.sample_rate_hz
    rng = np.random.default_rng(spec.seed)
    freqs = np.fft.rfftfreq(n, 1.0 / fs)
    nf = freqs.size
    shape = band_shape(freqs, spec.force_band_hz)
    shape[0] = 0.0
    if n % 2 == 0:
        shape[-1] = 0.0  # a real Nyquist bin is not needed: keep spectra exactly Hermitian

    def white() -> NDArray[np.complex128]:
        return rng.standard_normal(nf) + 1j * rng.standard_normal(nf)

    rho = spec.force_correlation
    common = white()
    fspec = np.empty((nf, 2), dtype=complex)
    for k in range(2):
        fspec[:, k] = (math.sqrt(rho) * common + math.sqrt(1.0 - rho) * white()) * shape
        if spec.force_colour[k] != 0.0:  # roughness: density ~ (f / 50 Hz)^-p
            fb = np.maximum(freqs, spec.force_band_hz[0]) / 50.0
            fspec[:, k] *= fb ** (-0.5 * spec.force_colour[k])
    dyn = np.fft.irfft(fspec, n=n, axis=0)
    rms = np.sqrt(np.mean(dyn**2, axis=0))
    scale = np.where(rms > 0.0, spec.force_rms_n / np.where(rms > 0.0, rms, 1.0), 0.0)
    fspec *= scale[None, :]
    dyn = dyn * scale[None, :]
    if any(a > 0.0 for a in spec.wheel_orders.values()):
        lines = wheel_order_forces(spec)
        dyn = dyn + lines
        fspec = fspec + np.fft.rfft(lines, axis=0)
    forces = dyn + spec.static_load_n

    ws = model.wheelset
    stations = np.array([ws.left_wheel_x, ws.right_wheel_x, ws.gear_position])
    wheels = stations[:2]
    ms, md = spec.mode_scale, spec.mode_damping

    # Modal coordinates once (nf, n), then every output by a small real matmul.
    wr, zr = _modal_parameters(model, ms, md)
    w = 2.0 * np.pi * freqs
    den = wr[None, :] ** 2 - w[:, None] ** 2 + 2j * zr[None, :] * wr[None, :] * w[:, None]
    den[0, : model.N_RIGID] = np.inf  # f = 0: no rigid-body response (see the module doc)
    gen = model.mode_matrix.T @ model.input_matrix  # (n, 2)
    g_re, g_im = fspec.real @ gen.T, fspec.imag @ gen.T  # (nf, n)
    inv = 1.0 / den
    qm = (inv.real * g_re - inv.imag * g_im) + 1j * (inv.real * g_im + inv.imag * g_re)
    phi = model.mode_matrix
    whirl = None
    if spec.speed_mps > 0.0:  # the turning wheelset: its own modal coordinates
        from .rotor import RotatingWheelset

        rotor = RotatingWheelset(model)
        phi = rotor.mode_matrix
        gen_r = phi.T @ model.input_matrix
        qm = rotor.modal_response(freqs, (fspec @ gen_r.T)[:, :, None], spec.speed_mps, ms, md)
        qm = qm[:, :, 0]
        wf = rotor.whirl_frequencies(spec.speed_mps, ms)
        whirl = np.stack([wf.backward_hz, wf.forward_hz], axis=1)

    def response(
        x: NDArray[np.float64],
        factor: complex | NDArray[Any] = 1.0,
        derivative: int = 0,
        elastic: bool = False,
    ) -> NDArray[np.float64]:
        out = model.output_rows(x, derivative) @ phi  # (nx, n)
        if elastic:
            out[:, : model.N_RIGID] = 0.0
        y = qm.real @ out.T + 1j * (qm.imag @ out.T)
        if not np.isscalar(factor):
            y = y * np.asarray(factor)[:, None]
        return np.fft.irfft(y, n=n, axis=0)

    static = np.array([spec.static_load_n, spec.static_load_n])
    acc_clean = response(wheels, -(w**2) + 0j)
    static_w = model.static_elastic_profile(stations, static)
    static_m = ws.bending_stiffness * model.static_elastic_profile(stations, static, derivative=2)
    if kinematics:
        disp = response(stations) + static_w[None, :]
        vel = response(stations, 1j * w)
        el = response(stations, elastic=True) + static_w[None, :]
        moment = ws.bending_stiffness * response(stations, 1.0, 2, True) + static_m[None, :]
    else:
        disp = vel = el = moment = np.empty((0, stations.size))

    acc = acc_clean.copy()
    if spec.snr_db is not None:
        noise_rms = np.sqrt(np.mean(acc_clean**2, axis=0)) / 10.0 ** (spec.snr_db / 20.0)
        acc += rng.standard_normal(acc.shape) * noise_rms[None, :]

    t = spec.start_time_s + np.arange(n) / fs
    return SimulatedRun(
        spec=spec,
        t=t,
        forces=forces,
        accelerations=acc,
        accelerations_clean=acc_clean,
        displacement=disp,
        velocity=vel,
        elastic_displacement=el,
        bending_moment=moment,
        natural_frequencies_hz=wr[model.N_RIGID :] / (2.0 * np.pi),
        damping_ratios=zr[model.N_RIGID :],
        stations_x=stations,
        whirl_hz=whirl,
    )
