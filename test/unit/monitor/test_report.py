"""Reading baseline reports: hostile files give one InputError naming the file, never a hang."""

from __future__ import annotations

import json
import os

import pytest

from wheelset_monitor.errors import InputError
from wheelset_monitor.monitor import Baseline, baselines_from_report
from wheelset_monitor.monitor.report import MAX_DEPTH, read_json_file

NAMES = ("mode_1", "mode_2")


def _good():
    return {
        "modes": [
            {"name": "mode_1", "frequency_hz": 89.5, "sigma_hz": 0.05},
            {"name": "mode_2", "frequency_hz": 191.2},
        ]
    }


def test_a_good_report_gives_the_baselines(tmp_path):
    p = tmp_path / "report.json"
    p.write_text(json.dumps(_good()), encoding="utf-8")
    got = baselines_from_report(p, NAMES)
    assert got["mode_1"] == Baseline(89.5, 0.05, "report")
    assert got["mode_2"] == Baseline(191.2, 0.0, "report")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('{"modes": [{"name": "mode_1", "frequency_hz": 1' + "0" * 400 + "}]}", "not valid JSON"),
        ('{"modes": [{"name": ["mode_1"], "frequency_hz": 90.0}]}', "no mode named 'mode_1'"),
        ("[" * 100_000 + "]" * 100_000, f"nested deeper than {MAX_DEPTH}"),
        ('{"modes": [{"name": "mode_1", "frequency_hz": NaN}]}', "frequency_hz invalid"),
        ('{"modes": 5}', "'modes' missing or not a list"),
    ],
    ids=["400-digit number", "list as name", "100k levels", "NaN", "modes not a list"],
)
def test_hostile_reports_are_refused_naming_the_file(tmp_path, text, match):
    p = tmp_path / "hostile.json"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(InputError, match=match) as err:
        baselines_from_report(p, NAMES)
    assert str(p) in str(err.value)


def test_latin1_text_is_refused(tmp_path):
    p = tmp_path / "latin1.json"
    p.write_bytes('{"modes": [], "note": "Gr\u00fc\u00dfe"}'.encode("latin-1"))
    with pytest.raises(InputError, match="not UTF-8") as err:
        read_json_file(p)
    assert str(p) in str(err.value)


def test_a_fifo_is_refused_without_blocking(tmp_path):
    p = tmp_path / "fifo.json"
    os.mkfifo(p)
    with pytest.raises(InputError, match="not a regular file") as err:
        baselines_from_report(p, NAMES)  # no writer: a blocking open would hang here
    assert str(p) in str(err.value)


def test_a_huge_or_missing_file_is_refused(tmp_path):
    p = tmp_path / "big.json"
    with p.open("wb") as f:
        f.truncate(5 * 1024 * 1024)
    with pytest.raises(InputError, match="larger than"):
        read_json_file(p)
    with pytest.raises(InputError, match="cannot be read"):
        read_json_file(tmp_path / "missing.json")
    with pytest.raises(InputError, match="not a regular file"):
        read_json_file(tmp_path)
