"""Every topic ptc uses: name, message type and QoS, in one table.

QoS is reliable / volatile / depth 10 everywhere (what ``ros2 topic pub/echo`` use), except
``/robot_description`` (late joiners get the URDF) and ``/ptc/goal_configuration`` (latched
per goal), which are transient-local, depth 1, and ``/ptc/goal_status`` (the controller's
answer to each goal: transient-local, depth 10, so a sender whose reader matches late still
finds the answer to its goal among the last ten).
Diagnostic vectors are ``sensor_msgs/JointState``: a stamped, named vector that Foxglove
plots by name (``/ptc/task_error.position[3]``) and that needs no custom message package.
"""
import importlib
from dataclasses import dataclass

COORDS = ('x', 'y', 'z', 'qx', 'qy', 'qz')  # pose-task coordinates: position, quaternion vec


@dataclass(frozen=True)
class Topic:
    name: str
    type: str              # ROS type name, e.g. 'sensor_msgs/msg/JointState'
    transient_local: bool = False
    doc: str = ''
    depth: int = 0          # 0: 1 if transient-local, else 10

    @property
    def relative(self):
        """The name nodes create their publishers and subscriptions with: relative, so rcl
        resolves it against the node's namespace (``-r __ns:=/robot1`` moves
        ``joint_states`` to ``/robot1/joint_states``); in the root namespace it resolves to
        :attr:`name`, the contract's absolute name."""
        return self.name.lstrip('/')


JOINT_STATES = Topic('/joint_states', 'sensor_msgs/msg/JointState', doc='sim state, 500 Hz, stamp = sim time; position/velocity/effort (applied generalized force) of the 8 joints')
CLOCK = Topic('/clock', 'rosgraph_msgs/msg/Clock', doc='sim time')
COMMANDS = Topic('/effort_controller/commands', 'std_msgs/msg/Float64MultiArray', doc='9 actuator torques [Nm]: wheel_fl, wheel_fr, wheel_bl, wheel_br, arm_joint_1..5')
GOAL = Topic('/goal_pose', 'geometry_msgs/msg/PoseStamped', doc='end-effector goal in frame world; restarts the TBG window')
ROBOT_DESCRIPTION = Topic('/robot_description', 'std_msgs/msg/String', transient_local=True, doc='URDF text')
MARKERS = Topic('/ptc/markers', 'visualization_msgs/msg/MarkerArray', doc='robot links, goal, end-effector trail')
# controller diagnostics (stamp = the state's stamp they answer)
TASK_ERROR = Topic('/ptc/task_error', 'sensor_msgs/msg/JointState', doc='names x..qz; position = e_r, velocity = de_r/dt')
TASK_REFERENCE = Topic('/ptc/task_reference', 'sensor_msgs/msg/JointState', doc='TBG reference e^d: position = e^d, velocity = de^d/dt, effort = d2e^d/dt2')
SLIDING_SURFACE = Topic('/ptc/sliding_surface', 'sensor_msgs/msg/JointState', doc='position = s (eq. 6), velocity = super-twisting integrator v')
TASK_INPUT = Topic('/ptc/task_input', 'sensor_msgs/msg/JointState', doc='position = u_r, the pose-task input (eq. 6)')
JOINT_LIMITS = Topic('/ptc/joint_limits', 'sensor_msgs/msg/JointState', doc='names arm_joint_i_lower/upper; position = activation in [0, 1]')
GENERALIZED_TORQUE = Topic('/ptc/generalized_torque', 'sensor_msgs/msg/JointState', doc='effort = generalized torque of the 8 joints (eq. 33)')
ACTUATOR_TORQUE = Topic('/ptc/actuator_torque', 'sensor_msgs/msg/JointState', doc='effort = commanded actuator torques (eq. 26 inverse), before the sim clamps')
COMPUTE_TIME = Topic('/ptc/compute_time', 'sensor_msgs/msg/JointState', doc='position = seconds per part of the controller step (total, model, tasks, hierarchy, mapping)')
WINDOW = Topic('/ptc/window', 'sensor_msgs/msg/JointState', doc='names t_i, t_f, progress, active; TBG window status')
EE_POSE = Topic('/ptc/ee_pose', 'geometry_msgs/msg/PoseStamped', doc='current end-effector pose (controller model FK)')
ACTIVE_GOAL = Topic('/ptc/goal', 'geometry_msgs/msg/PoseStamped', doc='the goal the controller accepted; stamp = its t_i')
GOAL_STATUS = Topic('/ptc/goal_status', 'diagnostic_msgs/msg/DiagnosticArray', transient_local=True, depth=10, doc='the answer to each /goal_pose: accepted (stamp = t_i; t_i, t_f) or rejected (stamp = decision time; the reason), echoing the goal it answers (ptc_msgs_py.goal_status)')
GOAL_CONFIGURATION = Topic('/ptc/goal_configuration', 'sensor_msgs/msg/JointState', transient_local=True, doc="goal-aware reach (--reach goal_aware): once per accepted plan; stamp = the goal's t_i, names = the 8 joints, position = q* (IK goal configuration)")
# simulator diagnostics
APPLIED_TORQUE = Topic('/ptc/applied_torque', 'sensor_msgs/msg/JointState', doc='effort = actuator torques applied after clamping; position = 1 where clamped this step')
DISTURBANCE = Topic('/ptc/disturbance', 'geometry_msgs/msg/WrenchStamped', doc='external force applied at the end effector (world frame)')
SIM_STATUS = Topic('/ptc/sim_status', 'sensor_msgs/msg/JointState', doc='names braking, clamped_steps, rejected_commands, timeouts')

ALL = (JOINT_STATES, CLOCK, COMMANDS, GOAL, ROBOT_DESCRIPTION, MARKERS, TASK_ERROR,
       TASK_REFERENCE, SLIDING_SURFACE, TASK_INPUT, JOINT_LIMITS, GENERALIZED_TORQUE,
       ACTUATOR_TORQUE, COMPUTE_TIME, WINDOW, EE_POSE, ACTIVE_GOAL, GOAL_STATUS,
       GOAL_CONFIGURATION,
       APPLIED_TORQUE,
       DISTURBANCE, SIM_STATUS)
BY_NAME = {t.name: t for t in ALL}


def qos(topic: Topic):
    """The rclpy QoS profile of ``topic``."""
    # deferred: pure tools (figures, metrics) use the topic table without ROS
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=topic.depth or (1 if topic.transient_local else 10),
        reliability=ReliabilityPolicy.RELIABLE,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if topic.transient_local
                    else DurabilityPolicy.VOLATILE))


def message_class(type_name: str):
    """'sensor_msgs/msg/JointState' -> the generated Python class."""
    package, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)
