"""A real install: ``pip install .`` (not editable) into a fresh venv WITHOUT the ROS wheels.

Only the dependencies the package declares (``install_requires``) are installed, from pip's
index and cache, into a venv that does not see the development venv. Then the offline verbs run
from the installed console script, for real, outside the source tree: ``model``, ``synth`` (a
few seconds of data) and ``replay`` on that bag with its plots (matplotlib is a declared
dependency); the config is the installed package data, found without a fallback line; ``play``
(which needs rclpy) ends in one ``error:`` line, not a traceback.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

#: What ``pip install .`` needs of the tree (the rest: tests, bags, caches, venvs, outputs).
SOURCES = (
    "setup.py",
    "setup.cfg",
    "pyproject.toml",
    "package.xml",
    "README.md",
    "resource",
    "wheelset_monitor",
)

#: ROS modules that must NOT be importable in the fresh venv (else the test proves nothing).
ROS_MODULES = ("rclpy", "rcl_interfaces", "std_msgs", "sensor_msgs", "ament_index_python")


def _env(venv: Path) -> dict[str, str]:
    """The environment of a user of the fresh venv: nothing of the development venv or ROS."""
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(("PYTHON", "AMENT_", "COLCON_", "ROS_PACKAGE", "VIRTUAL_ENV"))
        and k not in ("LD_LIBRARY_PATH", "PYTEST_CURRENT_TEST")
    }
    env["PATH"] = os.pathsep.join([str(venv / "bin"), "/usr/local/bin", "/usr/bin", "/bin"])
    env["VIRTUAL_ENV"] = str(venv)
    env["MPLBACKEND"] = "Agg"
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONNOUSERSITE"] = "1"
    return env


@pytest.fixture(scope="module")
def venv(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    root = tmp_path_factory.mktemp("fresh-install")
    src = root / "src"
    src.mkdir()
    for name in SOURCES:
        path = REPO / name
        if path.is_dir():
            shutil.copytree(
                path, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info")
            )
        elif path.is_file():
            shutil.copy2(path, src / name)
    env = root / "venv"
    try:
        subprocess.run([sys.executable, "-m", "venv", str(env)], check=True, timeout=120, cwd=root)
        pip = subprocess.run(
            [str(env / "bin" / "python"), "-m", "pip", "install", "-q", "--no-compile", str(src)],
            capture_output=True,
            text=True,
            timeout=600,
            cwd=root,
            env=_env(env),
            check=False,
        )
        assert pip.returncode == 0, f"pip install . failed:\n{pip.stdout}\n{pip.stderr}"
        yield env
    finally:
        shutil.rmtree(root, ignore_errors=True)


def _run(
    venv: Path, *args: str, cwd: Path, timeout: float = 180
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(venv / "bin" / "wheelset-monitor"), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env=_env(venv),
        check=False,
    )


def test_the_fresh_venv_has_no_ros_and_the_package_is_not_editable(venv: Path) -> None:
    code = (
        "import importlib.util as u, json, wheelset_monitor as w;"
        f"print(json.dumps([[m for m in {list(ROS_MODULES)!r} if u.find_spec(m)], w.__file__]))"
    )
    out = subprocess.run(
        [str(venv / "bin" / "python"), "-c", code],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=venv.parent,
        env=_env(venv),
        check=True,
    )
    found, where = json.loads(out.stdout)
    assert found == []
    assert Path(where).resolve().is_relative_to(venv.resolve()), where
    assert "site-packages" in where


def test_the_installed_config_is_the_package_data(venv: Path) -> None:
    code = "from wheelset_monitor.config.params import default_config_path as d; print(d())"
    out = subprocess.run(
        [str(venv / "bin" / "python"), "-c", code],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=venv.parent,
        env=_env(venv),
        check=True,
    )
    path = Path(out.stdout.strip())
    assert path.name == "wheelset_060ea.yaml"
    assert path.is_file()
    assert path.resolve().is_relative_to(venv.resolve())


def test_model(venv: Path, tmp_path: Path) -> None:
    js = _run(venv, "model", "--json", cwd=tmp_path)
    assert js.returncode == 0, js.stderr
    assert js.stderr == ""  # no fallback to built-in values: the config was found
    freqs = json.loads(js.stdout)["natural_frequencies_hz"]
    assert freqs[:2] == pytest.approx([89.534, 191.331], abs=0.001)


def test_synth_replay_and_play(venv: Path, tmp_path: Path) -> None:
    bag = tmp_path / "run"
    synth = _run(venv, "synth", "-o", str(bag), "--duration", "6", "--seed", "3", cwd=tmp_path)
    assert synth.returncode == 0, synth.stderr
    assert "warning" not in synth.stderr
    assert (bag / "metadata.yaml").is_file()
    out = tmp_path / "out"
    replay = _run(venv, "replay", str(bag), "-o", str(out), "--quiet", cwd=tmp_path)
    assert replay.returncode == 0, replay.stderr
    assert "Traceback" not in replay.stderr
    report = json.loads((out / "report.json").read_text())
    assert [m["name"] for m in report["modes"]] == ["mode_1", "mode_2"]
    assert report["input"]["samples"] == 12000
    assert report["input"]["rejected"] == 0
    assert (out / "bag" / "metadata.yaml").is_file()
    for plot in ("frf.png", "modes.png", "deflection.png"):  # matplotlib: a declared dependency
        assert (out / plot).read_bytes()[:4] == b"\x89PNG", plot
    # play needs rclpy: without it, one error line, not a traceback.
    play = _run(venv, "play", str(bag), cwd=tmp_path)
    assert play.returncode == 1
    lines = play.stderr.strip().splitlines()
    assert len(lines) == 1, play.stderr
    assert lines[0].startswith("error: play needs the module 'rclpy'")
