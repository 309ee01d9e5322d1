"""Fixtures of the node tests: the message path each in-process node test runs on, and the
real ros2 CLI (``ros2_env``)."""
import os
import subprocess

import pytest

from node_support import REPO, ROS2CLI_BUILD as BUILD, ROS2CLI_VENV as VENV
from ptc_msgs_py.fastpath import MESSAGE_PATHS


@pytest.fixture(params=MESSAGE_PATHS)
def messages(request):
    """The node's message path: 'cdr' (the default of ptc controller / ptc sim) or 'rclpy'."""
    return request.param


@pytest.fixture(scope='session')
def ros2_env():
    """(ros2 executable, environment) of a ROS user's install with this project in it: the
    venv that ../shared/ros2cli/build.sh makes (cached outside the repository,
    ``PTC_ROS2CLI_VENV``, default ~/.cache/ptc/ros2cli-venv; ~50 s to build once, ~25 s to
    install the project). Skipped with the reason where ../shared is absent (a user's
    clone); CI has it."""
    if not BUILD.is_file():
        pytest.skip(f'{BUILD} is absent (a clone without ../shared): the real ros2 CLI and '
                    'ros2 launch cannot be built here')
    if not (VENV / 'bin' / 'ros2').exists():
        subprocess.run(['bash', str(BUILD), str(VENV)], check=True, timeout=900,
                       stdout=subprocess.DEVNULL)
    env = os.environ.copy()
    for key in ('_ROS_WHEELS_BOOTSTRAP_COMPLETE', 'LD_LIBRARY_PATH', 'VIRTUAL_ENV'):
        env.pop(key, None)     # findings.md: the other venv's bootstrapper must run
    env['AMENT_PREFIX_PATH'] = str(VENV)
    env['PATH'] = f'{VENV / "bin"}{os.pathsep}{env["PATH"]}'
    subprocess.run([str(VENV / 'bin' / 'pip'), 'install', '-q', '--disable-pip-version-check',
                    '.[pypi]'], cwd=REPO, env=env, check=True, timeout=900)
    # compile the numba kernels into that install's cache once, as `make install` does for
    # the project's venv, so no launched node pays it. (Session 4: the two goal-sending tests
    # of test_launch.py fail in the full suite on a fresh clone -- the controller does not
    # stop within 30 s of SIGINT -- with or without this step, and pass alone; cause not
    # found.)
    subprocess.run([str(VENV / 'bin' / 'python'), '-c', 'from ptc_controller.core.'
                    'fast_hierarchy import warm_up; warm_up()'], cwd='/', env=env, check=True,
                   timeout=900)
    return str(VENV / 'bin' / 'ros2'), env
