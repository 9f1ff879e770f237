"""ament_python packaging of the base_node ROS 2 node (colcon or `pip install -e`)."""

from setuptools import find_packages, setup

PACKAGE_NAME = "base_node"

setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    description="Closed-loop execution of the discrete actions on a velocity-controlled robot base.",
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
            "base_node = base_node.node:main",
        ],
    },
)
