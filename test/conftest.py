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

    try:
        yield _Starter()
    finally:
        # every child is ended by its pid, then its group; one failing stop must not skip
        # the others (the first error is raised once all were tried)
        errors = []
        for child in reversed(started):
            try:
                child.stop()
            except Exception as exc:  # noqa: BLE001 - re-raised below
                errors.append(exc)
        if errors:
            raise errors[0]
