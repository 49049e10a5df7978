"""Error classes of wheelset_monitor.

Every error names the parameter, field, topic or file at fault and the value, so that the command
line can print it as one ``error:`` line and a node can log it and go on.
"""

from __future__ import annotations


class WheelsetMonitorError(Exception):
    """Base class of all errors raised on purpose by this package."""


class ParameterError(WheelsetMonitorError, ValueError):
    """A parameter has an invalid value (the message names it and the value)."""


class InputError(WheelsetMonitorError, ValueError):
    """An input sample, message or array is malformed (the message names the field)."""


class BagError(WheelsetMonitorError):
    """A bag cannot be read or written, or lacks what is needed (the message names the file)."""
