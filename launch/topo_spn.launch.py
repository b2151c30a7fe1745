"""Launch ``topo_mapper`` and ``spn_inference`` (colcon / apt installs: needs launch_ros).

    ros2 launch topo_spn topo_spn.launch.py model_path:=/path/model.tspn
    ros2 launch topo_spn topo_spn.launch.py namespace:=robot1 model_path:=...   # one robot of several

Each node reads its installed params file (share/topo_spn/config/topo_mapper.yaml and
spn_inference.yaml, keyed ``/**/<node>`` so they apply under any namespace); the
``*_params_file`` arguments replace them. ``namespace`` moves both nodes and every relative
topic they use (map, amcl_pose, topo_map, semantic_map, ...) under it. ``model_path`` always
replaces the params file's (empty: no beliefs until it is set, e.g. by ``ros2 param set``).
``autostart:=false`` leaves both lifecycle nodes unconfigured for a lifecycle manager (nav2's
lifecycle_manager) to bring up.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description() -> LaunchDescription:
    config = os.path.join(get_package_share_directory("topo_spn"), "config")
    # typed, so that "false" reaches the nodes as a bool and not as the string "false"
    use_sim_time = ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)
    autostart = ParameterValue(LaunchConfiguration("autostart"), value_type=bool)
    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="", description="namespace of both nodes and their topics, e.g. robot1"),
        DeclareLaunchArgument("use_sim_time", default_value="false", description="use /clock (bag replay, simulation)"),
        DeclareLaunchArgument("autostart", default_value="true", description="configure and activate at start-up (false: wait for a lifecycle manager)"),
        DeclareLaunchArgument("model_path", default_value="", description="model file of spn_inference, from `topo-spn train` (empty: no beliefs until set)"),
        DeclareLaunchArgument(
            "mapper_params_file", default_value=os.path.join(config, "topo_mapper.yaml"), description="params file of topo_mapper",
        ),
        DeclareLaunchArgument(
            "inference_params_file", default_value=os.path.join(config, "spn_inference.yaml"), description="params file of spn_inference",
        ),
        Node(
            package="topo_spn", executable="topo_mapper", name="topo_mapper", namespace=LaunchConfiguration("namespace"),
            output="screen", parameters=[LaunchConfiguration("mapper_params_file"), {"use_sim_time": use_sim_time, "autostart": autostart}],
        ),
        Node(
            package="topo_spn", executable="spn_inference", name="spn_inference", namespace=LaunchConfiguration("namespace"),
            output="screen",
            parameters=[
                LaunchConfiguration("inference_params_file"),
                {"use_sim_time": use_sim_time, "autostart": autostart, "model_path": LaunchConfiguration("model_path")},
            ],
        ),
    ])
