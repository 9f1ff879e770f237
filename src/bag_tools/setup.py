"""ament_python packaging of bag_tools, the rosbag2-compatible MCAP recorder, player and reindexer (colcon or
`pip install -e`). It imports nothing of the exploration library: any rclpy graph can use it."""

from setuptools import find_packages, setup

PACKAGE_NAME = "bag_tools"

setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    description="rosbag2-compatible MCAP bags on rclpy: record, play, info, reindex.",
    license="Apache-2.0",
    python_requires=">=3.11",
    packages=find_packages(exclude=["test", "test.*", "tests", "tests.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE_NAME}"]),
        (f"share/{PACKAGE_NAME}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    entry_points={
        "console_scripts": [
            "explore-bag = bag_tools.cli:main",
        ],
    },
)
