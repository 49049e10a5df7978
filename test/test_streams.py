"""SampleAligner and InputHealth: pairing, rejections with reasons, resets; message helpers."""

from __future__ import annotations

import numpy as np
import pytest

from wheelset_monitor.errors import InputError
from wheelset_monitor.messages import (
    batch_data,
    fill_batch_layout,
    parse_batch,
    seconds_to_stamp_parts,
    stamp_to_seconds,
)
from wheelset_monitor.streams import InputHealth, SampleAligner

DT = 1.0 / 2000.0


def _collect(rows_list):
    t = np.concatenate([r.t for r in rows_list]) if rows_list else np.empty(0)
    v = np.concatenate([r.values for r in rows_list]) if rows_list else np.empty((0, 2))
    return t, v


def test_interleaved_single_samples_pair_immediately():
    al = SampleAligner(["left", "right"], tolerance_s=DT / 4)
    rng = np.random.default_rng(1)
    t = np.arange(200) * DT
    jitter = rng.uniform(-DT / 5, DT / 5, t.size)
    out = []
    for i in range(t.size):
        first, second = ("left", "right") if i % 3 else ("right", "left")
        tt = {"left": t[i], "right": t[i] + jitter[i]}
        vv = {"left": i, "right": 10 * i}
        assert len(al.push(first, [tt[first]], [vv[first]])) == 0
        rows = al.push(second, [tt[second]], [vv[second]])
        assert len(rows) == 1  # completed by the second channel, no delay
        out.append(rows)
    got_t, got_v = _collect(out)
    np.testing.assert_array_equal(got_t, t)  # stamped with the reference (left) time
    np.testing.assert_array_equal(got_v[:, 0], np.arange(200))
    np.testing.assert_array_equal(got_v[:, 1], 10 * np.arange(200))
    assert al.health.rejected_total == 0


def test_batches_of_any_split_give_the_same_rows():
    t = np.arange(1000) * DT
    left, right = np.sin(t), np.cos(t)
    whole = SampleAligner(["left", "right"], DT / 4)
    whole.push("right", t, right)
    ref = whole.push("left", t, left)
    pieces = SampleAligner(["left", "right"], DT / 4)
    rows = []
    for a, b in [(0, 7), (7, 300), (300, 301), (301, 1000)]:
        rows.append(pieces.push("left", t[a:b], left[a:b]))
    for a, b in [(0, 500), (500, 1000)]:
        rows.append(pieces.push("right", t[a:b], right[a:b]))
    got_t, got_v = _collect(rows)
    np.testing.assert_array_equal(got_t, ref.t)
    np.testing.assert_array_equal(got_v, ref.values)
    assert got_t.size == 1000


def test_four_channels():
    names = ["force_left", "force_right", "accel_left", "accel_right"]
    al = SampleAligner(names, DT / 4)
    t = np.arange(50) * DT
    rows = [al.push(n, t, t * (k + 1)) for k, n in enumerate(names)]
    got_t, got_v = _collect(rows)
    np.testing.assert_array_equal(got_t, t)
    np.testing.assert_array_equal(got_v, t[:, None] * np.arange(1, 5)[None, :])


def test_rejections_are_counted_by_reason_and_good_data_kept():
    al = SampleAligner(["left", "right"], DT / 4, horizon_s=0.5)
    t = np.arange(10) * DT
    al.push("right", t, np.ones(10))
    bad_left = np.ones(10)
    bad_left[3] = np.nan
    bad_left[5] = np.inf
    rows = al.push("left", t, bad_left)
    assert rows.t.size == 8
    assert 3 * DT not in rows.t
    assert 5 * DT not in rows.t
    h = al.health.channels
    assert h["left"].rejected == {"nonfinite": 2}
    assert h["right"].rejected == {"unmatched": 2}  # their partners were bad
    # Duplicates and out-of-order samples.
    al.push("left", [t[-1]], [1.0])
    al.push("left", [t[-3]], [1.0])
    assert h["left"].rejected["duplicate"] == 1
    assert h["left"].rejected["out_of_order"] == 1
    # Still pairing afterwards.
    al.push("left", [10 * DT], [2.0])
    rows = al.push("right", [10 * DT], [3.0])
    np.testing.assert_array_equal(rows.values, [[2.0, 3.0]])


def test_dead_channel_samples_expire_after_horizon():
    al = SampleAligner(["left", "right"], DT / 4, horizon_s=0.1)
    t = np.arange(1000) * DT  # 0.5 s
    rows = al.push("left", t, np.zeros_like(t))
    assert len(rows) == 0
    assert al.pending["left"] <= 0.1 / DT + 1
    assert al.health.channels["left"].rejected["expired"] == pytest.approx(1000 - 0.1 / DT, abs=2)


def test_unmatched_when_timestamps_disagree():
    al = SampleAligner(["left", "right"], DT / 10)
    t = np.arange(20) * DT
    al.push("left", t, np.zeros(20))
    shifted = t.copy()
    shifted[4] += DT / 3  # beyond tolerance
    rows = al.push("right", shifted, np.zeros(20))
    assert rows.t.size == 19
    assert al.health.channels["left"].rejected["unmatched"] == 1
    assert al.health.channels["right"].rejected["unmatched"] == 1


def test_backward_jump_resets():
    al = SampleAligner(["left", "right"], DT / 4, horizon_s=0.2)
    t = 100.0 + np.arange(100) * DT
    al.push("left", t, np.zeros(100))
    al.push("right", t[:90], np.zeros(90))  # 10 left samples pending
    rows = al.push("left", [0.0], [1.0])  # looped bag: back to t = 0
    assert len(rows) == 0
    assert al.health.resets == 1
    assert al.health.channels["left"].rejected["reset"] == 10
    rows = al.push("right", [0.0], [2.0])
    np.testing.assert_array_equal(rows.values, [[1.0, 2.0]])


def test_input_health_rates_and_gaps():
    h = InputHealth(["a"], gap_limit_s=0.01)
    t = np.arange(2000) / 2000.0
    h.accepted("a", t)
    assert h.rate_hz("a") == pytest.approx(2000.0)
    h.accepted("a", 2.0 + np.arange(10) / 2000.0)  # a 1 s gap
    assert h.channels["a"].gaps == 1
    assert h.channels["a"].max_gap_s == pytest.approx(1.0005, abs=1e-6)
    kv = dict(h.key_values())
    assert kv["a.samples"] == "2010"
    assert h.is_stale(now_s=5.0, stale_after_s=1.0)
    h.mark_arrival(4.5)
    assert not h.is_stale(now_s=5.0, stale_after_s=1.0)
    with pytest.raises(InputError, match="channel 'b'"):
        h.rejected("b", "nonfinite")


class _Dim:
    def __init__(self, label="", size=0, stride=0):
        self.label, self.size, self.stride = label, size, stride


class _Layout:
    def __init__(self):
        self.dim = []
        self.data_offset = 0


class _Msg:
    def __init__(self):
        self.layout = _Layout()
        self.data = np.empty(0)


def _batch(n=5):
    msg = _Msg()
    t = np.arange(n) * DT
    msg.data = batch_data(t, t + 1, t + 2)
    fill_batch_layout(msg, n, "t,left,right", _Dim)
    return msg, t


def test_parse_batch_roundtrip():
    msg, t = _batch()
    tt, left, right = parse_batch(msg, "contact_force/batch")
    np.testing.assert_array_equal(tt, t)
    np.testing.assert_array_equal(left, t + 1)
    np.testing.assert_array_equal(right, t + 2)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("label0", "rows", r"dim\[0\].label must be 'samples', got 'rows'"),
        ("label1", "t,l,r", r"dim\[1\].label must be 't,left,right', got 't,l,r'"),
        ("stride0", 7, r"dim\[0\].stride must be 3 x size = 15, got 7"),
        ("size1", 2, r"dim\[1\].size must be 3, got 2"),
        ("data", np.zeros(14), r"data has 14 values, layout says 5 x 3 = 15"),
        ("offset", 1, r"data_offset must be 0, got 1"),
    ],
)
def test_parse_batch_names_the_bad_field(field, value, match):
    msg, _ = _batch()
    d0, d1 = msg.layout.dim
    if field == "label0":
        d0.label = value
    elif field == "label1":
        d1.label = value
    elif field == "stride0":
        d0.stride = value
    elif field == "size1":
        d1.size = value
    elif field == "data":
        msg.data = value
    else:
        msg.layout.data_offset = value
    with pytest.raises(InputError, match="topic contact_force/batch: .*" + match):
        parse_batch(msg, "contact_force/batch")


def test_stamp_conversions():
    sec, ns = seconds_to_stamp_parts(12.25 + 3e-9)
    assert (sec, ns) == (12, 250000003)
    assert seconds_to_stamp_parts(0.9999999999) == (1, 0)

    class _S:
        pass

    s = _S()
    s.sec, s.nanosec = sec, ns
    assert stamp_to_seconds(s) == pytest.approx(12.250000003, abs=1e-12)
