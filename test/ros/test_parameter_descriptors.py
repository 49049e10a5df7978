"""Parameters declared with descriptors from the schema, through the real parameter services
of another node (issue 24 item 2): ``describe_parameters`` shows each row's description with
its unit, range and read-only flag; ``set_parameters`` outside the range is refused by rclpy
with the reason, inside it is applied to the running pipeline."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from typing import Any

import pytest
from helpers import RUN_NS, spin_until

pytest.importorskip("rclpy")


class Client:
    def __init__(self, ctx: Any, node: Any) -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter_client import AsyncParameterClient

        self.node = node
        self.peer = Node("param_peer", context=ctx, namespace=RUN_NS)
        self.client = AsyncParameterClient(self.peer, node.get_fully_qualified_name())
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(node)
        self.executor.add_node(self.peer)
        assert spin_until(self.executor, self.client.services_are_ready, 20.0)

    def wait(self, fut: Any) -> Any:
        assert spin_until(self.executor, fut.done, 20.0)
        return fut.result()

    def describe(self, names: list[str]) -> dict[str, Any]:
        res = self.wait(self.client.describe_parameters(names))
        return {d.name: d for d in res.descriptors}

    def set(self, name: str, value: Any) -> Any:
        from rclpy.parameter import Parameter

        return self.wait(self.client.set_parameters([Parameter(name, value=value)])).results[0]

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()


@pytest.fixture(params=["frf_monitor", "deflection"])
def client(request: Any, ros_context: Any) -> Iterator[Client]:
    from wheelset_monitor.ros.deflection_node import DeflectionNode
    from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode

    cls = FrfMonitorNode if request.param == "frf_monitor" else DeflectionNode
    c = Client(ros_context, cls(context=ros_context, namespace=RUN_NS))
    try:
        yield c
    finally:
        c.close()


def test_every_parameter_is_described_from_its_schema_row(client: Client) -> None:
    from rcl_interfaces.msg import ParameterType

    from wheelset_monitor.deflection.params import SCHEMA as DEFLECTION
    from wheelset_monitor.monitor.params import SCHEMA as MONITOR
    from wheelset_monitor.ros.parameters import descriptor

    schema = MONITOR if client.node.get_name() == "frf_monitor" else DEFLECTION
    got = client.describe(list(schema.names))
    assert set(got) == set(schema.names)
    for p in schema:
        d, want = got[p.name], descriptor(p)
        assert d.description == want.description, p.name
        assert d.additional_constraints == want.additional_constraints, p.name
        assert d.read_only == p.read_only, p.name
        assert list(d.floating_point_range) == list(want.floating_point_range), p.name
        assert list(d.integer_range) == list(want.integer_range), p.name
        if p.kind == "number" and p.lo > -1e300 and p.hi < 1e300:
            assert d.floating_point_range[0].from_value == p.lo, p.name
            assert d.floating_point_range[0].to_value == p.hi, p.name
        assert d.type != ParameterType.PARAMETER_NOT_SET, p.name
    # What ros2 param describe shows, for three kinds of row.
    ax = got["wheelset.axle_length"]
    assert ax.description == "axle length l [m]"
    assert ax.additional_constraints.startswith("[0.3, 10] (below: shorter than any rail axle")
    assert (ax.floating_point_range[0].from_value, ax.floating_point_range[0].to_value) == (
        0.3,
        10.0,
    )
    depth = got["qos_depth"]
    assert depth.read_only
    assert "a change needs a restart" in depth.additional_constraints
    assert (depth.integer_range[0].from_value, depth.integer_range[0].to_value) == (1, 1_000_000)
    assert got["autostart"].read_only
    assert got["autostart"].type == ParameterType.PARAMETER_BOOL


def test_a_one_sided_range_has_the_largest_double_at_its_open_end(client: Client) -> None:
    d = client.describe(["wheelset.wheel_mass"])["wheelset.wheel_mass"]
    r = d.floating_point_range[0]
    assert (r.from_value, r.to_value) == (0.0, 1e5)  # (0, 1e5]: 0 is refused by the node
    node_name = client.node.get_name()
    name = "monitor.warn_sigma" if node_name == "frf_monitor" else "stale_after_s"
    r = client.describe([name])[name].floating_point_range[0]
    assert r.to_value in (sys.float_info.max, 3600.0)


def test_set_out_of_range_refused_by_rclpy_in_range_applied(client: Client) -> None:
    node = client.node
    res = client.set("wheelset.axle_length", 12.0)
    assert not res.successful
    assert (
        res.reason
        == "Parameter wheelset.axle_length out of range Min: 0.3, Max: 10.0, value: 12.0"
    )
    assert node.get_parameter("wheelset.axle_length").value == 2.11
    res = client.set("wheelset.wheel_mass", 0.0)  # in the closed range, off the open end
    assert not res.successful
    assert "must be > 0" in res.reason
    res = client.set("qos_depth", 10)
    assert not res.successful
    assert "read-only" in res.reason
    res = client.set("wheelset.axle_length", 2.2)
    assert res.successful, res.reason
    assert node.get_parameter("wheelset.axle_length").value == 2.2
    assert node.params.current["wheelset.axle_length"] == 2.2
    if node.get_name() == "frf_monitor":
        res = client.set("monitor.confirm_n", 0)
        assert not res.successful
        assert "out of range. Min: 1, Max: 100, value: 0" in res.reason
        res = client.set("monitor.confirm_k", 3)  # k > n (1): in range, refused by the build
        assert not res.successful
        assert "must be <= monitor.confirm_n (1)" in res.reason
        assert client.set("monitor.confirm_n", 5).successful
        assert client.set("monitor.confirm_k", 3).successful
        det = node.pipeline.params.detector
        assert (det.confirm_k, det.confirm_n) == (3, 5)
    else:
        assert node.pipeline.model.wheelset.axle_length == pytest.approx(2.2)


def test_out_of_range_at_startup_keeps_the_named_error(ros_context: Any) -> None:
    from rclpy.parameter import Parameter

    from wheelset_monitor.errors import ParameterError
    from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode

    with pytest.raises(ParameterError, match=r"parameter wheelset.axle_length: must be <= 10 m"):
        FrfMonitorNode(
            context=ros_context,
            namespace=RUN_NS,
            parameter_overrides=[Parameter("wheelset.axle_length", value=12.0)],
        )
