"""A compensated baseline with one non-numeric field is one error line naming the field, in
replay (the real command line), not a traceback (issue 20, hostile 2); the nodes and ``run``
build the same parameters (test_run_faults.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import REPO, assert_clean_error, compensated_baseline, run_cli


@pytest.mark.parametrize(
    ("field", "value"), [("dof", [1]), ("prior_mean", 5), ("birge_ratio", {}), ("chi2", "1")]
)
def test_a_non_numeric_field_is_one_error_line(tmp_path: Path, field: str, value: object) -> None:
    doc = json.loads(compensated_baseline(tmp_path).read_text())
    doc["quantities"]["mode_1"][field] = value
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    proc = run_cli("replay", REPO / "bags" / "commissioning", "-o", tmp_path / "out",
                   "--baseline", bad)  # fmt: skip
    assert_clean_error(proc, str(bad), f"quantities.mode_1.{field}")
