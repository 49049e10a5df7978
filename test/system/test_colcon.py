"""The package builds with colcon (ament_python) and installs its executables and config."""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from helpers import missing_fixture

if TYPE_CHECKING:
    from rclpy.context import Context

ROOT = Path(__file__).resolve().parents[2]
REPO_SRC = ROOT / "wheelset_monitor"
SOURCES = ["setup.py", "setup.cfg", "package.xml", "resource", "wheelset_monitor"]
EXECUTABLES = ["wheelset-monitor", "deflection_node", "frf_monitor_node"]


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    for module, dist in (("colcon_core", "colcon-core"), ("colcon_ros", "colcon-ros")):
        if importlib.util.find_spec(module) is None:
            missing_fixture(f"{dist} is not installed")
    ws = tmp_path_factory.mktemp("colcon_ws")
    pkg = ws / "src" / "wheelset_monitor"
    pkg.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in SOURCES:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, pkg / name, ignore=ignore)
        else:
            shutil.copy2(src, pkg / name)
    bindir = str(Path(sys.executable).parent)
    env = dict(os.environ, PATH=bindir + os.pathsep + os.environ.get("PATH", ""))
    env.pop("PYTHONPATH", None)
    proc = subprocess.run(
        [sys.executable, "-m", "colcon", "build", "--base-paths", "src"],
        cwd=ws,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return ws / "install" / "wheelset_monitor"


def test_executables_installed(colcon_install: Path) -> None:
    libdir = colcon_install / "lib" / "wheelset_monitor"
    for name in EXECUTABLES:
        exe = libdir / name
        assert exe.is_file(), f"{exe} missing; have {sorted(p.name for p in libdir.iterdir())}"
        assert os.access(exe, os.X_OK)


def test_config_and_package_index_installed(colcon_install: Path) -> None:
    share = colcon_install / "share" / "wheelset_monitor"
    config = share / "config" / "wheelset_060ea.yaml"
    assert config.is_file()
    assert config.read_text(encoding="utf-8") == (
        ROOT / "wheelset_monitor" / "config" / "wheelset_060ea.yaml"
    ).read_text(encoding="utf-8")
    assert (share / "package.xml").is_file()
    index = colcon_install / "share" / "ament_index" / "resource_index" / "packages"
    assert (index / "wheelset_monitor").is_file()


def test_installed_cli_runs_from_the_install_space(colcon_install: Path) -> None:
    # The installed script, with the install space first on the path (as `source setup.bash`
    # would do), imports the installed package and finds the installed config via ament_index.
    site = next((colcon_install / "lib").glob("python3*/site-packages"))
    env = dict(
        os.environ,
        PYTHONPATH=str(site),
        AMENT_PREFIX_PATH=str(colcon_install),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
    )
    exe = colcon_install / "lib" / "wheelset_monitor" / "wheelset-monitor"
    proc = subprocess.run(
        [str(exe), "model", "--json"], env=env, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    rep = json.loads(proc.stdout)
    assert [round(f, 2) for f in rep["natural_frequencies_hz"]] == [89.53, 191.33]
    probe = (
        "import wheelset_monitor, wheelset_monitor.config.params as p; "
        "print(wheelset_monitor.__file__); print(p.default_config_path())"
    )
    proc = subprocess.run(
        [sys.executable, "-c", probe],
        env=env,
        cwd=colcon_install,
        capture_output=True,
        text=True,
        timeout=60,
    )
    module_file, config = proc.stdout.split()
    assert Path(module_file).is_relative_to(colcon_install)
    assert Path(config) == colcon_install / "share" / "wheelset_monitor" / "config" / (
        "wheelset_060ea.yaml"
    )


@pytest.mark.parametrize(
    ("exe", "topic"),
    [("deflection_node", "deflection/batch"), ("frf_monitor_node", "frf/estimate")],
)
def test_installed_node_executables_start(
    colcon_install: Path, ros_context: Context, exe: str, topic: str
) -> None:
    # The installed node, from the install space, joins the graph in this run's namespace and
    # stops cleanly on SIGINT.
    import signal

    from helpers import RUN_NS, spin_until
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    site = next((colcon_install / "lib").glob("python3*/site-packages"))
    env = dict(
        os.environ,
        PYTHONPATH=str(site),
        AMENT_PREFIX_PATH=str(colcon_install),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
    )
    path = colcon_install / "lib" / "wheelset_monitor" / exe
    proc = subprocess.Popen(
        [str(path), "--ros-args", "-r", f"__ns:={RUN_NS}"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    node = Node("colcon_probe", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    try:
        want = f"{RUN_NS}/{topic}"
        up = spin_until(ex, lambda: node.count_publishers(want) == 1, 60.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        node.destroy_node()
    assert up, err
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    # The installed package, not the source tree, ran (PYTHONPATH is the install space only).
    assert str(REPO_SRC) not in out + err
