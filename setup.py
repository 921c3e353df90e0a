"""ament_python package, installable with pip as well (see README)."""

from __future__ import annotations

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "remobot_ros"
#: derived or unfinished files that never install (dataset caches of older versions,
#: recordings cut short, temporary files)
SKIP = (".remobot_dataset.", ".partial", ".tmp")


def tree(folder: str) -> list[tuple[str, list[str]]]:
    """data_files entries installing ``folder`` recursively under share/<package>/.

    Every file keeps its relative path (bags/<task>/<bag>/metadata.yaml, and any
    bags/<task>/<subset>/<bag>/ below), so the share directory mirrors the checkout.
    """
    entries: dict[str, list[str]] = {}
    for path in sorted(glob(f"{folder}/**/*", recursive=True)):
        if os.path.isfile(path) and not any(part in path for part in SKIP):
            entries.setdefault(f"share/{PACKAGE}/{os.path.dirname(path)}", []).append(path)
    return sorted(entries.items())


CORE = [
    "numpy>=1.26",
    "scipy>=1.11",
    "pot>=0.9.4",
    "pyyaml>=6",
    "rosbags>=0.11,<0.12",
    "mcap>=1.2",
    "pillow>=10",
]
EXTRAS = {
    # the paper's encoder; torch is pinned to the CPU wheel the project is tested with
    "encoders": ["torch==2.13.0", "transformers>=4.45", "safetensors"],
    # the Diffusion Policy baseline (remobot eval --method diffusion): its noise schedulers
    "diffusion": ["torch==2.13.0", "diffusers>=0.30"],
    "sim": ["pybullet>=3.2.6", "gymnasium>=1.0"],
    "dds": ["cyclonedds>=11,<12"],
    "plots": ["matplotlib>=3.8", "imageio>=2.31"],
    # the executor's SDK; grpcio and cryptography serve the emulator (gRPC over TLS)
    "spot": ["bosdyn-client>=5.2,<6", "grpcio>=1.60", "cryptography>=41"],
    # evaluation trials as Ray tasks on a cluster (remobot eval --executor ray); pinned:
    # every node of a cluster must run the same Ray
    "ray": ["ray==2.58.0"],
    "dev": [
        "pytest>=8",
        "pytest-xdist>=3.5",  # scripts/test.sh runs the suite on every core
        "hypothesis>=6",
        "ruff>=0.6",
        "mypy>=1.10",
        "mcap-ros2-support>=0.5",
        "colcon-core",
        "colcon-ros",
        "colcon-python-setup-py",
        "colcon-bash",  # install/setup.bash, which the README's workspace steps source
        "colcon-package-selection",  # colcon build --packages-select, as the README does
    ],
}
EXTRAS["all"] = sorted({d for deps in EXTRAS.values() for d in deps})

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench", "bench.*"]),
    package_data={"sim_bridge": ["assets/*", "assets/**/*"], PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        *tree("bags"),  # the shipped demonstrations: policy_node's default dataset
    ],
    python_requires=">=3.10",
    install_requires=["setuptools", *CORE],
    extras_require=EXTRAS,
    zip_safe=True,
    maintainer="remobot_ros developers",
    maintainer_email="remobot-ros@example.org",
    description="ReMoBot retrieval policy, PyBullet Spot simulator and tools for ROS 2 Jazzy",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "remobot = remobot_ros.cli:main",
            "spot_executor = remobot_ros.nodes.spot_executor:main",
            "spot_emulator = sim_bridge.spot_emulator.node:main",
            "policy_node = remobot_ros.nodes.policy_node:main",
            "sim_bridge = sim_bridge.bridge_node:main",
            "teleop = remobot_ros.nodes.teleop:main",
            "recorder = remobot_ros.nodes.recorder:main",
        ],
    },
)
