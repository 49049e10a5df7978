"""ament_python setup for wheelset_monitor (also pip-installable)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "wheelset_monitor"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "bench"]),
    package_data={PACKAGE: ["py.typed", "config/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob(f"{PACKAGE}/config/*.yaml")),
    ],
    # matplotlib is a dependency, not an extra: replay writes its plots by default and the
    # plots are how a user sees why a flag was raised. rclpy and the message packages come
    # from ROS (colcon/apt) or from the PyPI wheels of the "ros" extra; model, synth and
    # replay run without them.
    install_requires=[
        "numpy>=1.26",
        "scipy>=1.11",
        "PyYAML>=6",
        "rosbags>=0.11,<0.12",
        "matplotlib>=3.8",
    ],
    extras_require={
        "ros": ["ros-jazzy-rclpy[fastrtps]>=7.1", "ros-jazzy-common-interfaces>=5.3"],
        # wheelset-monitor fleet only (a cluster or analysis machine); the nodes and replay
        # onboard do without ~200 MB (installed) of dask, distributed, pyarrow and their
        # dependencies.
        "fleet": ["dask[distributed]>=2024.12", "pyarrow>=15"],
    },
    python_requires=">=3.10",
    zip_safe=False,
    maintainer="wheelset_monitor developers",
    maintainer_email="dev@wheelset-monitor.invalid",
    description="Online monitoring of the bending vibration of railway driving wheelsets",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "wheelset-monitor = wheelset_monitor.cli.main:main",
            "deflection_node = wheelset_monitor.ros.startup:deflection_node",
            "frf_monitor_node = wheelset_monitor.ros.startup:frf_monitor_node",
        ],
    },
)
