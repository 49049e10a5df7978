"""The operating-condition buffers are bounded whether or not FRF segments complete (issue 20,
hostile 6): 8 h of a 100 Hz speed topic with no signal keeps at most twice the window, and a
segment after that uses the newest samples exactly as an unbounded buffer would."""

from __future__ import annotations

import numpy as np
import pytest

from wheelset_monitor.monitor.conditions import ConditionAverager
from wheelset_monitor.monitor.oma import OmaConfig, OutputSpectrumEstimator


def test_eight_hours_of_speed_without_signals_stay_in_the_window() -> None:
    rate, hours = 100.0, 8.0
    ch = ConditionAverager("speed", 4.0, 1.0)
    ref = ConditionAverager("speed", 4.0, 1.0)  # given only the last 10 minutes
    chunk = 1000  # 10 s per push
    n = int(hours * 3600 * rate)
    rng = np.random.default_rng(6)
    peak = 0
    for i in range(0, n, chunk):
        t = (i + np.arange(chunk)) / rate
        v = 30.0 + 0.1 * rng.standard_normal(chunk)
        ch.push(t, v)
        if t[0] >= hours * 3600 - 600:
            ref.push(t, v)
        peak = max(peak, ch.buffered)
    window = ch.keep_s * rate
    assert ch.samples == n
    assert peak <= 2 * window + chunk  # about 37 000 samples (0.6 MB), not 2.9 million
    assert ch.dropped == n - ch.buffered
    # The signals come back: a segment at the end is averaged from the same samples.
    t_end = n / rate
    ch.segment(t_end)
    ref.segment(t_end)
    assert ch.value == pytest.approx(ref.value, rel=0, abs=1e-12)


def test_a_stray_stamp_far_ahead_does_not_empty_the_buffer() -> None:
    ch = ConditionAverager("temperature", 4.0, 1.0)
    ch.push(np.arange(2000) / 10.0, np.full(2000, 20.0))
    ch.push([1e6], [20.0])  # one stamp far ahead
    ch.push(200.0 + np.arange(2000) / 10.0, np.full(2000, 21.0))
    assert ch.buffered >= ch.keep_s * 10.0  # the window behind the real newest, not the stray
    ch.segment(399.9)
    assert ch.value == pytest.approx(21.0)


def test_output_only_speed_buffer_is_bounded_when_the_accelerations_stop() -> None:
    est = OutputSpectrumEstimator(OmaConfig(sample_rate_hz=2000.0, wheel_radius_m=0.46))
    est.push(np.arange(8000) / 2000.0, np.zeros((8000, 2)))
    for k in range(100):  # 1000 s of speed at 20 Hz after the accelerations stopped
        t = 4.0 + (k * 200 + np.arange(200)) / 20.0
        est.push_speed(t, np.full(200, 30.0))
    keep_s = est.SPEED_KEEP_S + est.config.segment_s + est.config.speed_horizon_s
    assert len(est._vt) <= (keep_s + est.SPEED_LEAD_S) * 20.0 + 2


def test_power_outliers_flag_a_spike_not_stationary_data_or_a_real_rise() -> None:
    """The segment outlier test (monitor.welch.PowerOutliers): 0 of 6000 segments of coloured
    stationary noise flagged (200 seeds), a level rising 10 times at once not flagged, a spike
    flagged, a lasting rise of 1000 times followed after at most 8 segments."""
    from wheelset_monitor.monitor.welch import PowerOutliers

    nf = 1600
    flagged = 0
    for seed in range(200):
        rng = np.random.default_rng(seed)
        shape = np.exp(rng.uniform(-3.0, 3.0, size=(nf, 1)))  # a coloured spectrum
        po = PowerOutliers()
        for _ in range(30):
            spec = shape * (rng.standard_normal((nf, 4)) + 1j * rng.standard_normal((nf, 4)))
            flagged += po.check(spec)
    assert flagged == 0
    rng = np.random.default_rng(1)

    def seg(level: float) -> np.ndarray:
        return level * (rng.standard_normal((nf, 2)) + 1j * rng.standard_normal((nf, 2)))

    po = PowerOutliers()
    for _ in range(8):
        assert not po.check(seg(1.0))
    assert not po.check(seg(np.sqrt(10.0)))  # the excitation 10 times stronger: real
    spike = seg(1.0)
    spike[:, 0] += 300.0  # a spike: flat spectrum, 90000 times the power
    assert po.check(spike)
    follows = [po.check(seg(np.sqrt(1000.0))) for _ in range(12)]
    assert not any(follows[8:]), follows


def test_one_speed_stamp_far_ahead_does_not_block_the_later_ones() -> None:
    """Output-only speed: a single stamp 1e6 s ahead was taken as the newest, and every later
    sample (not after it) was dropped; now it is held until the next one tells, and a speed
    that goes on after a pause is taken with its first sample."""
    est = OutputSpectrumEstimator(OmaConfig(sample_rate_hz=2000.0, wheel_radius_m=0.46))
    assert est.push_speed(np.arange(100) / 10.0, np.full(100, 30.0)) == 100
    assert est.push_speed([1e6], [30.0]) == 0  # held
    assert est.push_speed(10.0 + np.arange(100) / 10.0, np.full(100, 31.0)) == 100
    assert max(est._vt) < 1e6
    # a pause of 300 s, then the speed goes on: both of the first two samples kept
    assert est.push_speed(320.0 + np.arange(2) / 10.0, np.full(2, 32.0)) == 2


@pytest.mark.parametrize("with_the_data", [False, True])
def test_speed_pushed_far_ahead_is_counted(with_the_data: bool) -> None:
    """Output-only speed kept from about SPEED_LEAD_S ahead of the data: a 300 s record's whole
    speed pushed before its accelerations leaves its first part without a speed
    (``unknown_speed_segments``), and the samples dropped before their data came are counted
    (``speed_dropped_ahead``, in the inputs status); pushed with the data, none."""
    fs, dur = 2000.0, 300.0
    est = OutputSpectrumEstimator(OmaConfig(sample_rate_hz=fs, wheel_radius_m=0.625))
    rng = np.random.default_rng(12)
    ts = np.arange(0.0, dur, 0.1)
    if not with_the_data:
        est.push_speed(ts, np.full(ts.size, 27.8))
    step = int(2 * fs)
    for i in range(0, int(dur * fs), step):
        t = (i + np.arange(step)) / fs
        if with_the_data:
            near = ts[(ts >= t[0]) & (ts <= t[-1])]
            est.push_speed(near, np.full(near.size, 27.8))
        est.push(t, rng.standard_normal((step, 2)))
    est.flush()
    if with_the_data:
        assert est.speed_dropped_ahead == 0
        assert est.unknown_speed_segments == 0
    else:
        assert est.speed_dropped_ahead > 1000  # about 150 s of a 10 Hz speed
        assert est.unknown_speed_segments > 50
