"""Fixtures of the in-process node tests: the message path each node test runs on."""
import pytest

from ptc_msgs_py.fastpath import MESSAGE_PATHS


@pytest.fixture(params=MESSAGE_PATHS)
def messages(request):
    """The node's message path: 'cdr' (the default of ptc controller / ptc sim) or 'rclpy'."""
    return request.param
