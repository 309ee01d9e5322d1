"""README "Controller parameters": ``ptc controller`` with a bad parameter prints
``refusing to start: <what>`` and exits 2 *before joining the graph*, whether the value comes
from ``--params`` (the base ros__parameters file), ``--ros-args --params-file FILE``,
``--ros-args -p name:=value`` or an option.

Two witnesses that the refusal comes before rcl is initialised: (1) run on this test run's
real domain while a probe watches the graph: no ``ptc_controller`` node ever appears; (2) run
with ``ROS_DOMAIN_ID`` poisoned (not a number): ``rclpy.init`` would fail with an RCLError
traceback (the control case shows it does for a valid configuration), so a clean exit 2
with the refusal proves init was never reached. Every Popen is ended by its process group on
a timeout (node_support.run_cli).
"""
import math
import os
import threading

import yaml

from node_support import run_cli
from rosutil import PTC, wait_for
from ptc_controller.core import paths

TIMEOUT_S = 120.0


def bad_runs(tmp_path):
    """{words expected after 'refusing to start:': controller arguments}."""
    base = yaml.safe_load(paths.config_path('controller.yaml').read_text())
    base = base['ptc_controller']['ros__parameters']
    gains = yaml.safe_load(paths.config_path('gains_paper.yaml').read_text())

    def params(name, data, flag='--params'):
        path = tmp_path / name
        path.write_text(yaml.safe_dump({'ptc_controller': {'ros__parameters': data}}))
        return [flag, path]

    def gain_file(name, **override):
        path = tmp_path / f'gains_{name}.yaml'
        path.write_text(yaml.safe_dump({**gains, **override}))
        return params(f'{name}.yaml', {**base, 'gains': str(path)})

    return {
        't_s': ['--t-s', '-1'],
        'joint_names': params('joints.yaml', {**base, 'joint_names':
                                              list(reversed(base['joint_names']))}),
        'actuator_names': params('actuators.yaml', {**base, 'actuator_names':
                                                    list(reversed(base['actuator_names']))}),
        "unknown parameter(s) ['kp_unknown']": params('unknown.yaml',
                                                     {**base, 'kp_unknown': 1.0}),
        # the ROS parameter sources, read before rclpy.init (ptc_msgs_py/params.py)
        "overlay.yaml: unknown parameter(s) ['t_ss']": ['--ros-args'] + params(
            'overlay.yaml', {'t_s': 2.0, 't_ss': 3.0}, '--params-file'),
        "-p: unknown parameter(s) ['t_ss']": ['--ros-args', '-p', 't_ss:=3.0'],
        'gain_overrides: gains.k1 must be finite and >= 0, got -8.0': [
            '--ros-args', '-p', 'gain_overrides.k1:=-8.0'],
        'diagnostics_every must be an integer >= 1, got 0': [
            '--ros-args', '-p', 'diagnostics_every:=0'],
        "Couldn't parse parameter override rule: '-p t_s=3.0'": ['--ros-args', '-p', 't_s=3.0'],
        'gains.k1 must be finite and >= 0, got -8': gain_file('neg', k1=-8.0),
        'gains.k2 must be finite and >= 0, got nan': gain_file('nan', k2=math.nan),
        'gains.k_fr must be finite and >= 0, got inf': gain_file('inf', k_fr=math.inf),
        'gains.t_s': params('ts.yaml', {**base, 't_s': 0.0}),
        'model_scale': ['--model-scale', '0'],
        'torque_limit must be a finite number > 0 N m, got nan': ['--torque-limit', 'nan'],
        'torque_limit must be a finite number > 0 N m, got 0.0': ['--torque-limit', '0'],
        'torque_limit must be a finite number > 0 N m, got -5.0': ['--torque-limit', '-5'],
        'not found': ['--gains', 'no_such_set'],
    }


def refusals(runs, env=None):
    """Run every refusal (a few at a time); {words: (returncode, stderr)}."""
    out = {}
    items = list(runs.items())
    for i in range(0, len(items), 4):   # 2 cores: a few interpreters at a time
        batch = items[i:i + 4]
        results = [None] * len(batch)

        def one(k, args):
            results[k] = run_cli([PTC, 'controller', *args], TIMEOUT_S, env=env)
        threads = [threading.Thread(target=one, args=(k, a)) for k, (_, a) in enumerate(batch)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        for (words, _), res in zip(batch, results):
            assert res is not None, f'{words}: the run did not finish (see the error above)'
            out[words] = (res[0], res[2])
    return out


def check(words, code, err):
    assert code == 2, (words, code, err)
    line = [ln for ln in err.splitlines() if 'refusing to start' in ln]
    assert line and line[0].startswith('ptc controller: refusing to start: ') and \
        words in line[0], (words, err)
    assert 'Traceback' not in err, err


def test_bad_parameters_refused_before_joining_the_graph(tmp_path, probe, children):
    """On the run's real domain, watched: exit 2, the reason, and no node appeared."""
    seen, stop = set(), threading.Event()

    def watch():
        while not stop.is_set():
            seen.update(name for name, _ in probe.node.get_node_names_and_namespaces())
            stop.wait(0.005)
    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        results = refusals(bad_runs(tmp_path))
    finally:
        stop.set()
        watcher.join(5)
    for words, (code, err) in results.items():
        check(words, code, err)
    assert 'ptc_controller' not in seen, sorted(seen)
    # control: the same watch does see a controller that starts
    stop.clear()
    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    ctl = children.start([PTC, 'controller'], 'controller')
    try:
        wait_for(lambda: 'ptc_controller' in seen, 90, 'the watch to see a valid controller',
                 alive=[ctl])
    finally:
        stop.set()
        watcher.join(5)
    assert ctl.stop() == 0


def test_bad_parameters_refused_before_rcl_init(tmp_path):
    """With ROS_DOMAIN_ID poisoned, rcl's init would fail: the refusals never reach it."""
    env = {**os.environ, 'ROS_DOMAIN_ID': 'not_a_domain'}
    runs = bad_runs(tmp_path)
    control = run_cli([PTC, 'controller'], TIMEOUT_S, env=env)     # a valid configuration
    assert control[0] != 0 and 'ROS_DOMAIN_ID is not an integral number' in control[2], control
    for words, (code, err) in refusals(runs, env=env).items():
        check(words, code, err)

