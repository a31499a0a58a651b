"""``analyze``: a generated setpoint CSV through the command line, checked independently."""

import csv
import math

import numpy as np
import pytest
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.analysis.cli import main

BODIES = ('platform', 'platform_strut', 'base_strut', 'rotor')
CAUSES = ('acceleration', 'velocity', 'gravity', 'external')
REQUIRED = 't z qx qy qz qw vz wx wy wz az dwx dwy dwz'.split()


def expected_header():
    """Write out the result columns from doc/interface.md's rule, independently of the package."""
    cols = ['t']
    for i in range(4):
        cols += [f'q{i}', f'qd{i}', f'qdd{i}', f'qddd{i}', f'tau{i}', f'force{i}', f'power{i}']
    for kind in ('tau', 'power'):
        for body in BODIES:
            for cause in CAUSES:
                cols += [f'{kind}_{body}_{cause}_{i}' for i in range(4)]
    return cols + ['det_jacobian', 'inverse_condition'] + [f'tau_friction{i}' for i in range(4)]


def read_csv(path):
    with open(path, newline='') as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def states_from_columns(header, rows):
    """Build the state field by field from the setpoint columns (not via csv_io)."""
    v = np.array(rows, dtype=float)
    c = {name: v[:, k] for k, name in enumerate(header)}
    zero = np.zeros(v.shape[0])

    def get(name):
        return c.get(name, zero)

    def vec(x, y, z):
        return np.stack([get(x) if x else zero, get(y) if y else zero, get(z)], axis=-1)

    return c['t'], PlatformState(
        position=vec(None, None, 'z'),
        orientation=np.stack([c['qx'], c['qy'], c['qz'], c['qw']], axis=-1),
        linear_velocity=vec(None, None, 'vz'), angular_velocity=vec('wx', 'wy', 'wz'),
        linear_acceleration=vec(None, None, 'az'),
        angular_acceleration=vec('dwx', 'dwy', 'dwz'),
        linear_jerk=vec(None, None, 'jz'), angular_jerk=vec('ddwx', 'ddwy', 'ddwz'),
        external_force=vec('fx', 'fy', 'fz'), external_moment=vec('mx', 'my', 'mz'))


@pytest.fixture(scope='module')
def model():
    return RobotModel.default()


@pytest.fixture(scope='module')
def generated(tmp_path_factory):
    """Make a setpoint file with ``trajectory`` plus an external wrench column, and its result."""
    d = tmp_path_factory.mktemp('analyze')
    base = d / 'base.csv'
    assert main(['trajectory', '--start', '0.40', '-4', '6', '12', '--end', '0.50', '8', '-6',
                 '25', '--duration', '1.5', '--rate', '400', '-o', str(base)]) == 0
    header, rows = read_csv(base)
    rng = np.random.default_rng(7)
    header = header + ['fz', 'mx']
    rows = [r + [repr(float(rng.normal(0, 5))), repr(float(rng.normal(0, 0.5)))] for r in rows]
    setpoints = d / 'setpoints.csv'
    with open(setpoints, 'w', newline='') as f:
        csv.writer(f).writerows([header] + rows)
    result = d / 'result.csv'
    assert main(['analyze', str(setpoints), '-o', str(result)]) == 0
    return setpoints, result


def test_trajectory_file(generated):
    header, rows = read_csv(generated[0])
    assert header[:14] == REQUIRED
    v = np.array(rows, dtype=float)
    assert v.shape[0] == 601                       # 1.5 s at 400 Hz, both ends
    assert v[0, 0] == 0.0 and v[-1, 0] == pytest.approx(1.5)
    assert v[0, 1] == pytest.approx(0.40) and v[-1, 1] == pytest.approx(0.50)
    # the start orientation: R = Rz(12) Ry(6) Rx(-4) degrees as a quaternion (x, y, z, w)
    half = [math.radians(a) / 2 for a in (-4.0, 6.0, 12.0)]
    qx = (math.sin(half[0]), 0, 0, math.cos(half[0]))
    qy = (0, math.sin(half[1]), 0, math.cos(half[1]))
    qz = (0, 0, math.sin(half[2]), math.cos(half[2]))

    def mul(a, b):
        ax, ay, az, aw = a
        bx, by, bz, bw = b
        return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)

    np.testing.assert_allclose(v[0, 2:6], mul(qz, mul(qy, qx)), atol=1e-12)
    np.testing.assert_array_equal(v[0, 6:18], 0.0)   # at rest at both ends (not fz, mx)
    np.testing.assert_allclose(v[-1, 6:18], 0.0, atol=1e-9)


def test_columns_and_order(generated):
    header, rows = read_csv(generated[1])
    assert header == expected_header()
    assert len(rows) == 601 and all(len(r) == len(header) for r in rows)


def test_values_equal_solve_batch(generated, model):
    t, states = states_from_columns(*read_csv(generated[0]))
    sol = model.solve_batch(states)
    header, rows = read_csv(generated[1])
    v = np.array(rows, dtype=float)
    col = {name: k for k, name in enumerate(header)}
    np.testing.assert_array_equal(v[:, col['t']], t)
    for i in range(4):
        for name in ('q', 'qd', 'qdd', 'qddd', 'tau', 'force', 'power'):
            np.testing.assert_allclose(v[:, col[f'{name}{i}']], getattr(sol, name)[:, i],
                                       rtol=1e-13, atol=1e-300)
        for body in BODIES:
            for cause in CAUSES:
                np.testing.assert_allclose(v[:, col[f'tau_{body}_{cause}_{i}']],
                                           sol.tau_parts[body][cause][:, i], rtol=1e-13,
                                           atol=1e-300)
                np.testing.assert_allclose(v[:, col[f'power_{body}_{cause}_{i}']],
                                           sol.power_parts[body][cause][:, i], rtol=1e-13,
                                           atol=1e-300)
    np.testing.assert_allclose(v[:, col['det_jacobian']], sol.det_jacobian, rtol=1e-13)
    np.testing.assert_allclose(v[:, col['inverse_condition']], sol.inverse_condition,
                               rtol=1e-13)
    # the external wrench matters: the external cause is not all zero
    assert np.abs(v[:, col['tau_platform_external_0']]).max() > 1e-3


def test_power_is_torque_times_motor_speed(generated, model):
    p = model.parameters
    gear = 2.0 * math.pi * p.reduction_ratio / p.screw_lead     # G [rad/m], from doc/model.md §1
    header, rows = read_csv(generated[1])
    v = np.array(rows, dtype=float)
    col = {name: k for k, name in enumerate(header)}
    for i in range(4):
        tau, qd, power = (v[:, col[f'{n}{i}']] for n in ('tau', 'qd', 'power'))
        np.testing.assert_allclose(power, tau * gear * qd, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(v[:, col[f'force{i}']], gear * tau, rtol=1e-12, atol=1e-15)
        parts = sum(v[:, col[f'power_{b}_{c}_{i}']] for b in BODIES for c in CAUSES)
        np.testing.assert_allclose(parts, power, rtol=1e-9, atol=1e-12)


def test_full_precision(generated):
    _, rows = read_csv(generated[1])
    for row in rows[::50]:
        for text in row:
            assert repr(float(text)) == text     # shortest exact repr, nothing lost


# ------------------------------------------------------------------------- bad files
GOOD_ROW = '0.0,0.45,0.0,0.0,0.08715574274765817,0.9961946980917455,0,0,0,0,0,0,0,0'
HEADER = ','.join(REQUIRED)


def rows_text(n, start=0.0):
    return [GOOD_ROW.replace('0.0,0.45', f'{start + 0.01 * k!r},0.45', 1) for k in range(n)]


BAD = {
    'missing column': ([HEADER.replace(',dwz', '')] + [r[:r.rfind(',')] for r in rows_text(3)],
                       r"line 1, column 'dwz': missing required column 'dwz'"),
    'non-numeric': ([HEADER] + rows_text(2) + [rows_text(3)[2].replace(',0.45,', ',abc,')],
                    r"line 4, column 'z': non-numeric value 'abc'"),
    'empty value': ([HEADER] + [rows_text(1)[0].replace(',0,0,0,0,0', ',,0,0,0,0')],
                    r"line 2, column 'vz': non-numeric value ''"),
    'non-finite': ([HEADER] + rows_text(2)
                   + [rows_text(3)[2].replace(',0,0,0,0,0', ',inf,0,0,0,0')],
                   r"line 4, column 'vz': non-finite value 'inf'"),
    'non-increasing t': ([HEADER] + rows_text(3) + rows_text(1, start=0.01),
                         r"line 5, column 't': t = 0.01 is not greater than the previous "
                         r't = 0.02 \(line 4\)'),
    'singular pose': ([HEADER] + rows_text(2) + [rows_text(3)[2].replace(
        '0.08715574274765817,0.9961946980917455', '0.0,1.0')],
        r'line 4, columns z, qx, qy, qz, qw: infeasible setpoint: singular pose'),
    'non-unit quaternion': ([HEADER] + rows_text(3) + [rows_text(4)[3].replace(
        '0.9961946980917455', '0.9')],
        r'line 5, columns qx, qy, qz, qw: infeasible setpoint: .*unit quaternion'),
    'field count': ([HEADER] + rows_text(2) + [rows_text(3)[2] + ',0'],
                    r'line 4: 15 fields, expected 14'),
    'unknown column': ([HEADER + ',Fz'] + [r + ',1' for r in rows_text(2)],
                       r"line 1, column 'Fz': unknown column"),
}


@pytest.mark.parametrize('kind', list(BAD))
def test_bad_csv(kind, tmp_path, capsys):
    lines, message = BAD[kind]
    src = tmp_path / 'in.csv'
    src.write_text('\n'.join(lines) + '\n')
    out = tmp_path / 'out.csv'
    code = main(['analyze', str(src), '-o', str(out)])
    err = capsys.readouterr().err
    assert code == 1
    assert len(err.strip().splitlines()) == 1 and err.startswith('upspru_dynamics: error: ')
    assert f'{src}: ' in err
    assert __import__('re').search(message, err), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ['in.csv']   # no output, no temp


def test_good_rows_of_the_bad_file_work(tmp_path):
    src = tmp_path / 'in.csv'
    src.write_text('\n'.join([HEADER] + rows_text(3)) + '\n')
    assert main(['analyze', str(src), '-o', str(tmp_path / 'out.csv')]) == 0


def test_existing_output_kept_on_error(tmp_path):
    src = tmp_path / 'in.csv'
    src.write_text('\n'.join([HEADER] + rows_text(2) + ['0.5,abc' + GOOD_ROW[8:]]) + '\n')
    out = tmp_path / 'out.csv'
    out.write_text('previous result\n')
    assert main(['analyze', str(src), '-o', str(out)]) == 1
    assert out.read_text() == 'previous result\n'


def test_joint_out_of_range_is_solved_and_reported(tmp_path, capsys):
    high = GOOD_ROW.replace('0.0,0.45', '0.02,0.60', 1)      # q0 = 0.60 m > 0.58 m limit
    src = tmp_path / 'in.csv'
    src.write_text('\n'.join([HEADER] + rows_text(2) + [high]) + '\n')
    out = tmp_path / 'out.csv'
    assert main(['analyze', str(src), '-o', str(out)]) == 0
    err = capsys.readouterr().err
    assert 'warning: 1 row(s) with a joint outside its limits (first at line 4' in err
    header, rows = read_csv(out)
    assert len(rows) == 3 and float(rows[2][header.index('q0')]) == 0.6
