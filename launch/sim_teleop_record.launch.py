"""Sim bridge + keyboard teleop + recorder: record demonstrations by hand.

    ros2 launch remobot_ros sim_teleop_record.launch.py task:=table_uncover out_dir:=bags/mine

Teleop reads the keyboard, so it runs in its own terminal (``teleop_prefix``, default
``xterm -e``; set it to another terminal emulator's command if needed). In that window:
``[`` starts a bag, ``]`` stops it, ``y``/``n`` mark success/failure, ``r`` resets the
episode; with ``auto_start`` the recorder opens a bag at every reset and closes it when
the episode is done.
"""

from __future__ import annotations

from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

PACKAGE = "remobot_ros"


def generate_launch_description() -> LaunchDescription:
    config = PathJoinSubstitution([FindPackageShare(PACKAGE), "config"])
    task = LaunchConfiguration("task")
    return LaunchDescription(
        [
            DeclareLaunchArgument("task", default_value="table_uncover", description="task"),
            DeclareLaunchArgument("seed", default_value="0", description="first episode seed"),
            DeclareLaunchArgument(
                "out_dir", default_value="recordings", description="folder for the bags"
            ),
            DeclareLaunchArgument(
                "auto_start", default_value="false", description="a bag per episode, hands free"
            ),
            DeclareLaunchArgument(
                "teleop_prefix", default_value="xterm -e", description="terminal for teleop"
            ),
            Node(
                package=PACKAGE,
                executable="sim_bridge",
                name="sim_bridge",
                output="screen",
                parameters=[
                    PathJoinSubstitution([config, "sim_bridge.yaml"]),
                    {"task": task, "seed": LaunchConfiguration("seed")},
                ],
            ),
            Node(
                package=PACKAGE,
                executable="teleop",
                name="teleop",
                prefix=LaunchConfiguration("teleop_prefix"),
                output="screen",
                parameters=[PathJoinSubstitution([config, "teleop.yaml"])],
            ),
            Node(
                package=PACKAGE,
                executable="recorder",
                name="recorder",
                output="screen",
                parameters=[
                    PathJoinSubstitution([config, "recorder.yaml"]),
                    {
                        "task": task,
                        "out_dir": LaunchConfiguration("out_dir"),
                        "auto_start": LaunchConfiguration("auto_start"),
                    },
                ],
            ),
        ]
    )
