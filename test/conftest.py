"""Test-run isolation: one ROS domain for the whole run, localhost discovery only."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
import rosutil  # noqa: E402

# no child outlives the run; with CI=true no test may skip (see ci_guards.py)
pytest_plugins = ['ci_guards']

DOMAIN_ID = rosutil.choose_domain_id()
rosutil.isolate_environment(DOMAIN_ID)


@pytest.fixture
def probe():
    """A TopicProbe node on this run's isolated domain, closed after the test."""
    p = rosutil.TopicProbe()
    yield p
    p.close()


@pytest.fixture
def children(tmp_path):
    """Start children with ``children.start(args, name)``; all are stopped after the test."""
    started = []

    class _Starter:
        def start(self, args, name):
            child = rosutil.Child(args, tmp_path / f'{name}.log', name=name)
            started.append(child)
            return child

        @property
        def all(self):
            return list(started)

    yield _Starter()
    for child in reversed(started):
        child.stop()
