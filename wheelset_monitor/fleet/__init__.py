"""Fleet analysis: every bag x wheelset namespace on a Dask cluster into one table, trend plots
and a summary (``wheelset-monitor fleet``). Above :mod:`..bag` in the layers; no rclpy."""

from .run import FleetError, FleetOptions, FleetResult, run_fleet
from .table import COLUMNS, read_parquet

__all__ = ["COLUMNS", "FleetError", "FleetOptions", "FleetResult", "read_parquet", "run_fleet"]
