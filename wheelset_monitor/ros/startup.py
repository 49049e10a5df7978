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
    try:
        from .deflection_node import main
    except ModuleNotFoundError as err:
        return _without_ros("deflection_node", err)
    return main()


def frf_monitor_node() -> int:
    """Console script ``frf_monitor_node``."""
    hold_signals()
    try:
        from .frf_monitor_node import main
    except ModuleNotFoundError as err:
        return _without_ros("frf_monitor_node", err)
    return main()


def _without_ros(script: str, err: ModuleNotFoundError) -> int:
    """One ``error:`` line when ROS 2 (rclpy, the message packages) is not there: a plain
    ``pip install .`` installs the scripts but not ROS. Any other missing module is raised."""
    import sys

    from ..cli.main import ROS_MODULES

    missing = (err.name or "").split(".")[0]
    if missing not in ROS_MODULES:
        raise err
    print(
        f"error: {script} needs ROS 2 (the module {missing!r} is not installed): source ROS 2 "
        "Jazzy's setup.bash, or pip install 'wheelset_monitor[ros]'",
        file=sys.stderr,
    )
    return 1
