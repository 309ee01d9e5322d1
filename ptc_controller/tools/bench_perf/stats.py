"""``ptc bench perf``'s statistics: distributions, histograms, ratios, CPU time, time windows."""
import os

import numpy as np


def summary(values, scale=1.0):
    """{n, median, p99, max, mean, min} of ``values`` times ``scale`` (all None when empty)."""
    x = np.asarray(values, dtype=float).ravel() * scale
    if not x.size:
        return dict(n=0, median=None, p99=None, max=None, mean=None, min=None)
    return dict(n=int(x.size), median=float(np.median(x)), p99=float(np.percentile(x, 99)),
                max=float(x.max()), mean=float(x.mean()), min=float(x.min()))


def distribution(values, scale=1.0):
    """{n, p50, p99, max, mean} (the real-time figures' convention)."""
    s = summary(values, scale)
    return dict(n=s['n'], p50=s['median'], p99=s['p99'], max=s['max'], mean=s['mean'])


def histogram(values, edges):
    """Counts of ``values`` in the bins ``edges`` (last bin open-ended)."""
    x = np.asarray(values, dtype=float)
    edges = np.asarray(edges, dtype=float)
    counts = np.histogram(np.minimum(x, edges[-1]), bins=np.append(edges, np.inf))[0]
    return dict(edges=edges.tolist(), counts=counts.tolist())


def ratio(a, b):
    return None if a is None or not b else float(a) / float(b)


def cpu_seconds(pid):
    """utime + stime [s] of a live process (all threads), from /proc/<pid>/stat."""
    with open(f'/proc/{pid}/stat') as fh:
        fields = fh.read().rsplit(')', 1)[1].split()
    ticks = int(fields[11]) + int(fields[12])   # utime, stime (fields 14, 15 of stat(5))
    return ticks / os.sysconf('SC_CLK_TCK')


def cpu_percent(c0, c1, wall):
    return {k: (None if c0.get(k) is None or c1.get(k) is None
                else 100.0 * (c1[k] - c0[k]) / wall) for k in c0}


def in_window(ctl, key, w0, w1):
    recv = np.asarray(ctl['recv_ns'], dtype=float)
    vals = np.asarray(ctl.get(key, []), dtype=float)
    n = min(recv.size, vals.size)
    sel = (recv[:n] >= w0) & (recv[:n] <= w1)
    return vals[:n][sel]


def sim_in_window(sim, key, w0, w1):
    pub = np.asarray(sim['state_pub_ns'], dtype=float)
    vals = np.asarray(sim.get(key, []), dtype=float)
    n = min(pub.size, vals.size)
    sel = (pub[:n] >= w0) & (pub[:n] <= w1)
    return vals[:n][sel]


