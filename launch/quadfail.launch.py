"""Launch the quadfail graph on a full ROS 2 install:

    ros2 launch quadfail quadfail.launch.py scenario:=nominal controller:=baseline mode:=lockstep

It starts the same three nodes with the same parameters as `quadfail fly` (quadfail_ros/bringup.py,
`graph_nodes`); keep the two equivalent. It cannot run here (PyPI has no `launch`), so no test runs it;
test_package_layout checks it is installed.
"""

# LaunchDescription from its own module: as plain `launch`, ruff and mypy take this repo's launch/ folder for the
# package (first-party, and without the name); `launch.launch_description` is where the package defines it.
from launch.actions import DeclareLaunchArgument
from launch.launch_description import LaunchDescription
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    scenario = LaunchConfiguration("scenario")
    controller = LaunchConfiguration("controller")
    mode = LaunchConfiguration("mode")
    use_rotor_health = LaunchConfiguration("use_rotor_health")
    detector = LaunchConfiguration("detector")
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value="nominal", description="scenario file or shipped name"),
        DeclareLaunchArgument("controller", default_value="baseline", description="controller registry name"),
        DeclareLaunchArgument("mode", default_value="lockstep", description="lockstep or realtime"),
        DeclareLaunchArgument("use_rotor_health", default_value="true",
                              description="the controller is told rotor health "
                                          "(the scenario's controller_knows_fault)"),
        DeclareLaunchArgument("detector", default_value="false",
                              description="the controller's fault detector estimates rotor health (the scenario's "
                                          "detector; needs use_rotor_health false)"),
        Node(package="quadfail", executable="fault_injector", name="fault_injector",
             parameters=[{"scenario": scenario}]),
        Node(package="quadfail", executable="controller", name="controller",
             parameters=[{"scenario": scenario, "controller": controller, "use_rotor_health": use_rotor_health,
                          "detector": detector, "mode": mode}]),
        Node(package="quadfail", executable="sim", name="sim",
             parameters=[{"scenario": scenario, "mode": mode, "exit_on_end": True}]),
    ])
