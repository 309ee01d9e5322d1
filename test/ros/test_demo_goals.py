"""``ptc demo --goal X Y Z QW QX QY QZ`` (interface.md, issue 14 item 4): the user's goals
instead of Table 1's, repeated for a sequence, each sent when the previous window has closed;
the summary is the last goal's. Real nodes on the run's isolated domain (lockstep)."""
import re

from rosutil import PTC
from node_support import run_cli

FIRST = ('0.8', '2.1', '0.4', '0.7071', '0', '0.7071', '0')
SECOND = ('1', '2', '0.3', '0.7071', '0', '0.7071', '0')


def test_a_goal_sequence_is_sent_window_after_window(tmp_path):
    out = tmp_path / 'seq.mcap'
    code, stdout, stderr = run_cli([PTC, 'demo', '--case', '1', '--gains', 'paper', '--t-s', '1',
                                    '--duration', '1.5', '--out', out, '--goal', *FIRST,
                                    '--goal', *SECOND], 900.0)
    assert code == 0, stdout + stderr
    windows = [tuple(map(float, m)) for m in re.findall(
        r'goal (?:\d)/2 accepted at t_i = ([\d.]+) s, window ends at t_f = ([\d.]+) s', stdout)]
    assert len(windows) == 2, stdout
    (t_i1, t_f1), (t_i2, t_f2) = windows
    assert abs(t_f1 - t_i1 - 1.0) < 1e-6 and abs(t_f2 - t_i2 - 1.0) < 1e-6   # --t-s 1
    assert t_i2 >= t_f1                                       # sent once the first closed
    summary = re.search(r'goal window: t_i = ([\d.]+) s', stdout)   # the last goal's
    assert summary and abs(float(summary[1]) - t_i2) < 0.01, stdout     # 3 digits shown
    assert out.is_file()
