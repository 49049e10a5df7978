"""A speed topic that goes silent while the wheelset turns: no verdict, not a false alarm.

The monitor (the node's and the replay's :class:`FrfMonitor`, live defaults: 60 s exponential
memory) is commissioned at 100 km/h. The live run turns at 100 km/h with its speed for 60 s,
then at 40 km/h with the speed topic silent. Before, the FRF method held the last speed for 60 s
and then kept the average of the segments that had one: its whirl pairs were fitted at
100 km/h on data at 40 km/h, and mode_2 went to ERROR at z 27-53. Now a segment takes a speed
sample at most 2 s old (as the output-only estimator's ``oma.speed_horizon_s``), and when more
than 10 % of the average has none the modes get no verdict, saying why.
"""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np
import pytest

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.rotor import kmh
from wheelset_monitor.model.simulate import SimulatedRun, SimulationSpec, simulate
from wheelset_monitor.monitor.params import build_frf_monitor, monitor_settings
from wheelset_monitor.monitor.status import FrfMonitor

MODEL = AssumedModesModel(WheelsetParams())


def _run(seed: int, duration: float, vk: float, start: float = 0.0) -> SimulatedRun:
    spec = SimulationSpec(duration_s=duration, seed=seed, speed_mps=kmh(vk), start_time_s=start)
    return simulate(MODEL, spec, kinematics=False)


def _feed(mon: FrfMonitor, run: SimulatedRun, vk: float, speed: bool, method: str,
          every: float = 0.1, on_step: Callable[[], None] | None = None) -> None:  # fmt: skip
    """1 s pieces of ``run``; with ``speed`` a speed sample every ``every`` s, with them."""
    stamps = np.arange(run.t[0], run.t[-1] + 1.0, every)
    for i in range(0, run.t.size, 2000):
        s = slice(i, i + 2000)
        t = run.t[s]
        if speed:
            ts = stamps[(stamps >= t[0]) & (stamps < t[0] + 1.0)]
            mon.push_condition("speed", ts, np.full(ts.size, kmh(vk)))
        for k, side in enumerate(("left", "right")):
            if method == "frf":
                mon.push(f"force_{side}", t, run.forces[s, k])
            mon.push(f"accel_{side}", t, run.accelerations[s, k])
        if on_step is not None:
            on_step()


def _monitor(method: str, extra: dict[str, object]) -> FrfMonitor:
    flat: dict[str, object] = {"monitor.method": method, "wheelset.wheel_radius": 0.625}
    return build_frf_monitor(monitor_settings({**flat, **extra}))


@pytest.fixture(scope="module", params=["frf", "output_only"])
def commissioned(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    method = request.param
    com = _monitor(method, {"monitor.update_period_s": 60.0, "frf.averaging": "linear"})
    _feed(com, _run(1, 300.0, 100.0), 100.0, True, method)
    modes = com.report_modes()
    assert all(m["frequency_hz"] is not None for m in modes), modes
    path = tmp_path_factory.mktemp(method) / "report.json"
    path.write_text(json.dumps({"status": "OK", "modes": modes}))
    return method, str(path)


def test_a_speed_gone_silent_gives_no_verdict_not_a_false_alarm(commissioned) -> None:  # type: ignore[no-untyped-def]
    method, report = commissioned
    mon = _monitor(method, {"monitor.baseline_report": report})
    _feed(mon, _run(2, 60.0, 100.0), 100.0, True, method)
    active = mon.active
    assert [v.verdict for v in active.verdicts] == [True, True]
    assert [v.level for v in active.verdicts] == [0, 0]
    seen: list[tuple[int, bool]] = []

    def look() -> None:
        seen.extend((v.level, v.verdict) for v in mon.active.verdicts)

    _feed(mon, _run(3, 120.0, 40.0, 60.0), 40.0, False, method, on_step=look)
    assert max(level for level, _ in seen) == 0, seen  # never a WARN or ERROR
    statuses = mon.active.mode_statuses()
    for st in statuses:
        assert st["values"]["verdict"] == "held", st
        assert "speed unknown in" in st["message"], st["message"]
        assert "went silent" in st["message"], st["message"]
    values = mon.active.input_values()
    key = "speed.missing_segments" if method == "frf" else "speed_missing_segments"
    assert int(values[key]) > 50, values


@pytest.mark.parametrize("method", ["frf", "output_only"])
def test_a_slow_speed_topic_is_not_missing(method: str) -> None:
    """A speed sample every 1.5 s (under the 2 s hold, longer than a 1 s piece) is a speed
    for every segment: no segment missing, verdicts given."""
    mon = _monitor(method, {"monitor.baseline_hz": [87.0, 190.0]})
    _feed(mon, _run(4, 60.0, 100.0), 100.0, True, method, every=1.5)
    values = mon.active.input_values()
    key = "speed.missing_segments" if method == "frf" else "speed_missing_segments"
    assert values[key] == "0", values
    assert all(v.verdict for v in mon.active.verdicts), mon.active.mode_statuses()
