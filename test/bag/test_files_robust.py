"""Issue 9, item 4: corrupt bags, a full disk, unrepresentable stamps and killed runs.

Each ends in one ``error:`` line naming the file (exit 1, no traceback), and outputs are written
under a temporary name and moved into place at the end, so a killed or failed run leaves nothing
that blocks the next.
"""

from __future__ import annotations

import contextlib
import os
import random
import resource
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from helpers import REPO, assert_clean_error, run_cli

from wheelset_monitor.bag.io import BagReader, BagWriter, msg_type
from wheelset_monitor.errors import BagError


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("bags")
    out = {"sqlite3": d / "q", "mcap": d / "m"}
    for storage, path in out.items():
        proc = run_cli("synth", "-o", path, "--duration", "3", "--storage", storage)
        assert proc.returncode == 0, proc.stderr
    return out


def _leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir())


@pytest.mark.parametrize("start", ["1e300", "2147483647", "-1", "nan"])
def test_synth_unrepresentable_start_time(tmp_path: Path, start: str) -> None:
    proc = run_cli("synth", "-o", tmp_path / "b", "--duration", "2", f"--start-time={start}")
    assert_clean_error(proc, "--start-time", "2147483647 s")
    assert _leftovers(tmp_path) == []


def test_writer_creates_parents_and_leaves_only_the_bag(tmp_path: Path) -> None:
    path = tmp_path / "a" / "b" / "bag"
    with BagWriter(path, "mcap") as w:
        stamp = msg_type("builtin_interfaces/msg/Time")(sec=1, nanosec=0)
        w.write("/h", 5, msg_type("std_msgs/msg/Header")(stamp=stamp, frame_id="x"))
    assert _leftovers(path.parent) == ["bag"]
    with BagReader(path) as r:
        assert r.message_count == 1


def test_writer_refuses_unrepresentable_values(tmp_path: Path) -> None:
    """A stamp at 2^31 s (CDR int32) or a log time past 2^63 ns (SQLite INTEGER): BagError."""
    header = msg_type("std_msgs/msg/Header")
    stamp = msg_type("builtin_interfaces/msg/Time")
    for storage, msg, t_ns in (
        ("sqlite3", header(stamp=stamp(sec=2**31, nanosec=0), frame_id=""), 0),
        ("mcap", header(stamp=stamp(sec=1, nanosec=0), frame_id=""), 2**64),
        ("sqlite3", header(stamp=stamp(sec=1, nanosec=0), frame_id=""), 2**63),
    ):
        path = tmp_path / f"out_{storage}_{t_ns}"
        with pytest.raises(BagError, match=str(path)), BagWriter(path, storage) as w:
            w.write("/h", t_ns, msg)
        assert not path.exists()
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_corrupt_bags_give_one_error_line(
    tmp_path: Path, bags: dict[str, Path], storage: str
) -> None:
    """16 flipped bits in the mcap file, 4 KiB of random bytes in the db3: exit 0 with what
    could be read, or one error line naming the bag; never a traceback. The output bag is
    written as sqlite3 (its log times are int64: a corrupt uint64 log time must not overflow)."""
    src = bags[storage]
    outcomes = set()
    for seed in range(3):
        rng = random.Random(seed)
        bag = tmp_path / f"c{seed}"
        shutil.copytree(src, bag)
        (f,) = [p for p in bag.iterdir() if p.suffix in (".mcap", ".db3")]
        data = bytearray(f.read_bytes())
        if storage == "mcap":
            for _ in range(16):
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        else:
            off = rng.randrange(len(data) - 4096)
            data[off : off + 4096] = rng.randbytes(4096)
        f.write_bytes(bytes(data))
        out = tmp_path / f"o{seed}"
        proc = run_cli("replay", bag, "-o", out, "--no-plots", "--storage", "sqlite3")
        assert "Traceback" not in proc.stderr, proc.stderr
        if proc.returncode == 0:
            with BagReader(out / "bag") as r:  # a complete bag with its metadata
                assert r.message_count > 0
        else:
            assert_clean_error(proc, str(bag))
            assert not (out / "bag").exists()
        outcomes.add(proc.returncode)
    assert outcomes <= {0, 1}


@contextlib.contextmanager
def _tiny_filesystem(tmp_path: Path) -> Iterator[tuple[Path, dict[str, object]]]:
    """A 256 KiB tmpfs when we may mount one (root), else a 256 KiB file-size limit on the
    child process (the same ENOSPC/EFBIG path through sqlite3: "database or disk is full")."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    mounted = False
    if os.geteuid() == 0 and shutil.which("mount"):
        mounted = (
            subprocess.run(
                ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)],
                capture_output=True,
                check=False,
            ).returncode
            == 0
        )

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (256 * 1024, 256 * 1024))

    try:
        yield mnt, ({} if mounted else {"preexec_fn": limit})
    finally:
        if mounted:
            subprocess.run(["umount", str(mnt)], check=False)


def _cli(*args: str | Path, **kw: object) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    cmd = [sys.executable, "-m", "wheelset_monitor", *map(str, args)]
    return subprocess.run(  # type: ignore[call-overload,no-any-return]
        cmd, capture_output=True, text=True, env=env, timeout=300, check=False, **kw
    )


def test_full_disk(tmp_path: Path, bags: dict[str, Path]) -> None:
    """replay and synth onto a full filesystem: one error line naming the output, nothing left
    at the output's name (a run on a disk with space afterwards is not refused)."""
    with _tiny_filesystem(tmp_path) as (mnt, kw):
        proc = _cli("replay", bags["sqlite3"], "-o", mnt / "out", "--no-plots", **kw)
        assert_clean_error(proc, str(mnt / "out"))
        assert not (mnt / "out" / "bag").exists()
        assert not [p for p in (mnt / "out").iterdir() if p.name.startswith(".bag")]
        proc = _cli("synth", "-o", mnt / "s", "--duration", "3", **kw)
        assert_clean_error(proc, str(mnt / "s"))
        assert _leftovers(mnt) == ["out"]


def test_killed_replay_does_not_block_the_next(tmp_path: Path) -> None:
    """kill -9 in the middle of a replay: nothing at out/bag; the rerun into the same directory
    succeeds and its mcap bag (with metadata) reads back."""
    bag = tmp_path / "long"
    assert run_cli("synth", "-o", bag, "--duration", "30", "--storage", "mcap").returncode == 0
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    cmd = [sys.executable, "-m", "wheelset_monitor", "replay", str(bag), "-o", str(out)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not (out.is_dir() and [p for p in out.iterdir() if p.name.startswith(".bag")]):
            assert proc.poll() is None, "the replay ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.05)  # polling a file system condition with a bound
    finally:
        proc.kill()
        proc.wait()
    assert not (out / "bag").exists()
    again = run_cli("replay", bag, "-o", out, "--no-plots")
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in out.iterdir()) == ["bag", "report.json"]  # leftovers removed
    with BagReader(out / "bag") as r:
        assert r.storage == "mcap"
        assert r.message_count > 0
