"""config/analyzers.yaml (issue 24 item 4): every status name the nodes publish, collected from
real running nodes of two wheelsets over Fast DDS, is matched by exactly one analyzer, that of
its wheelset; and the file ships with the package data.

diagnostic_aggregator is not available as a wheel, so its matching is re-implemented here from
its source, ros/diagnostics (ros2 branch, commit 431926f6), diagnostic_aggregator/src/
generic_analyzer.cpp (``GenericAnalyzer::init`` and ``::match``), analyzer_group.cpp
(``AnalyzerGroup::init``, ``::match``, ``::analyze``) and aggregator.cpp (``diagCallback``):

- the name matched is ``DiagnosticStatus.name`` as received (``StatusItem(status)->getName()``);
- ``regex``: ``std::regex_match``, the whole name (``re.fullmatch``); ``startswith``:
  ``name.find(s) == 0``; ``contains``: ``name.find(s) != npos``; ``find_and_remove_prefix``
  sets ``startswith`` (and the prefixes removed from the output names);
- ``expected`` only adds items to the analyzer (reported "Missing" when absent): in ROS 2 it is
  not copied to the list ``match`` compares (``expected_`` stays empty), and ``name`` is not
  read at all (``name_`` stays empty): neither matches a name. An analyzer with no
  ``startswith``/``contains``/``regex`` then fails ``init`` ("not initialized with any way of
  checking diagnostics") and is not added;
- a group passes a status to every one of its analyzers that matches (all would report it), so
  "exactly one" is counted over the leaf analyzers; an unmatched status goes to "Other".
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml
from helpers import REPO, spin_until

pytest.importorskip("rclpy")

ANALYZERS = REPO / "wheelset_monitor" / "config" / "analyzers.yaml"


@dataclass
class GenericAnalyzer:
    """``diagnostic_aggregator/GenericAnalyzer``: its matching parameters (see the module doc)."""

    breadcrumb: str
    path: str
    startswith: list[str] = field(default_factory=list)
    contains: list[str] = field(default_factory=list)
    regex: list[re.Pattern[str]] = field(default_factory=list)
    expected_items: list[str] = field(default_factory=list)

    @classmethod
    def init(cls, breadcrumb: str, params: Mapping[str, Any]) -> GenericAnalyzer | None:
        """``GenericAnalyzer::init``: None where the aggregator would fail to initialize it."""
        a = cls(breadcrumb, str(params.get("path", breadcrumb)))
        for key, value in params.items():
            if key in ("find_and_remove_prefix", "startswith"):
                a.startswith = list(value)
            elif key == "contains":
                a.contains = list(value)
            elif key == "expected":
                a.expected_items = list(value)  # items only: not matched by name (ROS 2)
            elif key == "regex":
                for r in value:
                    try:
                        a.regex.append(re.compile(r))
                    except re.error:  # "Caught exception, ignoring value"
                        continue
        if not (a.startswith or a.contains or a.regex):  # name_ and expected_ are empty
            return None
        return a

    def match(self, name: str) -> bool:
        """``GenericAnalyzer::match``: regex, expected_ (empty), name_ (empty), startswith,
        contains, in that order."""
        return (
            any(r.fullmatch(name) for r in self.regex)
            or any(name.startswith(s) for s in self.startswith)
            or any(s in name for s in self.contains)
        )


def leaf_analyzers(params: Mapping[str, Any], breadcrumb: str = "") -> Iterator[GenericAnalyzer]:
    """The GenericAnalyzers of an analyzers tree (``AnalyzerGroup`` entries recursed)."""
    for key, entry in params.items():
        if not isinstance(entry, Mapping) or "type" not in entry or "path" not in entry:
            continue
        crumb = f"{breadcrumb}.{key}" if breadcrumb else key
        kind = str(entry["type"])
        if kind.endswith("/AnalyzerGroup"):
            yield from leaf_analyzers(entry.get("analyzers", {}), crumb)
        elif kind.endswith("/GenericAnalyzer"):
            a = GenericAnalyzer.init(crumb, entry)
            assert a is not None, f"{crumb}: the aggregator would not initialize it"
            yield a
        else:
            raise AssertionError(f"{crumb}: analyzer type {kind} not modelled by this test")


def _analyzers() -> list[GenericAnalyzer]:
    doc = yaml.safe_load(ANALYZERS.read_text())
    return list(leaf_analyzers(doc["analyzers"]["ros__parameters"]))


def test_the_matching_model_follows_the_aggregator() -> None:
    """The rules above on their own examples (the model's own check)."""
    a = GenericAnalyzer.init("x", {"path": "X", "startswith": ["/a/"], "regex": ["b.*", "("]})
    assert a is not None
    assert len(a.regex) == 1  # the bad regex ignored
    assert a.match("/a/node: s")
    assert a.match("b_status")
    assert not a.match("ab_status")
    assert not a.match("/a")
    assert not a.match("x/a/node")
    c = GenericAnalyzer.init("c", {"path": "C", "contains": ["/motor"]})
    assert c is not None
    assert c.match("/legs/motor_1: ok")
    assert GenericAnalyzer.init("e", {"path": "E", "expected": ["/a/node: s"]}) is None
    assert GenericAnalyzer.init("n", {"path": "N", "name": ["/a/node: s"]}) is None


def _published_names(ctx: Any, namespaces: list[str]) -> set[str]:
    """The status names on /diagnostics of a deflection and an FRF monitor node per namespace."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from wheelset_monitor.ros.deflection_node import DeflectionNode
    from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode

    fast = [Parameter("diagnostics_period_s", value=0.05)]
    nodes = [
        cls(context=ctx, namespace=ns, parameter_overrides=fast)
        for ns in namespaces
        for cls in (DeflectionNode, FrfMonitorNode)
    ]
    peer = Node("aggregator_model", context=ctx)
    names: set[str] = set()

    def collect(msg: DiagnosticArray) -> None:
        names.update(s.name for s in msg.status)

    peer.create_subscription(DiagnosticArray, "/diagnostics", collect, 100)
    ex = SingleThreadedExecutor(context=ctx)
    for n in [*nodes, peer]:
        ex.add_node(n)
    want = {f"{ns}/deflection: inputs" for ns in namespaces}
    want |= {f"{ns}/frf_monitor: {s}" for ns in namespaces for s in ("mode_1", "mode_2", "inputs")}
    try:
        assert spin_until(ex, lambda: want <= names, 30.0), want - names
    finally:
        ex.shutdown()
        for n in [*nodes, peer]:
            n.destroy_node()
    return {n for n in names if n.startswith(tuple(f"{ns}/" for ns in namespaces))}


def test_each_published_status_is_matched_by_exactly_one_analyzer(ros_context: Any) -> None:
    namespaces = ["/axle_1", "/axle_6"]
    names = _published_names(ros_context, namespaces)
    # Statuses the nodes publish in other states (a baseline with sigmas: ratio; the crack
    # diagnosis, named "<node name>: diagnosis" by the v3 contract), by their names' pattern.
    for ns in namespaces:
        names |= {f"{ns}/frf_monitor: ratio", f"{ns}/frf_monitor: diagnosis"}
    analyzers = _analyzers()
    assert [a.path for a in analyzers] == [f"Axle {k}" for k in range(1, 7)]
    for name in sorted(names):
        hits = [a for a in analyzers if a.match(name)]
        assert len(hits) == 1, (name, [a.path for a in hits])
        wheelset = name.split("/")[1]  # "/axle_6/frf_monitor: mode_1" -> axle_6
        assert hits[0].breadcrumb == wheelset, (name, hits[0].breadcrumb)
    # A namespace with no analyzer goes to "Other"; /axle_10 is not /axle_1's.
    assert not any(a.match("/axle_10/frf_monitor: mode_1") for a in analyzers)
    assert not any(a.match("/frf_monitor: mode_1") for a in analyzers)


def test_the_analyzers_ship_with_the_package_data() -> None:
    """setup.py installs config/*.yaml as package data and under share/<pkg>/config."""
    import wheelset_monitor

    text = (REPO / "setup.py").read_text()
    assert '"config/*.yaml"' in text
    assert 'glob(f"{PACKAGE}/config/*.yaml")' in text
    shipped = Path(wheelset_monitor.__file__).parent / "config"
    assert (shipped / "analyzers.yaml").is_file()
    assert ANALYZERS.resolve() == (shipped / "analyzers.yaml").resolve()
