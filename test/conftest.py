"""Shared test setup: DDS on loopback only, a distinct domain per test process, rclpy contexts."""

from __future__ import annotations

import os

# Before anything imports rclpy: no DDS traffic may leave loopback, and parallel test processes
# must not see each other.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
os.environ.setdefault("MPLBACKEND", "Agg")

from collections.abc import Iterator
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
