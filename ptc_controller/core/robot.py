"""The robot's and the stack's fixed facts, in one place: names, index slices, the actuator
limit of the paper's Section 5, the command-rejection factor and the control period.

Per-joint position, speed and effort limits are not here: they live in the URDF
(``urdf/youbot.urdf``, from ``youbot-facts.md``) and are read by ``model.RobotModel``.
"""
# Generalized coordinates (paper eq. 25; interface.md "Model"): planar base, then the arm.
JOINT_NAMES = ('base_x', 'base_y', 'base_yaw', 'arm_joint_1', 'arm_joint_2', 'arm_joint_3',
               'arm_joint_4', 'arm_joint_5')
BASE_JOINT_NAMES = JOINT_NAMES[:3]
ARM_JOINT_NAMES = JOINT_NAMES[3:]
BASE = slice(0, 3)           # base joints in q
ARM = slice(3, 8)            # arm joints in q
NV = len(JOINT_NAMES)

# Actuators (ros2_control's JointGroupEffortController order; eq. 26 maps them).
WHEEL_NAMES = ('wheel_fl', 'wheel_fr', 'wheel_bl', 'wheel_br')
ACTUATOR_NAMES = WHEEL_NAMES + ARM_JOINT_NAMES
ARM_ACTUATORS = slice(4, 9)  # arm motors in the 9 actuator torques

EE_FRAME = 'end_effector'    # the controlled frame (URDF)

# Section 5: "actuator torques within 20 Nm" -- the simulator clamps every actuator to this
# by default, and the controller's own sanity ceiling is REJECT_FACTOR times it.
TORQUE_LIMIT_NM = 20.0
# interface.md "Commands that are not sane": a value beyond 10x its actuator's limit makes
# the simulator reject the whole command.
REJECT_FACTOR = 10.0
# 500 Hz: the simulator's step and the controller's nominal period.
PERIOD_S = 0.002
# The longest gap between two ticks an integrator advances by (the STC, the limit rows', the
# path level's and the speed rows' integrals): a paused sim does not wind them up.
MAX_DT = 0.05
