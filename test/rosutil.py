"""Isolation helpers for tests that start real ROS 2 nodes (see ptc_controller.tools.launcher).

One ROS_DOMAIN_ID per test run (conftest.py), localhost discovery, children in their own
process group ended by pid, waits on conditions with timeouts. ``Stack`` / ``Scenario``: the
whole node stack (recorder + sim + controller), the one launcher the demo and benchmarks use.
"""
from ptc_controller.tools.launcher import (PTC, Child, TopicProbe, choose_domain_id,  # noqa: F401
                                           isolate_environment, wait_for)
from ptc_controller.tools.stack import Scenario, Stack  # noqa: F401
