"""The offline path works with ROS absent: rclpy and the ROS message packages blocked.

In a subprocess, a meta-path finder makes every import of rclpy, the ROS interface packages and
ament_index_python fail as on a machine without ROS (``ModuleNotFoundError``). Then every module
of ``config``, ``model``, ``signals``, ``deflection``, ``monitor``, ``bag``, ``health`` and
``diagnosis`` (found by walking the packages, so new modules are covered too), ``cli.main``
and ``cli.model`` are imported, and ``model``, ``synth`` (a short synthetic bag) and
``replay`` of that bag run through ``cli.main.main``. A failure prints the import chain that
reached a blocked module.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

BLOCKED = (
    "rclpy",
    "rcl_interfaces",
    "builtin_interfaces",
    "std_msgs",
    "sensor_msgs",
    "geometry_msgs",
    "diagnostic_msgs",
    "rosgraph_msgs",
    "rosidl_runtime_py",
    "rosidl_parser",
    "rpyutils",
    "ament_index_python",
)

OFFLINE = ("config", "model", "signals", "deflection", "monitor", "bag", "health", "diagnosis")

SCRIPT = textwrap.dedent(
    """
    import importlib, importlib.abc, json, pkgutil, sys, traceback

    BLOCKED = set(sys.argv[1].split(","))
    OFFLINE = sys.argv[2].split(",")
    work = sys.argv[3]

    attempts = []  # each blocked import: the module and the package's frames that asked

    class NoRos(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                chain = [
                    f"{f.filename.split('wheelset_monitor/')[-1]}:{f.lineno}: {f.line}"
                    for f in traceback.extract_stack()
                    if "wheelset_monitor/" in f.filename
                ]
                attempts.append({"module": name, "chain": chain})
                raise ModuleNotFoundError(f"No module named {name!r} (blocked)", name=name)
            return None

    sys.meta_path.insert(0, NoRos())
    steps = {}

    def step(name, fn):
        try:
            steps[name] = {"ok": True, "value": fn()}
        except BaseException:
            steps[name] = {"ok": False, "error": traceback.format_exc()}

    def rclpy_blocked():
        try:
            import rclpy  # noqa: F401
        except ModuleNotFoundError:
            return True
        return False

    step("rclpy is blocked", rclpy_blocked)
    attempts.clear()
    import wheelset_monitor

    modules = ["wheelset_monitor.cli.main", "wheelset_monitor.cli.model"]
    for sub in OFFLINE:
        pkg = importlib.import_module(f"wheelset_monitor.{sub}")
        modules.append(pkg.__name__)
        modules += [m.name for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + ".")]
    for name in modules:
        step(f"import {name}", lambda name=name: importlib.import_module(name) and None)

    from wheelset_monitor.cli.main import main

    bag, out = f"{work}/run", f"{work}/out"
    step("model --json", lambda: main(["model", "--json"]))
    step("synth", lambda: main(["synth", "-o", bag, "--duration", "6", "--seed", "5"]))
    step("replay", lambda: main(["replay", bag, "-o", out, "--quiet", "--no-plots"]))
    loaded = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)
    sys.stdout.flush()
    print("RESULT " + json.dumps({"steps": steps, "loaded": loaded, "attempts": attempts}))
    """
)


def test_offline_path_imports_and_runs_without_ros(tmp_path: Path) -> None:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    env["MPLBACKEND"] = "Agg"
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, ",".join(BLOCKED), ",".join(OFFLINE), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
        env=env,
        check=False,
    )
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    assert proc.returncode == 0, f"stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    assert lines, f"stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    result = json.loads(lines[-1][len("RESULT ") :])
    # Blocked imports the package tried (a guarded optional one is fine; the chains explain
    # any failure below).
    chains = "\n".join(
        f"{a['module']} <- " + " <- ".join(reversed(a["chain"])) for a in result["attempts"]
    )
    steps = result["steps"]
    assert steps["rclpy is blocked"] == {"ok": True, "value": True}
    imported = [name for name in steps if name.startswith("import ")]
    assert len(imported) >= 20, imported  # the walk found the modules
    failed = {name: s["error"] for name, s in steps.items() if not s["ok"]}
    assert not failed, "\n".join(f"--- {name}\n{err}" for name, err in failed.items()) + chains
    for verb in ("model --json", "synth", "replay"):
        assert steps[verb]["value"] == 0, (
            f"{verb} exited {steps[verb]['value']}:\n{proc.stderr}\nblocked imports:\n{chains}"
        )
    assert result["loaded"] == []
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["input"]["samples"] == 12000
    # 6 s of data is less than tracker.min_averages needs (16 s): no verdict, so never OK.
    statuses = [m["status"] for m in report["modes"]]
    assert statuses == ["STALE", "STALE"], report["modes"]
    assert report["status"] == "STALE", f"report status {report['status']} with modes {statuses}"
    assert (tmp_path / "out" / "bag" / "metadata.yaml").is_file()
