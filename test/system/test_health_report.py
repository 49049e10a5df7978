"""report.html in a real headless Chromium (Debian's ``chromium``): it renders offline, the
table of axles is there sorted by advisory, an axle's chart SVG is there, and a screenshot is
taken. Without chromium the test skips for a developer and FAILS under CI (``make test``
installs it when missing)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from helpers import in_ci, run_cli

from wheelset_monitor.health.simulate import simulate_fleet, write_csv

ORDER = ("URGENT", "INSPECT", "WATCH", "NONE")


def _chromium() -> str:
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    reason = "chromium not installed (apt-get install chromium; make test installs it)"
    if in_ci():
        pytest.fail(f"{reason}: under CI a missing browser is a failure, not a skip")
    pytest.skip(reason)


def _browser(exe: str, profile: Path, *args: str) -> subprocess.CompletedProcess[str]:
    cmd = [
        exe, "--headless", "--disable-gpu", "--no-first-run", "--disable-extensions",
        "--disable-background-networking", "--disable-sync", "--disable-dev-shm-usage",
        f"--user-data-dir={profile}", "--host-resolver-rules=MAP * ~NOTFOUND",
        "--proxy-server=127.0.0.1:9", *args,
    ]  # fmt: skip
    if os.geteuid() == 0:
        cmd.insert(1, "--no-sandbox")  # root (CI containers): Chromium refuses its sandbox
    env = dict(os.environ, HOME=str(profile))
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env, check=False)


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, object]]:
    tmp = tmp_path_factory.mktemp("report")
    series, _ = simulate_fleet(n_axles=8, days=240, seed=52, crack_fraction=0.5)
    write_csv(tmp / "history.csv", series)
    proc = run_cli("health", tmp / "history.csv", "-o", tmp / "out", "--html")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp / "out" / "advisories.json").read_text())
    return tmp / "out" / "report.html", doc


def test_report_is_self_contained(report: tuple[Path, dict[str, object]]) -> None:
    text = report[0].read_text(encoding="utf-8")
    assert "<script" not in text
    assert not re.search(r"""(src|href)\s*=\s*["'](?!#)""", text)  # only in-page links
    assert "http" not in text
    assert "url(" not in text
    assert "@import" not in text


def test_report_renders_in_chromium(report: tuple[Path, dict[str, object]],
                                    tmp_path: Path) -> None:  # fmt: skip
    exe = _chromium()
    html_path, doc = report
    proc = _browser(exe, tmp_path / "profile", "--dump-dom", html_path.as_uri())
    assert proc.returncode == 0, proc.stderr[-2000:]
    dom = proc.stdout
    axles = doc["axles"]
    assert isinstance(axles, list)
    # the table: one row per axle, in the advisories' order (worst first)
    rows = re.findall(r'<tr class="axle-row" data-advisory="(\w+)">\s*<td><a href="#([^"]+)">'
                      r"([^<]+)</a>", dom)  # fmt: skip
    assert [r[2] for r in rows] == [a["axle"] for a in axles]
    levels = [ORDER.index(r[0]) for r in rows]
    assert levels == sorted(levels)
    assert any(r[0] != "NONE" for r in rows), "the simulated cracks raised nothing"
    # each axle's section with a chart per mode, as rendered SVG elements
    first = rows[0][1]
    section = dom.split(f'id="{first}"', 1)[1].split("</section>", 1)[0]
    assert section.count("<svg") == 2
    assert 'aria-label="mode_1 trend"' in section
    assert "<polygon" in section  # the baseline band
    assert "ERROR floor" in section
    assert dom.count("<svg") == 2 * len(axles)


def test_report_screenshot(report: tuple[Path, dict[str, object]], tmp_path: Path) -> None:
    exe = _chromium()
    shot = tmp_path / "report.png"
    proc = _browser(exe, tmp_path / "profile", f"--screenshot={shot}", "--hide-scrollbars",
                    "--window-size=1300,1600", report[0].as_uri())  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = shot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert (width, height) == (1300, 1600)
    assert len(data) > 50_000  # a page with tables and charts, not a blank one
