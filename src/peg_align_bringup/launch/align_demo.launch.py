"""The alignment graph for a full ROS 2 install: `ros2 launch peg_align_bringup align_demo.launch.py`.

A thin mirror of the `launcher` executable (which is what runs here, where `launch` is not
installed): the same four nodes, each reading its section of config/align_demo.yaml, and
`preset:=realistic` lays the simulator's preset (puma_sim's config/realistic.yaml) over it, as
`launcher --preset realistic` does. Unlike `launcher`, this passes the YAML as is, so keep
align_server's hole_top_z_m and workspace_min_m / workspace_max_m consistent
with puma_sim's scene if you change it. `enclaves:=true` starts each node in its SROS2 enclave
(/peg_align/<node>, as `launcher --enclaves`; docs/security.md). A node that exits is started
again after `respawn_delay` s (launch's respawn); `respawn_max_retries` bounds the restarts
over the whole run (launch counts them in total, where `launcher --max-respawns` counts per
minute); `respawn:=false` turns it off. `console:=true` adds the operator console (view only
unless the YAML's console section sets enable_motion), as `launcher --console`.
"""

from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from peg_align_bringup import security
from peg_align_bringup.launcher import Respawn

NODES = (('puma_sim', 'puma_sim_node', 'puma_sim_node'),
         ('peg_align_vision', 'tracker_node', 'tracker'),
         ('peg_align_vision', 'ellipse_fitter_node', 'ellipse_fitter'),
         ('peg_align_control', 'align_server', 'align_server'))
CONSOLE = ('peg_align_bringup', 'console', 'console')


def _nodes(context):
    config = LaunchConfiguration('config').perform(context)
    preset = LaunchConfiguration('preset').perform(context)
    enclaves = LaunchConfiguration('enclaves').perform(context).lower() in ('true', '1')
    respawn = LaunchConfiguration('respawn').perform(context).lower() in ('true', '1')
    delay = float(LaunchConfiguration('respawn_delay').perform(context))
    retries = int(LaunchConfiguration('respawn_max_retries').perform(context))
    console = LaunchConfiguration('console').perform(context).lower() in ('true', '1')
    if console and enclaves:
        raise RuntimeError('console:=true has no SROS2 enclave yet: use it without enclaves:=true')
    files = [config]
    if preset:
        path = os.path.join(get_package_share_directory('puma_sim'), 'config', preset + '.yaml')
        if not os.path.isfile(path):
            raise RuntimeError(f"no simulator preset '{preset}' ({path} does not exist)")
        files.append(path)  # later files win: the preset over the config
    return [Node(package=pkg, executable=exe, name=name, parameters=files, output='screen',
                 ros_arguments=['--enclave', security.enclave(name)] if enclaves else None,
                 respawn=respawn, respawn_delay=delay, respawn_max_retries=retries)
            for pkg, exe, name in NODES + ((CONSOLE,) if console else ())]


def generate_launch_description() -> LaunchDescription:
    default = os.path.join(get_package_share_directory('peg_align_bringup'), 'config', 'align_demo.yaml')
    return LaunchDescription([
        DeclareLaunchArgument('config', default_value=default, description='parameters YAML'),
        DeclareLaunchArgument('preset', default_value='',
                              description="simulator preset over the config, e.g. 'realistic'"),
        DeclareLaunchArgument('enclaves', default_value='false',
                              description='start each node in its SROS2 enclave /peg_align/<node>'),
        DeclareLaunchArgument('respawn', default_value='true', description='restart a node that exits'),
        DeclareLaunchArgument('respawn_delay', default_value=str(Respawn.delay_s),
                              description='s before a node that exited is started again'),
        DeclareLaunchArgument('respawn_max_retries', default_value='10',
                              description='restarts of one node over the whole run (-1: no bound)'),
        DeclareLaunchArgument('console', default_value='false',
                              description='also start the operator console (http://127.0.0.1:8080/)'),
        OpaqueFunction(function=_nodes),
    ])
