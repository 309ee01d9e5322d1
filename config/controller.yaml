# ptc controller parameters (read by ptc_controller.params.load_settings).
# Command-line options of `ptc controller` override controller, reach, speed_limit, gains, t_s
# and model_scale.
controller: stc          # stc = TBG + super-twisting (the paper, eq. 6); pd = PD-like baseline
reach: goal_aware        # goal_aware = IK goal configuration + joint TBG path (issue 13, README
                         # "Goal-aware reach"); paper = the paper's reach exactly (Section 5)
speed_limit: rated       # goal_aware: rated = the arm joints' rated-speed rows (pi/2 rad/s; a goal
                         # infeasible within t_s arrives late), unlimited = none (on time, faster)
gains: paper             # gain set: config/gains_<name>.yaml (paper, derived, ...)
t_s: 4.0                 # predefined convergence time t_s = t_f - t_i [s] (paper Section 5)
model_scale: 1.0         # scale of the controller model's inertial parameters (paper case 3: 0.8)
topics:
  joint_states: /joint_states
  commands: /effort_controller/commands
  goal: /goal_pose
joint_names: [base_x, base_y, base_yaw, arm_joint_1, arm_joint_2, arm_joint_3, arm_joint_4,
              arm_joint_5]
actuator_names: [wheel_fl, wheel_fr, wheel_bl, wheel_br, arm_joint_1, arm_joint_2, arm_joint_3,
                 arm_joint_4, arm_joint_5]
