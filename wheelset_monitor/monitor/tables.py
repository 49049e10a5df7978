"""The monitor's parameter tables: names, defaults, units, ranges and help of the FRF pipeline's
parameters (:data:`FRF_PARAMETERS`, ``monitor.pipeline.PARAMETERS``) and of the output-only
method's (:data:`OUTPUT_ONLY_PARAMETERS`, ``monitor.oma.PARAMETERS``); the FRF monitor node's
own are in :mod:`monitor.params`. ROS parameter names and YAML keys are the same.
"""

from __future__ import annotations

from typing import Any

from ..config.schema import Param, Relation, Schema

__all__ = ["DETECTOR_RELATIONS", "FRF_PARAMETERS", "OUTPUT_ONLY_PARAMETERS"]

_N = "numbers"


def _p(name: str, default: Any, unit: str, text: str, **rng: Any) -> Param:
    return Param(name, default, unit, text, **rng)


#: The orders between the detector's thresholds (``DetectorConfig`` checks them too).
DETECTOR_RELATIONS = (
    Relation("monitor.hysteresis_sigma", "monitor.warn_sigma"),
    Relation("monitor.warn_sigma", "monitor.error_sigma", strict=False),
    Relation("monitor.confirm_k", "monitor.confirm_n", strict=False),
)

#: The pipeline's parameters (ROS parameter names and YAML keys are the same; the FRF monitor
#: node declares these and its own, :mod:`wheelset_monitor.monitor.params`).
FRF_PARAMETERS = Schema(
    (
        _p(
            "sample_rate_hz",
            2000.0,
            "Hz",
            "nominal sample rate of the aligned inputs",
            lo=0.0,
            lo_open=True,
            hi=1e5,
            why_hi="faster than any accelerometer stream here",
        ),
        _p(
            "frf.segment_s",
            4.0,
            "s",
            "Welch segment length (line spacing 1/segment_s)",
            lo=0.0,
            lo_open=True,
            hi=600.0,
            why_hi="memory: the Welch buffers",
        ),
        _p("frf.overlap", 0.5, "1", "segment overlap fraction", lo=0.0, hi=0.95),
        _p("frf.window", "hann", "", "window name (scipy.signal.get_window)", kind="text", lo=1),
        _p(
            "frf.averaging",
            "exponential",
            "",
            "live: exponential; all data equally: linear",
            kind="text",
            choices=("exponential", "linear"),
        ),
        _p(
            "frf.memory_s",
            60.0,
            "s",
            "exponential averaging memory: variance of a linear average over this long",
            lo=0.0,
            lo_open=True,
            hi=86400.0,
            why_hi="longer than a day: the average would never follow a change",
        ),
        _p(
            "frf.detrend",
            "linear",
            "",
            "per-segment static-load removal",
            kind="text",
            choices=("linear", "constant"),
        ),
        _p("frf.fmin_hz", 1.0, "Hz", "lowest FRF line kept", lo=0.0, hi=1e5),
        _p(
            "frf.fmax_hz",
            500.0,
            "Hz",
            "highest FRF line kept (clipped to Nyquist)",
            lo=0.0,
            lo_open=True,
            hi=1e5,
        ),
        _p(
            "frf.max_condition",
            100.0,
            "1",
            "cond(Gxx) above which the 2x2 FRF is not identifiable",
            lo=1.0,
            lo_open=True,
        ),
        _p(
            "tracker.prior_hz",
            (0.0, 0.0),
            "Hz",
            "priors of mode_1, mode_2; 0 = the model's",
            kind=_N,
            count=2,
            lo=0.0,
        ),
        _p(
            "tracker.damping_prior",
            0.0,
            "1",
            "prior damping ratio; 0 = model.damping_ratio",
            lo=0.0,
            hi=0.5,
            hi_open=True,
        ),
        _p(
            "tracker.search_fraction",
            0.15,
            "1",
            "coarse search band: prior (1 -/+ this)",
            lo=0.0,
            lo_open=True,
            hi=0.5,
            hi_open=True,
        ),
        _p(
            "tracker.fit_halfwidth",
            3.0,
            "1",
            "fit band half-width in units of zeta f",
            lo=0.5,
            hi=20.0,
        ),
        _p(
            "tracker.min_averages",
            6.0,
            "1",
            "no fit below this many independent averages n_d",
            lo=1.0,
        ),
        _p(
            "tracker.max_chi2",
            10.0,
            "1",
            "a fit with a larger reduced chi-square is rejected",
            lo=0.0,
            lo_open=True,
        ),
        _p(
            "tracker.sigma_floor_factor",
            0.1,
            "1",
            "a fit with sigma below this x sqrt(B / (3 T SNR_pk)) is rejected",
            lo=0.0,
            hi=1.0,
        ),
        _p(
            "monitor.update_period_s",
            1.0,
            "s",
            "refit period (data time)",
            lo=1e-3,
            why_lo="below a Welch hop every segment is refit anyway; 1e-300 overflowed the fit "
            "schedule",
            hi=3600.0,
        ),
        _p(
            "monitor.baseline_hz",
            (0.0, 0.0),
            "Hz",
            "baseline of mode_1, mode_2; 0 = report/model",
            kind=_N,
            count=2,
            lo=0.0,
        ),
        _p(
            "monitor.baseline_sigma_hz",
            (0.0, 0.0),
            "Hz",
            "standard uncertainty of the baselines",
            kind=_N,
            count=2,
            lo=0.0,
        ),
        _p(
            "monitor.baseline_report",
            "",
            "",
            "commissioning report.json, or a compensated baseline (docs/baselines.md)",
            kind="text",
        ),
        _p(
            "monitor.baseline_wheelset",
            "same",
            "",
            "'same': monitor.baseline_report must be of this wheelset.id; 'any': of any",
            kind="text",
            choices=("same", "any"),
        ),
        _p(
            "monitor.warn_sigma",
            4.7,
            "1",
            "WARN when |shift| >= this many combined sigmas",
            lo=0.0,
        ),
        _p(
            "monitor.error_sigma",
            7.0,
            "1",
            "ERROR when |shift| >= this many combined sigmas",
            lo=0.0,
        ),
        _p(
            "monitor.min_shift_percent",
            0.2,
            "%",
            "WARN floor of |shift| (ERROR: 2x) vs a measured baseline",
            lo=0.0,
        ),
        _p(
            "monitor.model_min_shift_percent",
            10.0,
            "%",
            "the floor when the baseline is the model",
            lo=0.0,
        ),
        _p(
            "monitor.hysteresis_sigma",
            1.0,
            "1",
            "a level is left this many sigmas below its threshold",
            lo=0.0,
        ),
        _p(
            "monitor.min_coherence",
            0.5,
            "1",
            "no verdict below this mean coherence in the fit band",
            lo=0.0,
            hi=1.0,
        ),
        _p(
            "monitor.min_averaging_s",
            30.0,
            "s",
            "no verdict before this much averaged data",
            lo=0.0,
        ),
        # Raising and latching (issue 23 item 5; monitor/detector.py, docs/monitor.md).
        _p(
            "monitor.confirm_k",
            1,
            "verdicts",
            "a level is raised when reached in this many of the last monitor.confirm_n "
            "verdicts (1 of 1: at once)",
            kind="integer",
            lo=1,
            hi=100,
        ),
        _p(
            "monitor.confirm_n",
            1,
            "verdicts",
            "the window of monitor.confirm_k (>= monitor.confirm_k)",
            kind="integer",
            lo=1,
            hi=100,
        ),
        _p(
            "monitor.latch_error",
            True,
            "",
            "an ERROR stays until acknowledged (the node's ~/reset service)",
            kind="bool",
        ),
    ),
    relations=DETECTOR_RELATIONS,
)


#: Output-only parameters; the Welch settings are the ``frf.*`` ones and
#: ``wheelset.wheel_radius`` gives the rolling radius (docs/output-only.md).
OUTPUT_ONLY_PARAMETERS = Schema(
    (
        Param(
            "monitor.method",
            "auto",
            "",
            "estimation method: auto (forces present: frf, else output_only), frf, output_only",
            kind="text",
            choices=("auto", "frf", "output_only"),
        ),
        Param("oma.fit_halfwidth", 6.0, "", "output-only fit band half-width in units of "
              "zeta f", lo=1.0, hi=20.0),
        Param("oma.max_order", 60, "", "wheel orders masked from the speed (1..max_order)",
              kind="integer", lo=1, hi=10000),
        Param("oma.line_guard_lines", 2.0, "lines", "masked each side of a wheel-order or "
              "detected line", lo=0.0, hi=50.0),
        Param("oma.speed_horizon_s", 2.0, "s", "how long a segment waits for the speed "
              "covering it (data time)", lo=0.0, hi=60.0),
        Param("oma.spike_ratio", 3.0, "", "pre-fit spike test: this many times above both "
              "neighbourhoods 3-4 lines away", lo=1.0, hi=1e6),
        Param("oma.line_sigma", 5.0, "", "post-fit line test: standardized residual above "
              "this (and oma.line_min_ratio)", lo=1.0, hi=1e6),
        Param("oma.line_min_ratio", 0.25, "", "post-fit line test: excess over the model "
              "above this fraction of it", lo=0.0, hi=1e6),
        Param("oma.min_clean_fraction", 0.5, "", "lines clean in less of the average than "
              "this are not fitted", lo=0.0, hi=1.0),
        Param("oma.record_average", "whole", "", "output-only average of a recorded run "
              "(replay, fleet): whole = linear over the record (sigma ~ 1/sqrt(length)), "
              "memory = as the live node (frf.averaging, frf.memory_s)", kind="text",
              choices=("whole", "memory")),
    )
)  # fmt: skip
