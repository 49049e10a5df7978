"""Health over time (ISO 13374's health assessment, prognosis and advisory): every axle's
frequency history, compensated against its own commissioning, accumulated by a robust CUSUM,
with a trend, a forecast of the days to the ERROR floor, a health index and an advisory
(``wheelset-monitor health``; docs/health.md). Numerical core: numpy, no rclpy or rosbags;
pyarrow only where parquet is read or written."""

from .engine import ADVISORIES, Assessment, HealthConfig, assess
from .table import Series, read_csv, read_parquet, read_table

__all__ = [
    "ADVISORIES",
    "Assessment",
    "HealthConfig",
    "Series",
    "assess",
    "read_csv",
    "read_parquet",
    "read_table",
]
