"""SampleAligner and InputHealth: pairing, rejections with reasons, resets; message helpers."""

from __future__ import annotations

import numpy as np
import pytest

from wheelset_monitor.errors import InputError
from wheelset_monitor.signals.messages import (
    batch_data,
    fill_batch_layout,
    parse_batch,
    seconds_to_stamp_parts,
    stamp_to_seconds,
)
from wheelset_monitor.signals.timebase import InputHealth, SampleAligner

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


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_equal_stamps_pair_as_the_general_search_does(seed):
    """Channels stamped alike take a shortcut in the matching: the rows, the pending samples
    and every count are those of the general search (forced here by moving the accelerations'
    stamps by 1e-9 s, well within the tolerance), on blocks with bad values, duplicates,
    backward steps and a channel that falls behind."""
    rng = np.random.default_rng(seed)
    names = ["force_left", "force_right", "accel_left", "accel_right"]
    t = 100.0 + np.arange(4000) * DT
    v = rng.normal(size=(t.size, 4))
    v[rng.choice(t.size, 20, replace=False), rng.integers(0, 4, 20)] = np.nan
    cuts = np.sort(rng.choice(np.arange(1, t.size), 60, replace=False))
    blocks = np.split(np.arange(t.size), cuts)
    al = SampleAligner(names, DT / 4, horizon_s=0.5)
    moved = SampleAligner(names, DT / 4, horizon_s=0.5)
    got, want = [], []
    for k, idx in enumerate(blocks):
        if k % 7 == 3:  # a resent piece: duplicates and samples behind the last
            idx = np.concatenate([idx[: idx.size // 2], idx[: idx.size // 2]])
        order = names if k % 5 else names[::-1]
        for name in order:
            col = names.index(name)
            if k % 11 == 5 and col == 3:
                continue  # this channel misses a block: the others' samples go unmatched
            tt = t[idx] + (1e-9 if col >= 2 else 0.0)
            got.append(al.push(name, t[idx], v[idx, col]))
            want.append(moved.push(name, tt, v[idx, col]))
    gt, gv = _collect(got)
    wt, wv = _collect(want)
    assert gt.size > 3000
    np.testing.assert_array_equal(gt, wt)
    np.testing.assert_array_equal(gv, wv)
    assert al.pending == moved.pending
    for name in names:
        assert al.health.channels[name].rejected == moved.health.channels[name].rejected
    assert al.health.rejected_total > 0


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
    """All channels jump back and go on (a looped bag): reset, the old pending samples are
    dropped as ``reset``, the new pass pairs as in a fresh aligner."""
    al = SampleAligner(["left", "right"], DT / 4, horizon_s=0.2)
    t = 100.0 + np.arange(100) * DT
    al.push("left", t, np.zeros(100))
    al.push("right", t[:90], np.zeros(90))  # 10 left samples pending
    t2 = np.arange(400) * DT  # back to t = 0, 0.2 s
    rows = al.push("left", t2, t2 + 1.0)  # held: not yet confirmed by the other channel
    assert len(rows) == 0
    assert al.health.resets == 0
    assert al.held == {"left": 400, "right": 0}
    rows = al.push("right", t2, t2 + 2.0)
    assert al.health.resets == 1
    assert al.health.channels["left"].rejected == {"reset": 10}
    np.testing.assert_array_equal(rows.t, t2)
    np.testing.assert_array_equal(rows.values, np.stack([t2 + 1.0, t2 + 2.0], axis=1))
    assert al.held == {"left": 0, "right": 0}


def _stream(n, k=2):
    t = 50.0 + np.arange(n) * DT
    return t, np.stack([np.sin(t * (c + 1)) for c in range(k)], axis=1)


def _interleaved(al, t, vals, names, extra=None):
    """Push one sample per channel in turn; ``extra[i]`` = (channel, t, value) pushed just
    before sample i."""
    out = []
    for i in range(t.size):
        if extra and i in extra:
            for ch, te, ve in extra[i]:
                out.append(al.push(ch, [te], [ve]))
        for c, name in enumerate(names):
            out.append(al.push(name, [t[i]], [vals[i, c]]))
    return _collect(out)


@pytest.mark.parametrize("names", [["left", "right"], ["fl", "fr", "al", "ar"]])
@pytest.mark.parametrize("where", [1, 500, 1999])
def test_one_stray_old_sample_is_rejected_and_nobody_loses_data(names, where):
    """ONE sample stamped 5 s in the past on one channel (horizon 1 s): rejected as
    out_of_order, no reset, every row of every channel kept."""
    k = len(names)
    t, vals = _stream(2000, k)
    clean = SampleAligner(names, DT / 4, horizon_s=1.0)
    want_t, want_v = _interleaved(clean, t, vals, names)
    al = SampleAligner(names, DT / 4, horizon_s=1.0)
    got_t, got_v = _interleaved(al, t, vals, names, {where: [(names[1], t[0] - 5.0, 9e9)]})
    assert al.health.resets == 0
    np.testing.assert_array_equal(got_t, want_t)
    np.testing.assert_array_equal(got_v, want_v)
    assert got_t.size == 2000
    assert al.health.channels[names[1]].rejected == {"out_of_order": 1}
    assert al.health.rejected_total == 1


def test_a_resent_old_batch_on_one_channel_is_rejected():
    t, vals = _stream(4000)
    al = SampleAligner(["left", "right"], DT / 4, horizon_s=2.0, reset_after_s=1.0)
    rows = [al.push("left", t[:3000], vals[:3000, 0]), al.push("right", t[:3000], vals[:3000, 1])]
    rows.append(al.push("left", t[:200], vals[:200, 0]))  # 1.4 s old, resent: held
    assert al.held["left"] == 200
    rows.append(al.push("left", t[3000:], vals[3000:, 0]))  # the stream goes on
    rows.append(al.push("right", t[3000:], vals[3000:, 1]))
    got_t, got_v = _collect(rows)
    np.testing.assert_array_equal(got_t, t)
    np.testing.assert_array_equal(got_v, vals)
    assert al.health.resets == 0
    assert al.health.channels["left"].rejected == {"out_of_order": 200}
    assert al.held == {"left": 0, "right": 0}


def test_per_sample_backlog_behind_batches_is_rejected_not_reset():
    """The live failure: the same four signals arrive as batches and, lagging 3 s behind, as
    per-sample messages, served round-robin (one message per subscription per round). The
    lagging copies are rejected; the batches' rows are all kept; no reset."""
    names = ["force_left", "force_right", "accel_left", "accel_right"]
    t, vals = _stream(20000, 4)  # 10 s
    al = SampleAligner(names, DT / 4, horizon_s=2.0)
    lag = int(3.0 / DT)
    rows = []
    per_sample = 0
    for b0 in range(0, t.size, 200):
        for c, name in enumerate(names):  # one per-sample message of each channel ...
            i = (b0 - lag) // 200  # one sample per round: the backlog grows
            if i >= 0:
                rows.append(al.push(name, [t[i]], [vals[i, c]]))
                per_sample += 1
        sl = slice(b0, b0 + 200)  # ... then the two batch messages (left, right each)
        for c, name in enumerate(names):
            rows.append(al.push(name, t[sl], vals[sl, c]))
    got_t, got_v = _collect(rows)
    assert al.health.resets == 0
    np.testing.assert_array_equal(got_t, t)
    np.testing.assert_array_equal(got_v, vals)
    assert per_sample > 100
    assert al.health.rejected_total == per_sample


@pytest.mark.parametrize("chunk", [1, 37, 1000])
def test_looped_stream_resets_once_and_any_chunking_gives_the_same_rows(chunk):
    """A looped bag of per-sample or batch messages: one reset, the second pass gives exactly
    the rows of a fresh aligner, whatever the chunking."""
    names = ["fl", "fr", "al", "ar"]
    t, vals = _stream(3000, 4)  # 1.5 s
    tt = np.concatenate([t, t])
    vv = np.concatenate([vals, vals + 1.0])
    fresh = SampleAligner(names, DT / 4, horizon_s=1.0)
    want = []
    for a in range(0, t.size, chunk):
        for c, n in enumerate(names):
            want.append(fresh.push(n, t[a : a + chunk], vals[a : a + chunk, c] + 1.0))
    want_t, want_v = _collect(want)
    assert want_t.size == t.size
    al = SampleAligner(names, DT / 4, horizon_s=1.0)
    rows = []
    for a in range(0, tt.size, chunk):
        for c, n in enumerate(names):
            rows.append(al.push(n, tt[a : a + chunk], vv[a : a + chunk, c]))
    got_t, got_v = _collect(rows)
    assert al.health.resets == 1
    np.testing.assert_array_equal(got_t[: t.size], t)
    np.testing.assert_array_equal(got_v[: t.size], vals)
    np.testing.assert_array_equal(got_t[t.size :], want_t)
    np.testing.assert_array_equal(got_v[t.size :], want_v)


def test_a_dead_channel_does_not_block_a_reset_forever():
    """After a loop one channel stays silent: the others' held samples reset the aligner once
    they span the horizon (their partners could not have waited longer)."""
    al = SampleAligner(["left", "right"], DT / 4, horizon_s=0.1)
    t = 10.0 + np.arange(400) * DT
    al.push("left", t, np.zeros(400))
    al.push("right", t, np.zeros(400))
    t2 = np.arange(400) * DT  # 0.2 s, only on the left
    al.push("left", t2, np.ones(400))
    assert al.health.resets == 1
    assert al.held["left"] == 0
    assert al.pending["left"] <= 0.1 / DT + 1  # the rest waits, then expires as usual


def test_one_stray_future_sample_costs_no_reset():
    """A sample stamped 5 s ahead on one channel: its own channel goes on from the past; the
    stray one is dropped, the channels pair again, without a reset."""
    t, vals = _stream(2000)
    al = SampleAligner(["left", "right"], DT / 4, horizon_s=1.0)
    got_t, got_v = _interleaved(
        al, t, vals, ["left", "right"], {1000: [("left", t[1000] + 5.0, 9e9)]}
    )
    assert al.health.resets == 0
    assert al.health.channels["left"].rejected.get("out_of_order") == 1
    assert got_t.size >= 1998  # at most the pair waiting at the stray's arrival lost
    assert got_t[-1] == t[-1]
    assert 9e9 not in got_v


def test_a_stray_future_sample_at_the_end_of_a_batch_expires_nothing():
    """Batches: the left one ends with a sample stamped 5 s ahead and comes before the right
    one. The stray must not expire the waiting samples (the left batch's own, here): every row
    but the stray's pairs, the stray is rejected once the left channel goes on, no reset."""
    t, vals = _stream(2000)
    al = SampleAligner(["left", "right"], DT / 4, horizon_s=1.0)
    left = vals[:, 0].copy()
    t_left = t.copy()
    t_left[199] += 5.0  # the last sample of the first left batch
    rows = []
    for lo in range(0, t.size, 200):
        s = slice(lo, lo + 200)
        rows.append(al.push("left", t_left[s], left[s]))
        rows.append(al.push("right", t[s], vals[s, 1]))
    got_t, got_v = _collect(rows)
    health = al.health.channels
    assert health["left"].rejected.get("expired", 0) == 0
    assert health["right"].rejected.get("expired", 0) == 0
    assert health["left"].rejected.get("out_of_order") == 1  # the stray
    assert health["right"].rejected.get("unmatched") == 1  # the stray's partner
    assert al.health.resets == 0
    np.testing.assert_array_equal(got_t, np.delete(t, 199))
    np.testing.assert_array_equal(got_v, np.delete(vals, 199, axis=0))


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


def test_an_empty_batch_is_rejected_by_name():
    """N = 0 is refused (and so counted as malformed by the nodes and the replay), not taken
    silently as a message that carried nothing."""
    msg, _ = _batch(0)
    with pytest.raises(InputError, match=r"topic contact_force/batch: layout.dim\[0\].size is 0"):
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


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"confirm_s": 0.0}, r"confirm_s: must be in \(0, horizon_s = 1.0\], got 0.0"),
        ({"confirm_s": 2.0}, r"confirm_s: .* got 2.0"),
        ({"reset_after_s": -1.0}, r"reset_after_s: must be > 0, got -1.0"),
    ],
)
def test_aligner_options_validated(kw, match):
    from wheelset_monitor.errors import ParameterError

    with pytest.raises(ParameterError, match=match):
        SampleAligner(["left", "right"], DT / 4, horizon_s=1.0, **kw)
