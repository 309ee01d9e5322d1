"""ptc: predefined-time hierarchical task control for a KUKA youBot.

``core`` is the math and the model (no ROS), ``node`` the thin ROS 2 adapter of the
controller, ``tools`` the programs around them (the ``ptc`` command, demo, benchmarks,
sweep, figures, gain derivation). ``test/test_layering.py`` enforces who imports whom.
"""
