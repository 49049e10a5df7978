"""wheelset_monitor: bending vibration of railway driving wheelsets, modelled and monitored.

The numerical core (``params``, ``beam``, ``model``, ``fe``, ``integrator``, ``frf``, ``tracker``)
imports neither rclpy nor rosbags; ``nodes`` and ``bag`` are thin adapters around it.
"""

__version__ = "0.1.0"
