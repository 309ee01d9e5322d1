"""The two message paths (default pre-serialized CDR, and rclpy messages) publish the same
thing, and the published command is PredefinedTimeController.step's torque bit for bit."""

import numpy as np
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray

from ptc_controller.core import cases
from ptc_controller.core.controller import PredefinedTimeController
from ptc_controller.core.model import RobotModel
from ptc_msgs_py.fastpath import MESSAGE_PATHS
from support import (goal_msg, gravity_command, joint_state, make_controller_node, make_sim,
                     on_state)

from support import DT


# ------------------------------------------------------------------ both message paths
def state_stream(n=60, goal_at=5):
    """(state message, goal message or None) per tick: case 1's start with a small drift."""
    q0, qd = cases.start(1)[0], np.linspace(-0.02, 0.03, 8)
    goal = goal_msg(*cases.goal())
    return [(joint_state(1.0 + k * DT, q0 + k * DT * qd, qd), goal if k == goal_at else None)
            for k in range(n)]


def test_published_command_is_the_core_step_torque_bit_for_bit(messages):
    """The command on the wire is PredefinedTimeController.step's actuator torque for the same
    state, to the bit, and names the stamp of the state it answers."""
    from ptc_msgs_py.conversions import answered_stamp_ns, goal_from_msg, stamp_to_sec
    ctl, fake = make_controller_node(messages=messages)
    twin = PredefinedTimeController(RobotModel(), ctl.settings.gains, kind='stc')
    expected, stamps = [], []
    for state, goal in state_stream():
        t = stamp_to_sec(state.header.stamp)
        if goal is not None:
            ctl.on_goal(goal)
            twin.set_goal(t, *goal_from_msg(goal))
        on_state(ctl, state)
        expected.append(twin.step(t, np.asarray(state.position), np.asarray(state.velocity))
                        .actuator_torque.copy())
        stamps.append(state.header.stamp.sec * 10**9 + state.header.stamp.nanosec)
    sent = fake.pubs['/effort_controller/commands'].msgs
    assert ctl.controller.window and len(sent) == len(expected)
    for msg, tau, ns in zip(sent, expected, stamps):
        assert np.array_equal(np.asarray(msg.data), tau) and answered_stamp_ns(msg) == ns


def test_both_controller_message_paths_publish_the_same_messages():
    """The CDR path's command and diagnostics deserialize to the rclpy path's messages."""
    runs = {}
    for messages in MESSAGE_PATHS:
        ctl, fake = make_controller_node(messages=messages)
        for state, goal in state_stream(30):
            if goal is not None:
                ctl.on_goal(goal)
            on_state(ctl, state)
        runs[messages] = fake.pubs
    cdr, msg = runs['cdr'], runs['rclpy']
    assert set(cdr) == set(msg)
    for topic in cdr:
        a, b = cdr[topic].msgs, msg[topic].msgs
        assert len(a) == len(b) and (len(a) == 30 or topic in ('/ptc/goal', '/ptc/goal_status')), topic
        if topic == '/ptc/compute_time':      # wall-clock values: names and stamps only
            a = [(m.header, m.name) for m in a]
            b = [(m.header, m.name) for m in b]
        else:                                 # field for field, NaN included
            a = [serialize_message(m) for m in a]
            b = [serialize_message(m) for m in b]
        assert a == b, topic


def test_both_sim_message_paths_publish_the_same_messages():
    runs = {}
    for messages in MESSAGE_PATHS:
        sim, world, fake = make_sim(messages=messages)
        try:
            tau = gravity_command(world.state()[0])
            tau[8] = 30.0                                  # clamped: applied_torque shows it
            for _ in range(20):
                sim.publish_state()
                sim.on_command(Float64MultiArray(data=list(tau)))
                sim.step()
        finally:
            world.close()
        runs[messages] = fake.pubs
    for topic in ('/joint_states', '/clock', '/ptc/applied_torque', '/ptc/sim_status'):
        a, b = runs['cdr'][topic].msgs, runs['rclpy'][topic].msgs
        assert a and a == b, topic
