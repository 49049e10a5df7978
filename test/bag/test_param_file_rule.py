"""One rule for a parameter file, in every verb and node: a file from which nothing applies
(no ``/**`` section and none named after the reader's nodes; e.g. the wrapper
``/**: ros__parameters:`` left out) is an error naming the file and what it holds, never the
default wheelset in silence. Real command lines on the repository's bags and real node scripts.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from helpers import REPO, assert_clean_error, console_script, run_cli

BAG = REPO / "bags" / "commissioning"

#: No wrapper: the user's values (an invalid one even) would be ignored.
UNWRAPPED = "wheelset:\n  gear_mass: -5.0\n"
#: Only a section of a node that is not among the reader's.
OTHER_NODE = "other_node:\n  ros__parameters:\n    wheelset:\n      gear_mass: -5.0\n"


@pytest.fixture(params=["unwrapped", "other_node", "empty_mapping"])
def no_section(request: pytest.FixtureRequest, tmp_path: Path) -> Path:
    text = {"unwrapped": UNWRAPPED, "other_node": OTHER_NODE, "empty_mapping": "{}\n"}
    path = tmp_path / f"{request.param}.yaml"
    path.write_text(text[request.param], encoding="utf-8")
    return path


def test_replay_refuses_a_file_from_which_nothing_applies(
    no_section: Path, tmp_path: Path
) -> None:
    proc = run_cli("replay", BAG, "-o", tmp_path / "out", "--params", no_section, "--no-plots")
    assert_clean_error(proc, str(no_section), "no section applies", "/**")
    assert not (tmp_path / "out" / "report.json").exists()


def test_fleet_refuses_a_file_from_which_nothing_applies(no_section: Path, tmp_path: Path) -> None:
    proc = run_cli("fleet", BAG, "-o", tmp_path / "out", "--params", no_section, "--no-plots")
    assert_clean_error(proc, str(no_section), "no section applies")


def test_fleet_axle_params_refuses_a_file_from_which_nothing_applies(tmp_path: Path) -> None:
    path = tmp_path / "axle.yaml"
    path.write_text(UNWRAPPED, encoding="utf-8")
    proc = run_cli("fleet", BAG, "-o", tmp_path / "out", "--axle-params", f"/={path}")
    assert_clean_error(proc, str(path), "no section applies")


@pytest.mark.parametrize("verb", ["model", "synth"])
def test_model_and_synth_refuse_it_too(verb: str, no_section: Path, tmp_path: Path) -> None:
    extra = ["-o", str(tmp_path / "s"), "--duration", "1"] if verb == "synth" else []
    proc = run_cli(verb, "--params", no_section, *extra)
    assert_clean_error(proc, str(no_section))


def test_a_node_section_alone_is_enough_for_replay(tmp_path: Path) -> None:
    path = tmp_path / "deflection_only.yaml"
    path.write_text(
        "deflection:\n  ros__parameters:\n    wheelset:\n      id: from-the-node-section\n",
        encoding="utf-8",
    )
    proc = run_cli("replay", BAG, "-o", tmp_path / "out", "--params", path, "--no-plots")
    assert proc.returncode == 0, proc.stderr
    assert "from-the-node-section" in (tmp_path / "out" / "report.json").read_text()


@pytest.mark.parametrize(
    ("script", "module"),
    [
        ("deflection_node", "wheelset_monitor.ros.deflection_node"),
        ("frf_monitor_node", "wheelset_monitor.ros.frf_monitor_node"),
    ],
)
def test_node_refuses_a_file_with_only_another_nodes_section(
    script: str, module: str, tmp_path: Path
) -> None:
    path = tmp_path / "other.yaml"
    path.write_text(OTHER_NODE, encoding="utf-8")
    env = dict(os.environ, PYTHONPATH=str(REPO), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.run(
        [*console_script(script, module), "--ros-args", "--params-file", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        check=False,
    )
    assert_clean_error(proc, str(path), "no section applies", "other_node")


def test_run_refuses_a_file_with_only_another_nodes_section(tmp_path: Path) -> None:
    path = tmp_path / "other.yaml"
    path.write_text(OTHER_NODE, encoding="utf-8")
    proc = run_cli("run", "--namespace", "/ax", "--params", f"/ax={path}", timeout=60)
    assert_clean_error(proc, str(path), "no section applies")


def test_fleet_refuses_a_selector_that_matches_no_axle(tmp_path: Path) -> None:
    """A per-axle file or value for a namespace or wheelset id no bag has (a typo: /axle_9 for
    the root axle, an id nobody gave) was silently unused: now one error line naming each such
    argument and the namespaces and ids there are, before any work (no results written)."""
    good = tmp_path / "axle.yaml"
    good.write_text("/**:\n  ros__parameters:\n    monitor:\n      warn_sigma: 5.0\n")
    out = tmp_path / "out"
    proc = run_cli(
        "fleet", BAG, "-o", out, "--no-plots", "--axle-params", f"/axle_9={good}",
        "--axle-set", "LOCO-X:monitor.error_sigma=9",
    )  # fmt: skip
    line = assert_clean_error(
        proc, f"--axle-params /axle_9={good}", "--axle-set LOCO-X:monitor.error_sigma=9",
        "matches no axle", "namespaces: /",
    )  # fmt: skip
    assert "060EA" in line  # the wheelset id there is
    assert not (out / "results.parquet").exists()


def test_replay_is_one_wheelset_whichever_section_names_it(tmp_path: Path) -> None:
    """The report's wheelset.id came from the deflection section: a file giving it in the FRF
    monitor's section only reported the default id, while the FRF fit used the file's. A value
    in one section applies to both; two different values are refused naming the key."""
    import json

    one = tmp_path / "frf_only.yaml"
    one.write_text("frf_monitor:\n  ros__parameters:\n    wheelset:\n      id: LOCO-9\n")
    out = tmp_path / "out"
    proc = run_cli("replay", BAG, "-o", out, "--params", one, "--no-plots")
    assert proc.returncode == 0, proc.stderr
    assert json.loads((out / "report.json").read_text())["wheelset"]["id"] == "LOCO-9"
    two = tmp_path / "two.yaml"
    two.write_text(
        "deflection:\n  ros__parameters:\n    wheelset:\n      gear_mass: 300.0\n"
        "frf_monitor:\n  ros__parameters:\n    wheelset:\n      gear_mass: 310.0\n"
    )
    proc = run_cli("replay", BAG, "-o", tmp_path / "o2", "--params", two, "--no-plots")
    assert_clean_error(proc, str(two), "wheelset.gear_mass", "300.0", "310.0", "one wheelset")
