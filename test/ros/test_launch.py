"""The installed launch files with the real ``ros2 launch`` (issue 14, item 3): the project
pip-installed into the venv that ``../shared/ros2cli/build.sh`` makes (ros2cli 0.32.2, launch
3.4.3, launch_ros 0.26.6 on the PyPI wheels), as a ROS user's install.

The venv is cached outside the repository (``PTC_ROS2CLI_VENV``, default
~/.cache/ptc/ros2cli-venv; ~50 s to build once, ~25 s to install the project). Skipped with the
reason where ``../shared`` is absent (a user's clone); CI has it. Processes run on the test
run's isolated domain and are ended by their own pids (launch forwards SIGINT to its nodes).
"""
import os
import re
import signal
import subprocess
from pathlib import Path

import pytest

from rosutil import Child, wait_for

REPO = Path(__file__).resolve().parents[2]
BUILD = REPO.parent / 'shared' / 'ros2cli' / 'build.sh'
VENV = Path(os.environ.get('PTC_ROS2CLI_VENV', Path.home() / '.cache/ptc/ros2cli-venv'))
NEAR_GOAL = ('0.8', '2.1', '0.4', '0.7071', '0', '0.7071', '0')   # reachable from case 1


@pytest.fixture(scope='module')
def ros2_env():
    """(ros2 executable, environment) of a ROS user's install with this project in it."""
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
    # below fail in the full suite on a fresh clone -- the controller does not stop within
    # 30 s of SIGINT -- with or without this step, and pass alone; cause not found.)
    subprocess.run([str(VENV / 'bin' / 'python'), '-c', 'from ptc_controller.core.'
                    'fast_hierarchy import warm_up; warm_up()'], cwd='/', env=env, check=True,
                   timeout=900)
    return str(VENV / 'bin' / 'ros2'), env


def test_launch_files_are_installed(ros2_env):
    share = VENV / 'share' / 'ptc_controller' / 'launch'
    assert {'sim.launch.py', 'demo.launch.py', 'ptc_launch_parts.py'} <= \
        {p.name for p in share.iterdir()}


def test_sim_launch_runs_the_stack_with_its_launch_arguments(ros2_env, tmp_path):
    ros2, env = ros2_env
    launch = Child([ros2, 'launch', 'ptc_controller', 'sim.launch.py', 'case:=1', 't_s:=2.0'],
                   tmp_path / 'launch.log', env=env)
    try:
        wait_for(lambda: 'holding the start pose' in launch.log(), 180, 'the controller',
                 alive=[launch])
        goal = subprocess.run([ros2, 'run', 'ptc_controller', 'goal', *NEAR_GOAL,
                               '--timeout', '60'], env=env, capture_output=True, text=True,
                              timeout=240)
        assert goal.returncode == 0, goal.stdout + goal.stderr
        window = re.search(r't_i = ([\d.]+) s to t_f = ([\d.]+) s', goal.stdout)
        assert float(window[2]) - float(window[1]) == pytest.approx(2.0)   # t_s:=2.0 arrived
    finally:
        code = launch.stop(signal.SIGINT, timeout=30)
    log = launch.log()
    assert code == 0, log[-2000:]
    assert '[ptc_sim]' in log and '[ptc_controller]' in log        # the launch file's names
    assert 'reach goal_aware' in log and 't_s=2.0 s' in log
    assert log.count('process has finished cleanly') == 2, log[-2000:]


def test_demo_launch_records_a_lockstep_reach(ros2_env, tmp_path):
    ros2, env = ros2_env
    bag = tmp_path / 'demo.mcap'
    launch = Child([ros2, 'launch', 'ptc_controller', 'demo.launch.py', 'case:=1',
                    'gains:=paper', f'bag:={bag}'], tmp_path / 'launch.log', env=env)
    try:
        wait_for(lambda: 'holding the start pose' in launch.log() and
                 'ptc record' in launch.log(), 180, 'the controller and the recorder',
                 alive=[launch])
        goal = subprocess.run([ros2, 'run', 'ptc_controller', 'goal', '1', '2', '0.3',
                               '0.7071', '0', '0.7071', '0', '--timeout', '60'], env=env,
                              capture_output=True, text=True, timeout=240)
        assert goal.returncode == 0, goal.stdout + goal.stderr
        assert 't_i = 0.000 s' in goal.stdout          # lockstep holds t = 0 until the goal
    finally:
        code = launch.stop(signal.SIGINT, timeout=30)
    log = launch.log()
    assert code == 0, log[-2000:]
    assert log.count('process has finished cleanly') == 3, log[-2000:]
    assert bag.is_file() and bag.stat().st_size > 0
