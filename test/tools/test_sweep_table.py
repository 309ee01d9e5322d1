"""tools/sweep_table.py: the README's sweep tables from rows (no sweep is run)."""
from ptc_controller.tools import sweep_table


def _row(t_s, ok=True, cross=False, speed=0.5, feasible=True, mode='independent'):
    return {'mode': mode, 'condition': 'nominal', 't_s': t_s, 'converged_tf': ok,
            'converged_after': ok, 'hard_limit_crossed': cross,
            'peak_arm_joint_speed_rad_s': speed, 'goal_plan': {'feasible': feasible},
            'damped_at_tf': not ok, 'limit_active_at_tf': False, 'torque_at_limit_time_s': 0.0,
            'rejected_commands': 0}


def test_tables_count_what_they_name():
    rows = [_row(4.0), _row(4.0, ok=False), _row(4.0, cross=True, speed=3.0),
            _row(4.0, feasible=False, ok=False)]
    success = sweep_table.success_table(rows).splitlines()[2]
    cells = [c.strip() for c in success.strip('|').split('|')]
    assert cells[:8] == ['independent', 'nominal', '4 s', '25 %', '50 %', '25 %', '25 %',
                         '1 (0)']
    feas = sweep_table.feasibility_table(rows).splitlines()[2]
    cells = [c.strip() for c in feas.strip('|').split('|')]
    assert cells[3:6] == ['3 of 4', '1 (33 %)', '1']
