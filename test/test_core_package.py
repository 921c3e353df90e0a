"""Package layout and import hygiene: what ROS 2 tooling and the core contract expect."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_package_xml_is_format3_ament_python_with_runtime_deps():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.tag == "package"
    assert root.get("format") == "3"
    assert root.findtext("name") == "remobot_ros"
    assert root.find("export/build_type").text == "ament_python"
    exec_deps = {e.text for e in root.findall("exec_depend")}
    assert {"rclpy", "sensor_msgs", "std_msgs"} <= exec_deps
    assert root.findall("test_depend")


def test_resource_marker_and_setup_cfg_script_dirs():
    assert (ROOT / "resource" / "remobot_ros").is_file()
    cfg = (ROOT / "setup.cfg").read_text()
    assert "script_dir=$base/lib/remobot_ros" in cfg
    assert "install_scripts=$base/lib/remobot_ros" in cfg


@pytest.mark.parametrize(
    "module",
    [
        "remobot_ros.primitives",
        "remobot_ros.config",
        "remobot_ros.tasks",
        "remobot_ros.encoders",
        "remobot_ros.cli",
    ],
)
def test_core_imports_nothing_heavy(module):
    code = (
        f"import sys, {module}\n"
        "heavy = [m for m in ('torch', 'rclpy', 'pybullet', 'cyclonedds', 'transformers', 'ot')"
        " if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"{module} imported {out.stdout.strip()}"


def test_cli_help_runs():
    out = subprocess.run(
        [sys.executable, "-m", "remobot_ros.cli", "--help"], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    assert "remobot" in out.stdout
