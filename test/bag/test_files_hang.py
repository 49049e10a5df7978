"""Files that hang or half-write (issue 20): a FIFO given as a bag (the file itself, the storage
file of a bag directory, its metadata.yaml) is one error naming it in ``replay`` and a failed
row in ``fleet`` (it blocked both in silence); ``baseline -o`` that cannot write its file (a
disk full: the file size limit) leaves the previous file and no partial one; an unreadable
commissioning baseline of an earlier fleet run is one error line, not a traceback. Real
command line, real bags, a real Dask cluster."""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import subprocess
from pathlib import Path

import pytest
from helpers import REPO, assert_clean_error, run_cli, wheelset_monitor_cmd

BAG = REPO / "bags" / "commissioning"


def _fifo_bags(tmp_path: Path) -> dict[str, Path]:
    bare = tmp_path / "bare.mcap"
    os.mkfifo(bare)
    storage = tmp_path / "storage"
    storage.mkdir()
    shutil.copy(BAG / "metadata.yaml", storage)
    os.mkfifo(storage / "commissioning.mcap")
    meta = tmp_path / "meta"
    meta.mkdir()
    shutil.copy(BAG / "commissioning.mcap", meta)
    os.mkfifo(meta / "metadata.yaml")
    return {"bare": bare, "storage": storage, "meta": meta}


@pytest.mark.parametrize(
    ("which", "named"),
    [("bare", "bare.mcap"), ("storage", "commissioning.mcap"), ("meta", "metadata.yaml")],
)
def test_replay_of_a_fifo_is_one_error(which: str, named: str, tmp_path: Path) -> None:
    bag = _fifo_bags(tmp_path)[which]
    proc = run_cli("replay", bag, "-o", tmp_path / "out", "--no-plots", timeout=60)
    assert_clean_error(proc, str(bag), f"{named} is a FIFO")


def test_fleet_with_a_fifo_bag_processes_the_others(tmp_path: Path) -> None:
    bags = _fifo_bags(tmp_path)
    out = tmp_path / "out"
    proc = run_cli("fleet", bags["storage"], bags["meta"], BAG, "-o", out, "--workers", "1",
                   "--no-plots", timeout=180)  # fmt: skip
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    assert "commissioning.mcap is a FIFO" in proc.stdout
    assert "metadata.yaml is a FIFO" in proc.stdout
    assert "1 processed" in proc.stdout


def test_fleet_refuses_an_unreadable_commissioning_baseline(tmp_path: Path) -> None:
    out = tmp_path / "out"
    (out / "baselines").mkdir(parents=True)
    (out / "baselines" / "axle_1.json").write_text("", encoding="utf-8")  # a half write
    proc = run_cli("fleet", BAG, "-o", out, "--commissioning", "1", "--workers", "1",
                   "--no-plots", timeout=180)  # fmt: skip
    assert_clean_error(proc, "axle_1.json", "delete it to commission again")


def _report(path: Path, temp: float, f1: float, f2: float) -> Path:
    modes = [
        {"name": n, "frequency_hz": f, "sigma_hz": s, "temperature_c": temp, "status": "OK",
         "method": "frf"}
        for n, f, s in (("mode_1", f1, 0.02), ("mode_2", f2, 0.03))
    ]  # fmt: skip
    path.write_text(json.dumps({"wheelset": {"id": "060EA-axle-1"}, "modes": modes}))
    return path


def test_baseline_on_a_full_disk_leaves_the_previous_file(tmp_path: Path) -> None:
    reps = [_report(tmp_path / "r0.json", -10.0, 89.9, 192.1),
            _report(tmp_path / "r1.json", 30.0, 89.0, 190.3)]  # fmt: skip
    out = tmp_path / "B.json"
    out.write_text('{"previous": true}\n', encoding="utf-8")

    def full_disk() -> None:  # writes beyond 200 bytes fail (EFBIG) as on a full disk
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (200, 200))

    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run(
        [*wheelset_monitor_cmd(), "baseline", *map(str, reps), "-o", str(out), "--no-plot"],
        capture_output=True, text=True, timeout=60, env=env, check=False,
        preexec_fn=full_disk,
    )  # fmt: skip
    assert_clean_error(proc, str(out), "cannot be written")
    assert out.read_text() == '{"previous": true}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["B.json", "r0.json", "r1.json"]
    out.unlink()
    proc = subprocess.run(
        [*wheelset_monitor_cmd(), "baseline", *map(str, reps), "-o", str(out), "--no-plot"],
        capture_output=True, text=True, timeout=60, env=env, check=False,
        preexec_fn=full_disk,
    )  # fmt: skip
    assert_clean_error(proc, str(out))
    assert not out.exists()  # no 0-byte or partial BASELINE.json
