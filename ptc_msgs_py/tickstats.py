"""``--stats FILE`` of both nodes: per-tick wall-clock series, written as one JSON object at exit.

Times are ``time.monotonic_ns()`` (CLOCK_MONOTONIC, one time base for every process on the
machine, so the simulator's and the controller's files join). Each node names its series
(lists of integers, one attribute each) and a few fixed fields; the file holds ``node``, the
fixed fields, ``pid``, ``wall_start_ns``, ``wall_end_ns``, ``cpu_s``, every series and the
``extra`` counters given to :meth:`TickStats.write` (``ptc bench perf`` reads these keys).
Cost: a few list appends per tick.
"""
import json
import os
import time


class TickStats:
    """Series ``series`` (attribute names, e.g. ``recv_ns``) of the node ``node``."""

    def __init__(self, path, node, series, **fixed):
        self.path, self.node, self.fixed = path, node, fixed
        self.series = tuple(series)
        for name in self.series:
            setattr(self, name, [])
        self.cpu0 = time.process_time()
        self.wall0 = time.monotonic_ns()

    def write(self, extra=None):
        out = dict(node=self.node, **self.fixed, pid=os.getpid(), wall_start_ns=self.wall0,
                   wall_end_ns=time.monotonic_ns(), cpu_s=time.process_time() - self.cpu0)
        out.update((name, getattr(self, name)) for name in self.series)
        out.update(extra or {})
        with open(self.path, 'w') as fh:
            json.dump(out, fh)
