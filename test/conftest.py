"""Shared test setup: DDS on loopback only, a distinct domain per test process, rclpy contexts."""

from __future__ import annotations

import os

# Before anything imports rclpy: no DDS traffic may leave loopback, and parallel test processes
# must not see each other.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
os.environ.setdefault("MPLBACKEND", "Agg")

from collections.abc import Callable, Iterator
from typing import Any

import pytest


@pytest.fixture
def ros_context() -> Iterator[Any]:
    """A fresh rclpy Context, initialised, shut down after the test."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def spin_until(
    executor: Any, condition: Callable[[], bool], timeout_s: float = 10.0, step_s: float = 0.01
) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout_s`` wall seconds pass."""
    import time

    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=step_s)
    return True
