"""ament_python packaging of the policy_node ROS 2 node (colcon or `pip install -e`)."""

from setuptools import find_packages, setup

PACKAGE_NAME = "policy_node"

setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    description="Learned exploration policy: one discrete action per step as a Twist.",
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
            "policy_node = policy_node.node:main",
        ],
    },
)
