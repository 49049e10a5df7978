"""``wheelset-monitor synth --speed V``: the turning wheelset and the vehicle/twist topic."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml
from rosbags.highlevel import AnyReader

from wheelset_monitor import cli


def test_speed_writes_twist_and_the_whirls(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "s80"
    argv = ["synth", "-o", str(bag), "--speed", "22.5", "--duration", "3", "--namespace", "ax"]
    assert cli.main(argv) == 0
    assert "at speed" in capsys.readouterr().err
    with AnyReader([bag]) as reader:
        con = [c for c in reader.connections if c.topic == "/ax/vehicle/twist"]
        assert len(con) == 1
        assert con[0].msgtype == "geometry_msgs/msg/TwistStamped"
        msgs: list[Any] = [
            reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(con)
        ]
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    custom = json.loads(doc["custom_data"]["wheelset_monitor.synth"])
    assert len(msgs) == 30  # 10 Hz over 3 s
    assert {m.twist.linear.x for m in msgs} == {22.5}
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs]
    assert stamps[0] == pytest.approx(100.0)
    assert stamps[1] - stamps[0] == pytest.approx(0.1)
    b, f = custom["whirl_hz"][0]
    assert b < custom["natural_frequencies_hz"][0] < f
    assert custom["speed_mps"] == 22.5


def test_no_speed_no_twist(tmp_path: Path) -> None:
    bag = tmp_path / "rest"
    assert cli.main(["synth", "-o", str(bag), "--duration", "1"]) == 0
    with AnyReader([bag]) as reader:
        assert not [c for c in reader.connections if c.topic.endswith("vehicle/twist")]


def test_bad_speed_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["synth", "-o", str(tmp_path / "x"), "--speed", "-1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("error: --speed")
