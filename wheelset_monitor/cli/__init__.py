"""The command line: ``wheelset-monitor VERB`` (top layer: may import every other layer)."""

from .main import main

__all__ = ["main"]
