"""A recorded output-only run is judged on all its data (issue 20): the replay's output-only
average is linear over the whole record (``oma.record_average`` "whole"), so the reported
sigma falls as 1 / sqrt(record length); ``memory`` keeps the live node's 60 s memory.

Real bags (``synth --no-forces``, at rest), the real command line. One record of 160 s and its
first 40 s (the same seed: the same data): sigma(160 s) / sigma(40 s) = 0.5 expected (measured
over 20 seeds in bench/bench_oma_record.py: 0.156 / 0.098 / 0.068 Hz at 60 / 150 / 300 s,
scatter / sigma 0.75-0.89); with ``memory`` the 160 s record is judged on about its last 60 s.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from helpers import run_cli


@pytest.fixture(scope="module")
def records(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("record")
    out = {}
    for name, seconds in (("short", 40), ("long", 160)):
        bag = d / name
        proc = run_cli("synth", "-o", bag, "--duration", str(seconds), "--no-forces", "--seed",
                       "21", "--force-colour", "1")  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        out[name] = bag
    return out


def _replay(bag: Path, out: Path, *args: str) -> dict[str, Any]:
    # one fit at the end of the record (the period longer than the record): the report's
    # numbers for a fraction of the cost
    proc = run_cli("replay", bag, "-o", out, "--quiet", "--no-plots", "--set",
                   "monitor.update_period_s=1000", *args)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rep: dict[str, Any] = json.loads((out / "report.json").read_text())
    return rep


def _sigmas(rep: dict[str, Any]) -> list[float]:
    out = []
    for m in rep["modes"]:
        assert m["method"] == "output_only"
        assert m["sigma_hz"] is not None, m
        out.append(float(m["sigma_hz"]))
    return out


def test_a_recorded_run_is_judged_on_all_its_data(
    records: dict[str, Path], tmp_path: Path
) -> None:
    short = _replay(records["short"], tmp_path / "short")
    long = _replay(records["long"], tmp_path / "long")
    memory = _replay(records["long"], tmp_path / "memory", "--set", "oma.record_average=memory")
    assert long["processing"]["averaging"] == "linear"
    assert "memory_s" not in long["processing"]
    assert memory["processing"]["averaging"] == "exponential"
    assert memory["processing"]["memory_s"] == 60.0
    for k, (s40, s160, s_mem) in enumerate(
        zip(_sigmas(short), _sigmas(long), _sigmas(memory), strict=True)
    ):
        assert 0.38 < s160 / s40 < 0.66, (k, s40, s160)  # 1 / sqrt(4) = 0.5
        assert s_mem / s160 > 1.3, (k, s_mem, s160)  # sqrt(160 / 60) = 1.63 expected
