"""Entry points of the node scripts, and SIGINT/SIGTERM held while a process starts.

A node process starts threads long before it spins: numpy's and scipy's BLAS pools at import,
then the middleware's. A SIGINT or SIGTERM that reaches one of them while the node is being
built runs rclpy's handler there, which shuts the context down under the publisher or the
executor being created (an RCLError: "error: cannot create the node ... context is invalid",
exit 1; or a traceback from a half-built executor's ``__del__``). So the entry points block
both signals first, before any import that starts a thread (threads inherit the mask), and
the process unblocks them in its main thread just before it spins: a signal that came during
start-up is delivered there and stops the process as it stops a running one (exit 0).

No rclpy, numpy or package imports at module level: this module is what the console scripts
import first. The signal mask itself: :mod:`.sigmask` (imported by the runner too, so that the
nodes' modules never import this one back).
"""

from __future__ import annotations

from .sigmask import hold_signals, release_signals, signals_held

__all__ = [
    "deflection_node",
    "frf_monitor_node",
    "hold_signals",
    "release_signals",
    "signals_held",
]


def deflection_node() -> int:
    """Console script ``deflection_node``."""
    hold_signals()
    from .deflection_node import main

    return main()


def frf_monitor_node() -> int:
    """Console script ``frf_monitor_node``."""
    hold_signals()
    from .frf_monitor_node import main

    return main()
