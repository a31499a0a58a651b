"""``place``: the placed task through ``analyze`` agrees with placement.csv, all reachable."""

import contextlib
import io
import math
import re

from devkit.design_study import read_csv
import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.analysis import placement
from upspru_dynamics.analysis.cli import main
from upspru_dynamics.analysis.sizing import RPM_PER_RAD_S, trapezoid_weights
from upspru_dynamics.core.trajectory import reference_example
from upspru_dynamics.logic.watchdog import WatchdogConfig


@pytest.fixture(scope='module')
def placed(tmp_path_factory):
    """Place the reference example at 50 Hz (peak); analyze the task and the placed one."""
    root = tmp_path_factory.mktemp('place')
    task = root / 'task.csv'
    assert main(['trajectory', '--start', '0.38', '-5', '5', '10', '--end', '0.53', '10',
                 '-10', '20', '--duration', '4', '--rate', '50', '-o', str(task)]) == 0
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.MonkeyPatch.context() as patch:
        patch.setattr(placement, 'MAXITER', 15)           # a shorter search: a unit test
        assert main(['place', str(task), '-o', str(root / 'placed'), '--seed', '2']) == 0
        for name, path in (('before', task), ('after', root / 'placed' / 'placed.csv')):
            assert main(['analyze', str(path), '-o', str(root / f'{name}.csv')]) == 0
    return root, out.getvalue()


def needs_of(result_csv):
    """Per actuator (peak |tau|, RMS tau, peak speed [rpm], required work) from analyze's CSV."""
    header, rows = read_csv(result_csv)
    data = np.array(rows, dtype=float)
    col = {name: k for k, name in enumerate(header)}
    t = data[:, col['t']]
    tau = data[:, [col[f'tau{i}'] for i in range(4)]]
    power = data[:, [col[f'power{i}'] for i in range(4)]]
    speed = power / tau                 # G qd (tau never 0 on this motion)
    w = trapezoid_weights(t)
    return {'peak_torque': np.abs(tau).max(0),
            'rms_torque': np.sqrt(w @ (tau * tau) / (t[-1] - t[0])),
            'peak_speed': np.abs(speed).max(0) * RPM_PER_RAD_S,
            'energy': w @ np.abs(power)}, data, col


def test_placement_csv_is_what_analyze_gives_for_both_tasks(placed):
    """placement.csv's before and after rows: analyze of the task and of placed.csv, 1e-9."""
    root, _ = placed
    header, rows = read_csv(root / 'placed' / 'placement.csv')
    assert header == list(placement.COLUMNS)
    assert [(r[0], r[1]) for r in rows] == [(w, str(i)) for w in ('before', 'after')
                                            for i in range(4)]
    for which in ('before', 'after'):
        needs, _, _ = needs_of(root / f'{which}.csv')
        table = [r for r in rows if r[0] == which]
        for name in ('peak_torque', 'rms_torque', 'peak_speed', 'energy'):
            column = header.index(name)
            got = np.array([float(r[column]) for r in table])
            assert got == pytest.approx(needs[name], rel=1e-9), (which, name)


def test_every_placed_row_is_reachable_and_the_objective_improves(placed):
    """Joints inside the limits by the margin, inverse condition >= 2 x the threshold."""
    root, stdout = placed
    _, data, col = needs_of(root / 'after.csv')
    watchdog = WatchdogConfig()
    limits = RobotModel.default().joint_limits
    q = data[:, [col[f'q{i}'] for i in range(4)]]
    assert np.all(q >= limits[:, 0] + watchdog.joint_margin)
    assert np.all(q <= limits[:, 1] - watchdog.joint_margin)
    assert data[:, col['inverse_condition']].min() >= 2.0 * watchdog.error_threshold
    before, _, _ = needs_of(root / 'before.csv')
    after, _, _ = needs_of(root / 'after.csv')
    assert np.mean(after['peak_torque'] / before['peak_torque']) < 0.95
    assert stdout.startswith('offset: dz ')
    lines = stdout.splitlines()
    table = lines[lines.index(next(x for x in lines if x.lstrip().startswith('actuator'))):]
    for i in range(4):
        change = float(table[1 + i].split()[1])
        assert change == pytest.approx(
            100 * (after['peak_torque'][i] / before['peak_torque'][i] - 1), abs=0.06)


def test_the_placed_task_keeps_its_columns_and_moves_rigidly(placed):
    """placed.csv: the task's header; z + dz, R_c R, R_c w; t, vz, az unchanged."""
    root, stdout = placed
    task_header, task_rows = read_csv(root / 'task.csv')
    header, rows = read_csv(root / 'placed' / 'placed.csv')
    assert header == task_header
    a, b = np.array(task_rows, dtype=float), np.array(rows, dtype=float)
    col = {name: k for k, name in enumerate(header)}
    number = r'([-+0-9.e]+)'
    dz, roll, pitch, yaw = map(float, re.match(
        rf'offset: dz {number} m, roll {number} deg, pitch {number} deg, yaw {number} deg',
        stdout).groups())
    assert np.allclose(b[:, col['z']] - a[:, col['z']], dz, atol=1e-5)
    for name in ('t', 'vz', 'az'):
        assert np.array_equal(a[:, col[name]], b[:, col[name]]), name
    angles = placement.euler_angles(b[:, [col[c] for c in ('qx', 'qy', 'qz', 'qw')]])
    start = placement.euler_angles(a[:1, [col[c] for c in ('qx', 'qy', 'qz', 'qw')]])
    assert not np.allclose([x[0] for x in angles], [x[0] for x in start])
    w_a = np.linalg.norm(a[:, [col['wx'], col['wy'], col['wz']]], axis=1)
    w_b = np.linalg.norm(b[:, [col['wx'], col['wy'], col['wz']]], axis=1)
    assert np.allclose(w_a, w_b, rtol=1e-12, atol=1e-15)          # a rotation of w
    assert math.isfinite(roll + pitch + yaw)


def test_placing_is_the_rigid_offset():
    """``placed`` of a known offset; the scores of the unplaced task, one and several."""
    motion = reference_example()(np.linspace(0.0, 4.0, 41))
    moved = placement.placed(motion, (0.01, 0.0, 0.0, 90.0))
    assert np.allclose(moved.position[:, 2], motion.position[:, 2] + 0.01)
    w, w2 = motion.angular_velocity, moved.angular_velocity
    assert np.allclose(w2, np.column_stack([-w[:, 1], w[:, 0], w[:, 2]]), atol=1e-15)
    model = RobotModel.default()
    one = placement.Placement(model, np.linspace(0.0, 4.0, 41), motion, 'rms')
    assert one.score(np.zeros(4)) == pytest.approx(1.0)
    assert one.score(np.zeros((4, 3))).shape == (3,)
    with pytest.raises(ValueError, match='--objective'):
        placement.Placement(model, np.linspace(0.0, 4.0, 41), motion, 'power')
