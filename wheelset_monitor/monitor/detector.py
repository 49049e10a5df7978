"""Detection of frequency shifts against a baseline (per-mode WARN/ERROR state machine).

Detection (:class:`ShiftDetector`): shift = f - f_baseline, combined uncertainty
sigma_c = sqrt(sigma^2 + sigma_baseline^2), z = |shift| / sigma_c. WARN when z >= warn_sigma
and |shift| >= min_shift_percent, ERROR with error_sigma and twice that floor; a level is left
only when z falls below its threshold minus ``hysteresis_sigma`` (or the shift below 80 % of
the floor). No verdict (the level is held) before ``min_averaging_s`` of data or when the mean
coherence in the fit band is below ``min_coherence`` or the fit failed.

Raising and latching (issue 23, item 5): a level is raised only when the state machine's own
("raw") level reached it in at least ``confirm_k`` of the last ``confirm_n`` verdicts (1 of 1:
at once); a level is left as the state machine leaves it. With ``latch_error`` an ERROR, once
raised, stays ERROR (the message says what the data says now) until :meth:`ShiftDetector.
acknowledge` (the node's ``~/reset`` service); the level then is the raw level again (still
ERROR while the shift persists). The latch survives a reset of the levels (a time jump).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Literal

from .. import status as _status
from ..errors import ParameterError
from .tables import DETECTOR_RELATIONS, FRF_PARAMETERS
from .welch import finite_param as _num

__all__ = [
    "ERROR",
    "LEVEL_NAMES",
    "OK",
    "WARN",
    "Baseline",
    "BaselineSource",
    "DetectorConfig",
    "ModeEstimate",
    "ModeVerdict",
    "ShiftDetector",
    "acknowledged",
    "confirmed_level",
]

BaselineSource = Literal["model", "parameters", "report", "compensated"]
# The levels are defined once, in wheelset_monitor.status (re-exported here as before).
OK, WARN, ERROR = _status.OK, _status.WARN, _status.ERROR
LEVEL_NAMES = _status.LEVEL_NAMES


@dataclass(frozen=True)
class ModeEstimate:
    """One fit: undamped natural ``frequency_hz`` [Hz] of the pole, ``sigma_hz`` [Hz] its
    standard uncertainty, ``damping_ratio`` [1] and ``sigma_damping``, ``coherence`` (mean
    multiple (or symmetric) coherence over the fit band), ``source`` ("mimo" | "symmetric"),
    ``band_hz`` of the fit, ``points`` lines used, ``chi2`` reduced chi-square of the fit,
    ``averaged_time_s`` [s] of the FRF, ``t`` [s] data time of the FRF, ``ok`` and ``message``
    (why not, when not ok), ``peak_coherence`` the largest coherence in the fit band."""

    name: str
    frequency_hz: float
    sigma_hz: float
    damping_ratio: float
    sigma_damping: float
    coherence: float
    source: str
    band_hz: tuple[float, float]
    points: int
    chi2: float
    averaged_time_s: float
    t: float
    ok: bool
    message: str = ""
    peak_coherence: float = math.nan


@dataclass(frozen=True)
class Baseline:
    """Baseline of one mode: ``frequency_hz`` [Hz], ``sigma_hz`` [Hz] (0 = exact) and where it
    came from (``source``: "model", "parameters", "report" or "compensated": the expected
    frequency at the run's conditions, :mod:`.baseline`)."""

    frequency_hz: float
    sigma_hz: float = 0.0
    source: BaselineSource = "model"

    def __post_init__(self) -> None:
        f = _num("monitor.baseline_hz", self.frequency_hz)
        s = _num("monitor.baseline_sigma_hz", self.sigma_hz)
        if not f > 0.0:
            raise ParameterError(f"parameter monitor.baseline_hz: must be > 0, got {f}")
        if not s >= 0.0:
            raise ParameterError(f"parameter monitor.baseline_sigma_hz: must be >= 0, got {s}")
        if self.source not in ("model", "parameters", "report", "compensated"):
            raise ParameterError(
                f"parameter monitor.baseline_source: expected model, parameters, report or "
                f"compensated, got "
                f"{self.source!r}"
            )
        object.__setattr__(self, "frequency_hz", f)
        object.__setattr__(self, "sigma_hz", s)


#: The fields of :class:`DetectorConfig` that are not thresholds (ints and a flag).
_NOT_FLOAT = ("confirm_k", "confirm_n", "latch_error")
#: The longest confirmation window (verdicts).
MAX_CONFIRM_N = 100


@dataclass(frozen=True)
class DetectorConfig:
    """Thresholds of :class:`ShiftDetector` (parameters ``monitor.*``).

    - ``warn_sigma`` (4.7), ``error_sigma`` (7.0): z = |shift| / sigma_c thresholds.
    - ``min_shift_percent`` (0.2) [%]: relative floor of a WARN (ERROR: twice it) against a
      measured baseline ("parameters" or "report").
    - ``model_min_shift_percent`` (10.0) [%]: the floor when the baseline is the model, which is
      only a prior (a real wheelset differs from its model by 3-9 %): only gross departures are
      flagged until a commissioning baseline is given.
    - ``hysteresis_sigma`` (1.0): a level is left when z drops this far below its threshold.
    - ``min_coherence`` (0.5): no verdict below this mean coherence in the fit band.
    - ``min_averaging_s`` (30.0) [s]: no verdict before this much averaged data.
    - ``confirm_k`` (1), ``confirm_n`` (1): a level is raised when the raw level reached it in
      ``confirm_k`` of the last ``confirm_n`` verdicts.
    - ``latch_error`` (False here; the parameter's default is true): an ERROR stays until
      acknowledged (:meth:`ShiftDetector.acknowledge`).
    """

    warn_sigma: float = 4.7
    error_sigma: float = 7.0
    min_shift_percent: float = 0.2
    model_min_shift_percent: float = 10.0
    hysteresis_sigma: float = 1.0
    min_coherence: float = 0.5
    min_averaging_s: float = 30.0
    confirm_k: int = 1
    confirm_n: int = 1
    latch_error: bool = False

    def __post_init__(self) -> None:
        # The rows monitor.<field> and their orders: built directly in Python, a value out of
        # range gets the same one error as from YAML, -p or set_parameters.
        values: dict[str, float] = {}
        for f in (fl.name for fl in fields(self)):
            name = "monitor." + f
            v = FRF_PARAMETERS[name].check(getattr(self, f))
            if f not in _NOT_FLOAT:
                v = float(v)
            object.__setattr__(self, f, v)
            if not isinstance(v, bool):
                values[name] = v  # integers stay integers in the messages
        for r in DETECTOR_RELATIONS:
            r.check(values, FRF_PARAMETERS)


@dataclass(frozen=True)
class ModeVerdict:
    """The detector's output for one mode: ``level`` (0 OK, 1 WARN, 2 ERROR), ``message``,
    ``shift_hz`` [Hz], ``shift_percent`` [%], ``z`` (shift in combined sigmas), ``verdict``
    (False: no new verdict, the level was held)."""

    name: str
    level: int
    message: str
    shift_hz: float
    shift_percent: float
    z: float
    verdict: bool


_WORDS = {OK: "within", WARN: "shift", ERROR: "large shift"}


@dataclass
class ShiftDetector:
    """Per-mode WARN/ERROR state machine (see the module docstring).

    ``levels``: the raised level of each mode that had a verdict (the reported one);
    ``raw_levels``: the state machine's own; ``history``: the last ``confirm_n`` raw levels;
    ``latched``: the modes whose ERROR is latched.
    """

    baselines: Mapping[str, Baseline]
    config: DetectorConfig = field(default_factory=DetectorConfig)
    levels: dict[str, int] = field(default_factory=dict)
    raw_levels: dict[str, int] = field(default_factory=dict)
    history: dict[str, deque[int]] = field(default_factory=dict)
    latched: set[str] = field(default_factory=set)

    def floor_percent(self, name: str) -> float:
        b = self.baselines[name]
        c = self.config
        return c.model_min_shift_percent if b.source == "model" else c.min_shift_percent

    def _note_latched(self) -> None:
        """An ERROR among ``levels`` is latched (e.g. restored from a state file)."""
        if self.config.latch_error:
            self.latched.update(n for n, lv in self.levels.items() if lv == ERROR)

    def update(self, est: ModeEstimate) -> ModeVerdict:
        """Judge one estimate and update the level of its mode."""
        c = self.config
        name = est.name
        base = self.baselines[name]
        self._note_latched()
        if name not in self.levels:  # the first verdict, or the levels were reset
            self.raw_levels.pop(name, None)
            self.history.pop(name, None)
        prev = ERROR if name in self.latched else self.levels.get(name, OK)
        prev_raw = self.raw_levels.get(name, prev)
        if not est.ok or not math.isfinite(est.frequency_hz):
            return ModeVerdict(
                name, prev, f"no verdict: {est.message}", math.nan, math.nan, math.nan, False
            )
        shift = est.frequency_hz - base.frequency_hz
        pct = 100.0 * shift / base.frequency_hz
        sig_c = math.hypot(est.sigma_hz, base.sigma_hz)
        z = abs(shift) / sig_c if sig_c > 0 else math.inf
        if est.averaged_time_s < c.min_averaging_s:
            msg = f"no verdict: averaging {est.averaged_time_s:.1f} of {c.min_averaging_s:.1f} s"
            return ModeVerdict(name, prev, msg, shift, pct, z, False)
        if not est.coherence >= c.min_coherence:
            msg = f"no verdict: coherence {est.coherence:.3f} < {c.min_coherence:.3f}"
            return ModeVerdict(name, prev, msg, shift, pct, z, False)
        floor = self.floor_percent(name)
        a = abs(pct)
        h = c.hysteresis_sigma
        raise_error = z >= c.error_sigma and a >= 2.0 * floor
        hold_error = prev_raw == ERROR and z >= c.error_sigma - h and a >= 0.8 * 2.0 * floor
        raise_warn = z >= c.warn_sigma and a >= floor
        hold_warn = prev_raw >= WARN and z >= c.warn_sigma - h and a >= 0.8 * floor
        if raise_error or hold_error:
            raw = ERROR
        elif raise_warn or hold_warn:
            raw = WARN
        else:
            raw = OK
        self.raw_levels[name] = raw
        hist = self.history.get(name)
        if hist is None or hist.maxlen != c.confirm_n:
            hist = self.history[name] = deque(hist or (), maxlen=c.confirm_n)
        hist.append(raw)
        confirmed = confirmed_level(hist, c.confirm_k)
        level = max(prev, confirmed) if raw > prev else raw  # raised k of n, left at once
        if c.latch_error and level == ERROR:
            self.latched.add(name)
        if name in self.latched:
            level = ERROR
        self.levels[name] = level
        data = (
            f"{shift:+.3f} Hz ({pct:+.3f} %, {z:.1f} sigma) vs {base.source} baseline "
            f"{base.frequency_hz:.3f} Hz"
        )
        if level > raw:  # latched
            msg = f"large shift latched until reset; now {_WORDS[raw]}: {data}"
        elif level < raw:  # not yet confirmed
            seen = sum(r >= raw for r in hist)
            msg = (
                f"{_WORDS[level]}: {data}; {LEVEL_NAMES[raw]} in {seen} of the last "
                f"{len(hist)} verdicts (raised at {c.confirm_k} of {c.confirm_n})"
            )
        else:
            msg = f"{_WORDS[level]}: {data}"
        return ModeVerdict(name, level, msg, shift, pct, z, True)

    def acknowledge(self) -> dict[str, int]:
        """Release the latched ERRORs: each latched mode's level becomes its raw level again
        (ERROR while the shift persists, latched again at the next verdict). Returns the
        released modes with their level now."""
        self._note_latched()
        out: dict[str, int] = {}
        for name in sorted(self.latched):
            if name in self.levels:
                self.levels[name] = self.raw_levels.get(name, self.levels[name])
                out[name] = self.levels[name]
            else:  # latched before a reset of the levels: no verdict since
                out[name] = OK
        self.latched.clear()
        return out


def confirmed_level(history: deque[int] | list[int], k: int) -> int:
    """The highest level that at least ``k`` of ``history`` reach (OK if none)."""
    for lv in (ERROR, WARN):
        if sum(r >= lv for r in history) >= k:
            return lv
    return OK


def acknowledged(verdicts: list[ModeVerdict], released: Mapping[str, int]) -> list[ModeVerdict]:
    """``verdicts`` with the released modes at their level now (after an acknowledgement)."""
    out = []
    for v in verdicts:
        if v.name in released and released[v.name] != v.level:
            lv = released[v.name]
            msg = f"acknowledged; {LEVEL_NAMES[lv]} now ({v.message})"
            v = replace(v, level=lv, message=msg)
        out.append(v)
    return out
