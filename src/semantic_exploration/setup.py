"""ament_python packaging of the shared semantic_exploration library (colcon or `pip install -e`)."""

from setuptools import find_packages, setup

PACKAGE_NAME = "semantic_exploration"
DATA_PATTERNS = ["*.rviz", "*.yaml", "*.pt", "*.c", "*.h"]  # the C kernels compile from the installed sources

setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    description="Shared library: simulator, perception, mapping, policy, training, evaluation, ROS glue.",
    license="Apache-2.0",
    python_requires=">=3.11",
    # find_packages() so that subpackages added later (sim, perception, mapping, ...) need no edit here.
    packages=find_packages(exclude=["test", "test.*", "tests", "tests.*"]),
    # "" = every package found above; the "**" entry also covers data folders that are not packages.
    package_data={"": DATA_PATTERNS, PACKAGE_NAME: [f"**/{p}" for p in DATA_PATTERNS]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE_NAME}"]),
        (f"share/{PACKAGE_NAME}", ["package.xml"]),
    ],
    # requirements.txt pins every version; gymnasium is named here because the library registers its env on import.
    install_requires=["setuptools", "gymnasium>=1.4,<1.5"],
    # examples/sb3_ppo_maps.py only; no test or module of the library needs it.
    extras_require={"sb3": ["stable-baselines3>=2.7"]},
    zip_safe=False,
    entry_points={
        "console_scripts": [
            "explore-demo = semantic_exploration.ros.demo:main",
            "explore-sim = semantic_exploration.sim.cli:main",
            "explore-train = semantic_exploration.training.a2c:main",
            "explore-pretrain-seg = semantic_exploration.training.pretrain_seg:main",
            "explore-evaluate = semantic_exploration.evaluation.evaluate:main",
            "explore-launch = semantic_exploration.ros.launch:main",
        ],
    },
)
