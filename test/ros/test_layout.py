"""The installed layout of the contract (interface.md): ament index, share/, lib/, bin/ptc."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

PREFIX = Path(sys.prefix)
EXECUTABLES = ('controller', 'sim', 'goal', 'record')


def test_ament_index_marker_present():
    marker = PREFIX / 'share/ament_index/resource_index/packages/ptc_controller'
    assert marker.is_file()


@pytest.mark.parametrize('rel', ['share/ptc_controller/package.xml',
                                 'share/ptc_controller/urdf/youbot.urdf',
                                 'share/ptc_controller/config/controller.yaml',
                                 'share/ptc_controller/config/cases.yaml'])
def test_share_files_present(rel):
    assert (PREFIX / rel).is_file(), rel


@pytest.mark.parametrize('exe', EXECUTABLES)
def test_lib_executables_are_executable_wrappers(exe):
    path = PREFIX / 'lib/ptc_controller' / exe
    assert path.is_file() and os.access(path, os.X_OK), path
    assert path.read_text().startswith('#!/bin/sh')


def test_ptc_command_installed():
    ptc = PREFIX / 'bin/ptc'
    assert ptc.is_file() and os.access(ptc, os.X_OK)
    out = subprocess.run([str(ptc), '--help'], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0
    for sub in ('sim', 'controller', 'goal', 'record', 'demo', 'plot', 'bench', 'gains'):
        assert sub in out.stdout


def test_ament_index_finds_package_with_prefix_only():
    """A fresh interpreter with AMENT_PREFIX_PATH = the prefix finds the package share dir."""
    env = {k: v for k, v in os.environ.items() if k != 'AMENT_PREFIX_PATH'}
    env['AMENT_PREFIX_PATH'] = str(PREFIX)
    code = ('from ament_index_python.packages import get_package_share_directory as g, '
            'get_package_prefix as p; print(g("ptc_controller")); print(p("ptc_controller"))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    share, prefix = out.stdout.split()
    assert Path(share) == PREFIX / 'share/ptc_controller'
    assert Path(prefix) == PREFIX


def test_wrapper_runs_ptc_without_activated_venv():
    """lib/ptc_controller/<exe> works with a bare PATH (what ros2 run does)."""
    env = {'PATH': '/usr/bin:/bin', 'HOME': os.environ.get('HOME', '/tmp')}
    out = subprocess.run([str(PREFIX / 'lib/ptc_controller/goal'), '--help'],
                         capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    assert 'goal' in out.stdout.lower()


def test_unknown_subcommand_fails_clearly():
    out = subprocess.run([str(PREFIX / 'bin/ptc'), 'nonsense'], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode != 0 and 'unknown subcommand' in out.stderr
