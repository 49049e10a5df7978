"""Smaller things a user trips on (issue 20, item 9), each on the real command line: bare
``.mcap`` / ``.db3`` output of ``synth`` (it wrote ``x.mcap/x.mcap.mcap``), ``--compress`` with
sqlite3 refused (it did nothing), ``replay --overwrite``, ``info BAG``, the option the user typed
in synth's errors (not ``simulation.duration_s``, no traceback for ``--seed -1``), a namespace
without its leading slash, ``run``'s shared ``wheelset.id`` said, ``model --plot`` saying what
it does, the Campbell diagram in the option's m/s, Dask's port warning kept off stderr, and the
docs that disagreed with the program."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any, cast

import pytest
from helpers import REPO, assert_clean_error, console_script, run_cli, wheelset_monitor_cmd

BAGS = REPO / "bags"


@pytest.mark.parametrize(("name", "storage"), [("x.mcap", "mcap"), ("y.db3", "sqlite3")])
def test_synth_writes_a_bare_storage_file(name: str, storage: str, tmp_path: Path) -> None:
    out = tmp_path / name
    proc = run_cli("synth", "-o", out, "--duration", "2", "--namespace", "axle_1")
    assert proc.returncode == 0, proc.stderr
    assert out.is_file()  # one file, not out/out.mcap
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]
    info = json.loads(run_cli("info", out, "--json").stdout)
    assert info["storage"] == storage
    assert info["axles"][0]["namespace"] == "/axle_1"


def test_synth_refuses_what_it_would_not_do(tmp_path: Path) -> None:
    proc = run_cli("synth", "-o", tmp_path / "b", "--duration", "1", "--compress")
    assert_clean_error(proc, "--compress", "--storage mcap")
    proc = run_cli("synth", "-o", tmp_path / "b.mcap", "--storage", "sqlite3", "--duration", "1")
    assert_clean_error(proc, "b.mcap", "sqlite3")
    assert not any(tmp_path.iterdir())
    proc = run_cli("synth", "-o", tmp_path / "c", "--duration", "1", "--compress",
                   "--storage", "mcap")  # fmt: skip
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (["--duration", "-1"], "--duration -1: must be > 0"),
        (["--rate", "0"], "--rate 0: must be > 0"),
        (["--force-band", "5:1"], "--force-band 5:1: need 0 < lo < hi < --rate / 2"),
        (["--force-correlation", "2"], "--force-correlation 2: must be in [0, 1]"),
        (["--seed", "-1"], "--seed -1: expected an integer"),
    ],
)
def test_synth_errors_name_the_option_typed(args: list[str], line: str, tmp_path: Path) -> None:
    proc = run_cli("synth", "-o", tmp_path / "b", *args)
    err = assert_clean_error(proc, line)
    assert "simulation." not in err
    assert "(5.0, 1.0)" not in err


def test_replay_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert run_cli("replay", BAGS / "commissioning", "-o", out, "--no-plots").returncode == 0
    proc = run_cli("replay", BAGS / "shifted", "-o", out, "--no-plots")
    assert_clean_error(proc, "exists already", "--overwrite")
    # A failing rerun keeps the earlier outputs.
    proc = run_cli("replay", BAGS / "shifted", "-o", out, "--no-plots", "--overwrite",
                   "--set", "monitor.warn_sigma=-1")  # fmt: skip
    assert_clean_error(proc, "monitor.warn_sigma")
    assert (out / "bag" / "metadata.yaml").is_file()
    assert "commissioning" in json.loads((out / "report.json").read_text())["provenance"]["bag"]
    proc = run_cli("replay", BAGS / "shifted", "-o", out, "--no-plots", "--overwrite")
    assert proc.returncode == 0, proc.stderr
    assert "shifted" in json.loads((out / "report.json").read_text())["provenance"]["bag"]
    assert sorted(p.name for p in out.iterdir()) == ["bag", "report.json"]


def test_info_lists_what_a_bag_holds(tmp_path: Path) -> None:
    proc = run_cli("info", BAGS / "commissioning")
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    assert "(mcap): 720 messages" in text
    assert re.search(
        r"/axle_1/contact_force/batch +std_msgs/msg/Float64MultiArray +360 msgs", text
    )
    assert "axle /axle_1: forces batch, accelerations batch (method frf)" in text
    bag = tmp_path / "oo"
    assert run_cli("synth", "-o", bag, "--duration", "2", "--no-forces", "--speed", "20",
                   "--namespace", "loco/axle_2").returncode == 0  # fmt: skip
    info = json.loads(run_cli("info", bag, "--json").stdout)
    (axle,) = info["axles"]
    assert axle["namespace"] == "/loco/axle_2"
    assert axle["method"] == "output_only"
    assert axle["conditions"] == {"speed": "/loco/axle_2/vehicle/twist"}
    assert info["duration_s"] == 1.9995
    assert_clean_error(run_cli("info", tmp_path / "none"), "no such file")


def test_node_namespace_without_its_leading_slash() -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.run(
        [*console_script("deflection_node", "wheelset_monitor.ros.deflection_node"),
         "--ros-args", "-r", "__ns:=axle_1"],
        capture_output=True, text=True, timeout=60, env=env, check=False,
    )  # fmt: skip
    line = assert_clean_error(proc, "'axle_1'", "__ns:=/axle_1")
    assert "lexeme" not in line


def test_run_says_when_wheelsets_share_an_id() -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    ns = f"/share_{os.getpid()}"
    proc = subprocess.Popen(
        [*wheelset_monitor_cmd(), "run", "--namespace", f"{ns}_a", "--namespace", f"{ns}_b",
         "--namespace", f"{ns}_c", "--wheelset-id", f"{ns}_c=C"],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env,
    )  # fmt: skip
    bound = threading.Timer(90.0, proc.send_signal, (signal.SIGINT,))  # no warning: it ends
    bound.start()
    try:
        assert proc.stderr is not None
        line = ""
        for line in proc.stderr:  # ends with the process (at the latest the bound's SIGINT)
            if line.startswith(("warning:", "error:")):
                break
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0
    finally:
        bound.cancel()
        if proc.poll() is None:
            proc.kill()
    assert line.startswith("warning: wheelset.id shared"), line
    assert f"{ns}_a, {ns}_b all have '060EA-axle-1'" in line
    assert f"{ns}_c" not in line.split(";")[0]
    assert "--wheelset-id" in line


def test_model_plot_says_what_it_does_and_campbell_is_in_m_per_s(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from matplotlib.figure import Figure

    from wheelset_monitor.cli.main import main

    seen: list[tuple[str, float, float]] = []
    save = Figure.savefig

    def spy(fig: Figure, *args: Any, **kw: Any) -> Any:  # the real figure, saved as before
        ax = fig.axes[0]
        seen.append((ax.get_xlabel(), *ax.get_xlim()))
        return save(fig, *args, **kw)

    monkeypatch.setattr(Figure, "savefig", spy)
    assert main(["model", "--campbell", "40", "--plot", str(tmp_path / "c.png")]) == 0
    label, _lo, hi = seen[-1]
    assert label == "vehicle speed [m/s]"
    assert hi < 50.0  # 40 m/s, not 144 km/h
    capsys.readouterr()
    proc = run_cli("model", "--plot", tmp_path / "r.png", timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "receptance figures" in proc.stderr
    assert "FE reference" in proc.stderr


def test_fleet_keeps_dasks_port_warning_off_stderr(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        with contextlib.suppress(OSError):  # taken already: the same situation
            s.bind(("127.0.0.1", 8787))  # Dask's dashboard port, taken
        s.listen()
        proc = run_cli("fleet", BAGS / "commissioning", "-o", tmp_path / "f", "--workers", "1",
                       "--no-plots", timeout=180)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""


def test_docs_agree_with_the_program() -> None:
    from wheelset_monitor.cli.main import build_parser

    iface = (REPO / "docs" / "interface.md").read_text(encoding="utf-8")
    synth_table = iface.split("### `wheelset-monitor synth -o BAG`")[1].split("### ")[0]
    parser = build_parser("synth")
    sub = next(a for a in parser._actions if a.dest == "verb")
    choices = cast(dict[str, argparse.ArgumentParser], sub.choices)
    for action in choices["synth"]._actions:
        names = [o for o in action.option_strings if o not in ("-h", "--help")]
        if names:
            assert any(f"`{o}" in synth_table for o in names), f"synth table lacks {names}"
    fleet = (REPO / "docs" / "fleet.md").read_text(encoding="utf-8")
    assert "The options of `replay`" not in fleet  # fleet has no --topic, --namespace ...
    assert "at about 4x real time" not in (REPO / "docs" / "bags.md").read_text(encoding="utf-8")
    assert "about 30 s to create" not in (REPO / "docs" / "development.md").read_text()
    # Every doc a source file cites is in the repository.
    for py in (REPO / "wheelset_monitor").rglob("*.py"):
        text = py.read_text(encoding="utf-8")
        for name in re.findall(r"(?:docs/|as in |see |in )([a-z][a-z_-]*\.md)\b", text):
            if name != "summary.md":  # the fleet's output file
                assert (REPO / "docs" / name).is_file(), (py, name)
    assert sys.executable
