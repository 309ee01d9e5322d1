"""The standard ROS arguments on the ptc nodes' command lines (issue 14, item 1, first part):
``--ros-args`` anywhere on the line goes to rclpy (launch_ros appends ``--ros-args -r
__node:=NAME`` to every executable), the rest to argparse; remapping and the node name work."""
from dataclasses import replace

from rosutil import PTC, wait_for
from ptc_controller.node.goal import parse_args as goal_args
from ptc_msgs_py import topics as T
from ptc_sim.node import parse_args as sim_args


def test_sim_and_goal_options_survive_ros_arguments():
    c = sim_args(['--lockstep', '--ros-args', '-r', '__node:=my_sim', '--', '--case', '2'])
    assert c.mode == 'lockstep' and c.case == 2
    a = goal_args(['1', '2', '0.3', '1', '0', '0', '0', '--ros-args', '-r', '__ns:=/r1'])
    assert (a.x, a.y, a.z, a.qw) == (1.0, 2.0, 0.3, 1.0)


def test_sim_remaps_its_state_topic_and_takes_its_node_name(children, probe):
    remapped = replace(T.JOINT_STATES, name='/robot1/joint_states')
    probe.subscribe(remapped, keep='last')
    sim = children.start([PTC, 'sim', '--case', '1', '--realtime', '--ros-args', '-r',
                          '__node:=robot1_sim', '-r', '/joint_states:=/robot1/joint_states'],
                         'sim')
    probe.wait_for_messages(remapped.name, 5, 90, alive=[sim])
    # the graph's node list can lag the data: wait for the name, with a timeout
    wait_for(lambda: 'robot1_sim' in probe.node.get_node_names(), 30, 'the node name',
             alive=[sim])
    assert 'ptc_sim' not in probe.node.get_node_names()
    assert probe.node.count_publishers(T.JOINT_STATES.name) == 0   # nothing on the old name
