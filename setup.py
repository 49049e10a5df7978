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
    install_requires=["numpy>=1.26", "scipy>=1.11", "PyYAML>=6", "rosbags>=0.11,<0.12"],
    python_requires=">=3.10",
    zip_safe=False,
    maintainer="wheelset_monitor developers",
    maintainer_email="dev@wheelset-monitor.invalid",
    description="Online monitoring of the bending vibration of railway driving wheelsets",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "wheelset-monitor = wheelset_monitor.cli.main:main",
            "deflection_node = wheelset_monitor.ros.deflection_node:main",
            "frf_monitor_node = wheelset_monitor.ros.frf_monitor_node:main",
        ],
    },
)
