"""ptc_controller.node: the controller's ROS 2 adapter (node, diagnostics, settings, goal)."""
