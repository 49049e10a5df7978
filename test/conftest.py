"""Shared test setup: DDS on loopback only, a ROS domain of this run's own, rclpy contexts.

The domain: ``ROS_DOMAIN_ID`` when the user set it (never overridden); otherwise a free one in
0-101 (the range the ROS 2 documentation calls safe on Linux: higher IDs reach into the ephemeral
port range), claimed with an exclusive ``flock`` on a per-domain file held for the life of this
process, so that concurrent test runs (and pytest-xdist workers) on this machine never share one.
Nodes of the harnesses also run in a namespace unique to the process (``helpers.RUN_NS``), so
that a run on the same domain (a user's fixed ``ROS_DOMAIN_ID``) cannot feed another's nodes.
"""

from __future__ import annotations

import os
import signal
import sys

# Before anything imports rclpy: no DDS traffic may leave loopback.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")

sys.path.insert(0, os.path.dirname(__file__))
from helpers import claim_ros_domain

os.environ["ROS_DOMAIN_ID"] = str(claim_ros_domain())

# The tests stop the nodes, play and the other processes they start with SIGINT, as a user's
# Ctrl-C does. A process started with SIGINT ignored (a background job of a non-interactive
# shell: `make test &`, `nohup`) hands that on to its children, which then cannot be stopped
# that way (Python and rclpy keep an inherited SIG_IGN): give the suite's children the default.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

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
