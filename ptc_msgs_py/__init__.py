"""ptc_msgs_py: the ROS I/O every ptc node shares (topics, conversions, fast path, recording)."""
