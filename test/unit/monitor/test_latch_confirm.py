"""The detector's k-of-n raising and ERROR latch (issue 23 item 5), and the monitor's
acknowledgement: the numbers the node's ``~/reset`` and the replay share."""

from __future__ import annotations

import math

import pytest

from wheelset_monitor.errors import ParameterError
from wheelset_monitor.monitor.detector import (
    ERROR,
    OK,
    WARN,
    Baseline,
    DetectorConfig,
    ModeEstimate,
    ShiftDetector,
    confirmed_level,
)
from wheelset_monitor.monitor.params import build_frf_monitor, monitor_settings

S = 0.03  # sigma [Hz]; against 90 Hz: -0.2 Hz WARN (6.7 sigma), -0.4 Hz ERROR (13 sigma)
LEVEL_OF = {"ok": 90.0, "warn": 90.0 - 0.2, "error": 90.0 - 0.4}


def _est(f: float, ok: bool = True) -> ModeEstimate:
    return ModeEstimate(
        "mode_1", f, S, 0.01, 1e-4, 0.99, "mimo", (f - 5, f + 5), 40, 1.0, 60.0, 60.0, ok
    )


def _det(**kw: object) -> ShiftDetector:
    return ShiftDetector({"mode_1": Baseline(90.0, 0.0, "parameters")}, DetectorConfig(**kw))  # type: ignore[arg-type]


def _levels(det: ShiftDetector, seq: str) -> list[int]:
    return [det.update(_est(LEVEL_OF[w])).level for w in seq.split()]


def test_one_of_one_without_latch_is_the_plain_state_machine() -> None:
    seq = "ok warn error error warn ok error ok"
    plain = _levels(_det(), seq)
    assert plain == [OK, WARN, ERROR, ERROR, WARN, OK, ERROR, OK]
    assert _levels(_det(confirm_k=1, confirm_n=1, latch_error=False), seq) == plain


def test_k_of_n_raises_only_after_k_of_the_last_n() -> None:
    det = _det(confirm_k=2, confirm_n=3)
    # One ERROR verdict alone raises nothing; the second within 3 does.
    assert _levels(det, "error ok ok") == [OK, OK, OK]
    assert _levels(det, "error ok error") == [OK, OK, ERROR]
    v = _det(confirm_k=3, confirm_n=5).update(_est(LEVEL_OF["error"]))
    assert v.level == OK
    assert "ERROR in 1 of the last 1 verdicts (raised at 3 of 5)" in v.message
    # WARN then ERROR: two of three reach WARN at the 2nd verdict, ERROR waits for 2 ERRORs.
    assert _levels(_det(confirm_k=2, confirm_n=3), "warn error error") == [OK, WARN, ERROR]
    # Leaving is at once (the hysteresis of the state machine is the leaving rule).
    assert _levels(det, "ok") == [OK]


def test_error_latches_until_acknowledged() -> None:
    det = _det(latch_error=True)
    assert _levels(det, "warn ok error ok ok") == [WARN, OK, ERROR, ERROR, ERROR]
    v = det.update(_est(LEVEL_OF["ok"]))
    assert v.level == ERROR
    assert v.message.startswith("large shift latched until reset; now within")
    assert det.acknowledge() == {"mode_1": OK}
    assert det.levels["mode_1"] == OK
    assert _levels(det, "ok warn") == [OK, WARN]
    assert det.acknowledge() == {}  # nothing latched


def test_acknowledging_a_persisting_shift_keeps_error() -> None:
    det = _det(latch_error=True)
    _levels(det, "error error")
    assert det.acknowledge() == {"mode_1": ERROR}  # the data still says ERROR
    assert _levels(det, "error ok") == [ERROR, ERROR]  # latched again


def test_latch_survives_a_reset_of_the_levels_and_a_restored_state() -> None:
    det = _det(latch_error=True)
    _levels(det, "error ok")
    det.levels.clear()  # what a time jump back does (pipeline.reset)
    assert det.update(_est(LEVEL_OF["ok"])).level == ERROR
    fresh = _det(latch_error=True)
    fresh.levels.update({"mode_1": ERROR})  # a state file restores levels only
    assert fresh.update(_est(LEVEL_OF["ok"])).level == ERROR
    no_verdict = fresh.update(_est(math.nan, ok=False))
    assert (no_verdict.level, no_verdict.verdict) == (ERROR, False)


def test_confirmed_level() -> None:
    assert confirmed_level([OK, WARN, ERROR], 1) == ERROR
    assert confirmed_level([OK, WARN, ERROR], 2) == WARN
    assert confirmed_level([OK, WARN, ERROR], 3) == OK


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"confirm_k": 0}, r"monitor\.confirm_k: expected an integer in 1\.\.100, got 0"),
        ({"confirm_n": 101}, r"monitor\.confirm_n: expected an integer in 1\.\.100"),
        # both moved off their defaults: the upper one is named, as on every other path
        (
            {"confirm_k": 3, "confirm_n": 2},
            r"monitor\.confirm_n: must be >= monitor\.confirm_k \(3\), got 2$",
        ),
        ({"latch_error": 1}, r"monitor\.latch_error: expected true or false"),
    ],
)
def test_bad_confirmation_parameters_are_named(kw: dict[str, object], match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        DetectorConfig(**kw)  # type: ignore[arg-type]


def test_schema_defaults_and_the_monitor_acknowledgement() -> None:
    s = monitor_settings({})
    cfg = s.pipeline.detector
    assert (cfg.confirm_k, cfg.confirm_n, cfg.latch_error) == (1, 1, True)
    with pytest.raises(ParameterError, match=r"monitor\.confirm_k: must be <= monitor\.conf"):
        monitor_settings({"monitor.confirm_k": 4})  # n at its default (1)
    with pytest.raises(ParameterError, match=r"monitor\.confirm_n: must be >= monitor\.conf"):
        monitor_settings({"monitor.confirm_k": 4, "monitor.confirm_n": 3})
    with pytest.raises(ParameterError, match=r"monitor\.latch_error: expected true or false"):
        monitor_settings({"monitor.latch_error": "yes"})
    mon = build_frf_monitor(s)
    assert mon.acknowledge() == (False, "no latched ERROR")
    mon.pipeline.detector.levels["mode_1"] = ERROR
    mon.pipeline.detector.raw_levels["mode_1"] = OK
    released, text = mon.acknowledge()
    assert released
    assert "mode_1 OK" in text
    assert mon.pipeline.detector.levels["mode_1"] == OK
