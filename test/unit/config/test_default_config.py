"""The default config: found the same way by every verb; a fallback to built-in values is said.

``model``, ``synth`` and ``replay`` read ``default_config_path()`` (the ament share/ path of a
colcon install, else the package data) through ``config.default_parameters``. If the file is
missing, each runs on the built-in defaults (the paper's 060EA) and says so in one stderr line.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from wheelset_monitor.cli.main import main
from wheelset_monitor.config import params


def test_the_default_config_ships_with_the_package() -> None:
    path = params.default_config_path()
    assert path.name == "wheelset_060ea.yaml"
    assert path.is_file()
    flat = params.load_parameter_file(path)
    assert flat["wheelset.id"] == "060EA-axle-1"
    assert params.default_parameters() == flat


def test_every_verb_says_when_it_falls_back(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "share" / "wheelset_060ea.yaml"
    monkeypatch.setattr(params, "default_config_path", lambda: missing)
    monkeypatch.setattr(params, "_FALLBACK_SAID", set())

    def warnings(err: str) -> list[str]:
        return [line for line in err.splitlines() if line.startswith("warning:")]

    assert main(["model", "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["natural_frequencies_hz"][:2] == pytest.approx(
        [89.534, 191.331], abs=1e-3
    )
    assert warnings(err) == [
        f"warning: default parameter file {missing} not found: using the built-in defaults "
        "(the paper's 060EA wheelset)"
    ]
    for verb in (
        ["synth", "-o", str(tmp_path / "run"), "--duration", "2"],
        ["replay", str(tmp_path / "run"), "-o", str(tmp_path / "out"), "--quiet", "--no-plots"],
    ):
        monkeypatch.setattr(params, "_FALLBACK_SAID", set())
        assert main(verb) == 0, verb
        assert len(warnings(capsys.readouterr().err)) == 1, verb  # once, not per node section


def test_no_fallback_line_when_the_config_is_found(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["model"]) == 0
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("node", ["deflection", "frf_monitor"])
def test_a_node_without_a_parameter_file_runs_the_shipped_values(node: str) -> None:
    """The nodes declare their parameters from the schema; replay and the fleet read the
    shipped file. Every value of the file equals the schema default, so a node started without
    ``--params-file`` (e.g. from a colcon install) runs what replay runs on the same data."""
    from wheelset_monitor.deflection.params import SCHEMA as DEFLECTION
    from wheelset_monitor.monitor.params import SCHEMA as MONITOR

    schema = DEFLECTION if node == "deflection" else MONITOR
    flat = params.default_parameters(node)
    assert flat, "the shipped file has no values for this node"
    differ = {
        k: (v, schema[k].default)
        for k, v in flat.items()
        if (list(v) if isinstance(v, (list, tuple)) else v)
        != (
            list(schema[k].default)
            if isinstance(schema[k].default, (list, tuple))
            else schema[k].default
        )
    }
    assert differ == {}
