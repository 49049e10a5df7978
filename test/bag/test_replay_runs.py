"""The replay gathers clean batch messages into runs (one pipeline call per run); the nodes
take them one by one. Both give the same report and the same output bag, bit for bit, on a
record with faults among clean stretches: a gap, a NaN, two swapped batches, a malformed one,
batches of another size. And the batch reader's straight-from-the-bytes path reads what
deserialising reads."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import batch_msg

from wheelset_monitor.bag import replay as rp
from wheelset_monitor.bag.io import (
    BagReader,
    BagWriter,
    iter_signal_blocks,
    select_inputs,
)
from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model.modal import build_model
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.signals.messages import parse_columns

GATES_OFF = ("tracker.min_averages=1", "tracker.max_chi2=1e300", "tracker.sigma_floor_factor=0")


@pytest.fixture(scope="module")
def faulty_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """24 s at 2 kHz in batches of 200 and 137 samples, with faults between clean stretches."""
    run = simulate(
        build_model(WheelsetParams()), SimulationSpec(duration_s=24.0, seed=4, start_time_s=80.0)
    )
    path = tmp_path_factory.mktemp("runs") / "bag"
    n = run.t.size
    starts = list(range(0, n // 2, 200)) + list(range(n // 2, n, 137))
    spans = [(a, b) for a, b in zip(starts, [*starts[1:], n], strict=True)]
    spans[30], spans[31] = spans[31], spans[30]  # recorded out of order
    del spans[50:53]  # a gap of 0.3 s
    with BagWriter(path, "mcap") as bag:
        for k, (i0, i1) in enumerate(spans):
            t, q, a = run.t[i0:i1], run.forces[i0:i1].copy(), run.accelerations[i0:i1].copy()
            if k == 70:
                q[7, 1] = np.nan
            if k == 90:
                a[3, 0] = np.inf
            log = 10**9 * 80 + k * 100_000_000
            bag.write("/contact_force/batch", log, batch_msg(t, q[:, 0], q[:, 1]))
            bag.write("/acceleration/batch", log + 1, batch_msg(t, a[:, 0], a[:, 1]))
            if k == 110:
                bad = batch_msg(t[:3], t[:3], t[:3])
                bad.layout.dim[0].stride = 7
                bag.write("/contact_force/batch", log + 2, bad)
    return path


def _contents(bag: Path) -> dict[str, list[tuple[int, Any]]]:
    out: dict[str, list[tuple[int, Any]]] = {}
    with BagReader(bag) as reader:
        for topic, t_ns, m in reader.messages():
            if topic == "/diagnostics":
                v: Any = [
                    (s.name, s.level, s.message, [(kv.key, kv.value) for kv in s.values])
                    for s in m.status
                ]
            elif hasattr(m, "data"):
                v = np.asarray(m.data).tobytes()
            else:
                v = np.r_[m.position, m.velocity, m.effort].tobytes()
            out.setdefault(topic, []).append((t_ns, v))
    return out


@pytest.mark.parametrize("extra", [(), ("align_horizon_s=0.3",)], ids=["default", "horizon"])
def test_runs_give_the_message_by_message_outputs(
    faulty_bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, extra: tuple[str, ...]
) -> None:
    """Also with a pairing horizon shorter than the runs' default span (the runs shorten)."""
    overrides = ("frf.segment_s=1.0", "monitor.update_period_s=0.5", *GATES_OFF, *extra)
    opts = rp.ReplayOptions(overrides=overrides, plots=False)
    gathered = rp.replay(faulty_bag, tmp_path / "runs", opts)
    monkeypatch.setattr(rp._Replay, "RUN_SPAN_S", 0.0)  # every message on its own
    single = rp.replay(faulty_bag, tmp_path / "single", opts)
    a, b = dict(gathered.report), dict(single.report)
    for r in (a, b):  # where and when it ran: the same but for the time
        assert r.pop("provenance")["bag"] is not None
    pa, pb = a.pop("processing"), b.pop("processing")
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    # The report says what was done: the same fits, the messages in fewer pipeline calls.
    assert pa["updates"] == pb["updates"] >= 20
    assert pa["mode_fits_warm"] == pb["mode_fits_warm"] > 0
    assert pa["batch_messages"] == pb["batch_messages"] == pb["batch_pipeline_calls"]
    assert pa["batch_pipeline_calls"] < 0.7 * pa["batch_messages"]  # 0.5 s between fits
    # The faults were seen (and are the same in both): the run rule met all of them.
    assert a["input"]["rejected_messages"] == 1
    assert a["input"]["rejected_by"]["deflection"] >= 1
    assert a["modes"][0]["frequency_hz"] is not None
    assert gathered.bag is not None
    assert single.bag is not None
    ca, cb = _contents(gathered.bag), _contents(single.bag)
    assert sorted(ca) == sorted(cb)
    for topic in cb:
        assert len(ca[topic]) == len(cb[topic]), topic
        assert ca[topic] == cb[topic], topic  # bytes and statuses: bit for bit
    assert len(cb["/diagnostics"]) >= 20


def test_bytes_path_reads_what_deserialising_reads(faulty_bag: Path) -> None:
    with BagReader(faulty_bag) as reader:
        inputs = select_inputs(faulty_bag, reader.topics, None, {})
        blocks = [b for b in iter_signal_blocks(reader, inputs) if not isinstance(b, str)]
        parsed = []
        for topic, _, msg in reader.messages(inputs.topics):
            try:
                parsed.append(parse_columns(msg, topic, "t,left,right"))
            except Exception:
                continue
    assert len(blocks) == len(parsed) > 300
    assert sum(b.msg is None for b in blocks) > 0.9 * len(blocks)  # the fast path is taken
    for blk, rows in zip(blocks, parsed, strict=True):
        np.testing.assert_array_equal(blk.t, rows[:, 0])
        np.testing.assert_array_equal(blk.values, rows[:, 1:3])
