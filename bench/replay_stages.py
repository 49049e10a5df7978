"""Where a whole-process replay spends its time (run by bench_replay.py in a fresh process).

    python bench/replay_stages.py BAG OUT_DIR

Does what ``wheelset-monitor replay BAG -o OUT_DIR`` does (plots included), with clocks around
its stages, and prints one JSON object of seconds (wall, perf_counter):

- ``imports_engine``: the replay engine's imports (numpy, scipy.optimize, scipy.signal,
  rosbags, the package); ``imports_plots``: matplotlib's (Figure, Agg canvas);
- ``read``: reading and parsing the input messages (the time inside the bag iterator);
- ``fits``: the FRF updates' mode fits (``FrfMonitorPipeline._fit``), ``fit_calls``;
- ``deflection``: the deflection pipeline; ``write``: writing the output bag's messages;
- ``stream``: the whole pass over the bag (all of the above but imports and plots, and the
  rest: the FRF estimator, pairing, time-base screening, accumulators);
- ``plots``: the three plots; ``total``: from the start of this script to the end.
"""

from __future__ import annotations

import time

T0 = time.perf_counter()

import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def main() -> int:
    bag, out = Path(sys.argv[1]), Path(sys.argv[2])
    t = time.perf_counter()
    from wheelset_monitor.bag import io, replay
    from wheelset_monitor.deflection.pipeline import DeflectionPipeline
    from wheelset_monitor.monitor.pipeline import FrfMonitorPipeline

    times: dict[str, float] = {"imports_engine": time.perf_counter() - T0}
    t = time.perf_counter()
    from wheelset_monitor.bag import plots

    plots._figure_class()
    times["imports_plots"] = time.perf_counter() - t
    acc = {"read": 0.0, "fits": 0.0, "deflection": 0.0, "write": 0.0, "fit_calls": 0.0}

    def clocked(owner: Any, name: str, key: str) -> None:
        inner = getattr(owner, name)

        def wrapper(*args: Any, **kw: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return inner(*args, **kw)
            finally:
                acc[key] += time.perf_counter() - t0
                if key == "fits":
                    acc["fit_calls"] += 1

        setattr(owner, name, wrapper)

    clocked(FrfMonitorPipeline, "_fit", "fits")
    clocked(DeflectionPipeline, "process", "deflection")
    clocked(io.BagWriter, "write", "write")
    clocked(io.BagWriter, "write_raw", "write")
    blocks = replay.iter_signal_blocks

    def timed_blocks(*args: Any) -> Any:
        it = blocks(*args)
        while True:
            t0 = time.perf_counter()
            try:
                blk = next(it)
            except StopIteration:
                acc["read"] += time.perf_counter() - t0
                return
            acc["read"] += time.perf_counter() - t0
            yield blk

    replay.iter_signal_blocks = timed_blocks  # type: ignore[assignment]
    t = time.perf_counter()
    result = replay.replay(bag, out, replay.ReplayOptions(plots=True))
    wall = time.perf_counter() - t
    times["plots"] = result.timings.get("plots_s", 0.0)
    times["stream"] = result.timings["replay_s"]
    times["report_and_commit"] = wall - times["stream"] - times["plots"]
    times.update(acc)
    times["total"] = time.perf_counter() - T0
    print(json.dumps(times))
    return 0


if __name__ == "__main__":
    sys.exit(main())
