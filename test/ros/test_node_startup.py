"""Both node console scripts: bad ROS arguments at startup give one ``error:`` line, exit 1.

The real executables run as subprocesses (bounded timeout); what rcl rejects while parsing the
arguments (a missing or malformed ``--params-file``, an empty ``-p`` value) must not end in a
traceback, and neither must what the node's own validation rejects.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPTS = ("deflection_node", "frf_monitor_node")


def _run(script: str, ros_args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    exe = shutil.which(script, path=str(Path(sys.executable).parent))
    assert exe is not None
    assert exe, f"console script {script} not installed"
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return subprocess.run(
        [exe, "--ros-args", *ros_args],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        cwd=cwd,
    )


def _one_error_line(proc: subprocess.CompletedProcess[str]) -> str:
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: "), lines
    return lines[0]


def _files(tmp_path: Path) -> dict[str, Path]:
    files = {
        "missing": tmp_path / "no_such_params.yaml",
        "bad_yaml": tmp_path / "bad_yaml.yaml",
        "not_ros": tmp_path / "not_ros.yaml",
        "no_ros_parameters": tmp_path / "no_ros_parameters.yaml",
    }
    files["bad_yaml"].write_text("/**:\n  ros__parameters:\n    axle_length: 2.11: 3\n")
    files["not_ros"].write_text("axle_length: 2.11\n")
    files["no_ros_parameters"].write_text("/**:\n  wheelset:\n    axle_length: 2.11\n")
    return files


@pytest.mark.parametrize("script", SCRIPTS)
@pytest.mark.parametrize(
    ("case", "needles"),
    [
        ("missing", ["cannot be read", "No such file"]),
        ("bad_yaml", ["not valid YAML", "line 3"]),
        ("not_ros", ["ros__parameters"]),
        ("no_ros_parameters", ["ros__parameters"]),
    ],
)
def test_bad_params_file_is_one_error_line(
    script: str, case: str, needles: list[str], tmp_path: Path
) -> None:
    path = _files(tmp_path)[case]
    line = _one_error_line(_run(script, ["--params-file", str(path)], tmp_path))
    assert str(path) in line, line
    for needle in needles:
        assert needle in line, line


@pytest.mark.parametrize("script", SCRIPTS)
def test_empty_parameter_value_is_one_error_line(script: str, tmp_path: Path) -> None:
    line = _one_error_line(_run(script, ["-p", "wheelset.id:="], tmp_path))
    assert "parameter wheelset.id" in line, line
    assert "'wheelset.id:='" in line, line  # the value as given
    assert "empty" in line, line


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (["-p", "wheelset.id"], ["wheelset.id", "NAME:=VALUE"]),
        (["-p", "tracker.prior_hz:=[90.0, 191"], ["parameter tracker.prior_hz", "'[90.0, 191'"]),
        # Not caught by the checks before rclpy.init: rcl's own message, on one line.
        (["-p", "tracker.prior_hz:=[90.0, abc]"], ["tracker.prior_hz:=[90.0, abc]"]),
        (["--params-file"], ["--params-file", "no file"]),
        (["--no-such-flag"], ["--no-such-flag"]),
        # Issue 9: an 18-line RCLError before.
        # Issue 20: rcl said "node name must not start with a number" for /ax/.
        (["-r", "__ns:=/ax/"], ["namespace '/ax/'", "must not end with '/' (e.g. /ax)"]),
        (
            ["-r", "__ns:=axle_1"],
            ["namespace 'axle_1'", "must start with '/' (e.g. -r __ns:=/axle_1)"],
        ),
        (["-r", "__ns:=/1ax"], ["namespace '/1ax'", "part '1ax' starts with a digit"]),
        (["-r", "__ns:=/a-b"], ["namespace '/a-b'", "part 'a-b' has '-'"]),
    ],
)
def test_other_bad_ros_arguments_are_one_error_line(
    args: list[str], needles: list[str], tmp_path: Path
) -> None:
    line = _one_error_line(_run("frf_monitor_node", args, tmp_path))
    for needle in needles:
        assert needle in line, line
    assert "/project/src" not in line  # no C source locations


def test_an_empty_string_value_reaches_the_node_validation(tmp_path: Path) -> None:
    """``-p wheelset.id:='""'`` is a valid override (an empty string): the node refuses it."""
    line = _one_error_line(_run("deflection_node", ["-p", 'wheelset.id:=""'], tmp_path))
    assert "parameter wheelset.id: expected a non-empty string, got ''" in line, line


def _run_plain(script: str, args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    exe = shutil.which(script, path=str(Path(sys.executable).parent))
    assert exe, f"console script {script} not installed"
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return subprocess.run(
        [exe, *args], capture_output=True, text=True, timeout=60, env=env, cwd=cwd
    )


def test_a_typo_in_a_params_file_is_refused_with_did_you_mean(tmp_path: Path) -> None:
    """``wheelset.gear_mas: 0.0`` used to start the node with the 350 kg gear, no word (one
    script here, the other below with -p: both go through ros.parameters.NodeParameters)."""
    script = "deflection_node"
    path = tmp_path / "typo.yaml"
    path.write_text("/**:\n  ros__parameters:\n    wheelset:\n      gear_mas: 0.0\n")
    line = _one_error_line(_run(script, ["--params-file", str(path)], tmp_path))
    assert "parameter wheelset.gear_mas" in line, line
    assert "did you mean wheelset.gear_mass?" in line, line


def test_an_unknown_p_override_is_refused_with_did_you_mean(tmp_path: Path) -> None:
    script = "frf_monitor_node"
    line = _one_error_line(_run(script, ["-p", "stale_after:=2.0"], tmp_path))
    assert "parameter stale_after " in line, line
    assert "did you mean stale_after_s?" in line, line


def test_the_other_nodes_parameters_in_a_shared_file_are_accepted(tmp_path: Path) -> None:
    """A file for both nodes: the deflection node takes it (frf.* belong to the FRF monitor);
    --help afterwards proves nothing else is needed to test it: it exits on a bad value."""
    path = tmp_path / "both.yaml"
    path.write_text(
        "/**:\n  ros__parameters:\n    frf:\n      segment_s: 2.0\n    gap_limit_s: -1.0\n"
    )
    line = _one_error_line(_run("deflection_node", ["--params-file", str(path)], tmp_path))
    assert "parameter gap_limit_s" in line, line  # got past the name check to the value check


@pytest.mark.parametrize("script", SCRIPTS)
def test_help_prints_usage_and_does_not_start_the_node(script: str, tmp_path: Path) -> None:
    proc = _run_plain(script, ["--help"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"usage: {script}"), proc.stdout
    assert "wheelset.gear_mass" in proc.stdout  # the parameters, from the schema
    assert "started:" not in proc.stderr


@pytest.mark.parametrize("script", SCRIPTS)
def test_version(script: str, tmp_path: Path) -> None:
    from wheelset_monitor import __version__

    proc = _run_plain(script, ["--version"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert __version__ in proc.stdout


@pytest.mark.parametrize("script", SCRIPTS)
def test_an_unknown_plain_argument_is_one_error_line(script: str, tmp_path: Path) -> None:
    proc = _run_plain(script, ["--frobnicate"], tmp_path)
    line = _one_error_line(proc)
    assert "--frobnicate" in line, line
    assert "--help" in line, line


@pytest.mark.parametrize("script", SCRIPTS)
def test_one_startup_log_line(script: str, tmp_path: Path) -> None:
    """namespace, parameters file and the model's frequencies, once, then SIGINT: exit 0."""
    import signal

    from wheelset_monitor.config.params import default_config_path

    exe = shutil.which(script, path=str(Path(sys.executable).parent))
    assert exe is not None
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    cfg = str(default_config_path())
    proc = subprocess.Popen(
        [exe, "--ros-args", "--params-file", cfg, "-r", "__ns:=/axle_7"],
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    try:
        assert proc.stderr is not None
        line = proc.stderr.readline()  # bounded: the node logs this line first, or exits
    finally:
        proc.send_signal(signal.SIGINT)
        rest = proc.communicate(timeout=30)[1]
    assert "started: namespace /axle_7" in line, (line, rest)
    assert f"parameters file {cfg}" in line, line
    assert " Hz" in line, line
    assert "89.5" in line, line  # mode_1 of the 060EA model
    assert "started:" not in rest  # once
    assert proc.returncode == 0, rest
