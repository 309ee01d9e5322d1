"""The controller's math core and the robot model: pure numpy, Pinocchio and YAML, no ROS."""
