"""tools/build_tsid_wheel.sh keeps stdout to the one wheel-path line mk/tsid.mk reads."""
import os
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / 'tools' / 'build_tsid_wheel.sh'
# A stand-in build: noise on stdout and stderr (as pip wheel and cmake print), then a wheel.
NOISY_BUILD = ('echo "Collecting libtsid==1.10.0"; echo "Building wheel ... done"; '
               'echo "warning: compiler chatter" >&2; '
               'touch "$1/libtsid-1.10.0-0-py3-none-manylinux_2_17_x86_64.whl"; '
               'echo "Saved $1/libtsid-1.10.0-0-py3-none-manylinux_2_17_x86_64.whl"')


def run_script(tmp_path, build_cmd, **extra):
    env = dict(os.environ, PTC_WHEEL_CACHE=str(tmp_path / 'cache'), PYTHON=sys.executable,
               PTC_TSID_BUILD_CMD=build_cmd, TMPDIR=str(tmp_path), **extra)
    return subprocess.run(['bash', str(SCRIPT)], capture_output=True, text=True, env=env,
                          timeout=60)


def test_stdout_is_only_the_wheel_path_when_building(tmp_path):
    r = run_script(tmp_path, NOISY_BUILD)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 1 and r.stdout.endswith('\n'), r.stdout
    path = Path(lines[0])
    assert path.is_file() and path.name.startswith('libtsid-1.10.0-')
    assert path.is_relative_to(tmp_path / 'cache')
    assert 'Collecting libtsid' in r.stderr and 'compiler chatter' in r.stderr
    assert (path.parent / 'BUILD_INFO').is_file()


def test_cached_wheel_is_reused_with_the_same_one_line(tmp_path):
    first = run_script(tmp_path, NOISY_BUILD)
    again = run_script(tmp_path, 'echo "must not run"; exit 9')
    assert again.returncode == 0, again.stderr
    assert again.stdout == first.stdout and 'cached' in again.stderr


def test_failed_build_prints_nothing_on_stdout(tmp_path):
    r = run_script(tmp_path, 'echo "noise"; echo "no wheel made" >&2')
    assert r.returncode != 0 and r.stdout == ''
    assert 'no wheel produced' in r.stderr
