"""``ros2 launch ptc_controller demo.launch.py [case:=3] [gains:=derived] [t_s:=4.0]
[mode:=lockstep|realtime] [bag:=demo_out/demo.mcap] ...``: simulator, controller and recorder
(issue 14, item 3); the arguments of sim.launch.py plus ``bag``, the MCAP the recorder writes.

Unlike ``ptc demo`` it sends no goal and makes no figures: send the goal yourself
(``ros2 run ptc_controller goal 1 2 0.3 0.7071 0 0.7071 0`` is Table 1's), stop with Ctrl-C,
then open the bag in Foxglove. In lockstep the simulator holds
t = 0 until the controller accepts a goal (``--hold-until-goal``), as ``ptc demo`` does.
"""
import os
import sys

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ptc_launch_parts as parts  # noqa: E402  (this directory's shared pieces)


def generate_launch_description():
    args = parts.arguments(case='3', gains='derived', mode='lockstep')
    args.append(DeclareLaunchArgument('bag', default_value='demo_out/demo.mcap',
                                      description='the MCAP file the recorder writes'))
    recorder = Node(package='ptc_controller', executable='record', name='ptc_record',
                    output='screen', arguments=['-o', LaunchConfiguration('bag')])
    return LaunchDescription(args + parts.nodes(hold_until_goal=True) + [recorder])
