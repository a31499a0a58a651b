"""
``identify``: parameters from a log, checked against the robot that made the log.

The "real" robot is ``config/robot.example-true.yaml`` (heavier platform, COM
off A0, larger rotor inertia, friction); the nominal model is the packaged
one. A noise-free log of its inverse dynamics along a rich motion must give
its base parameters back: what is left is the error of the zero-phase filter
and of the finite differences, which falls as the cut-off rises (noise-free
data allow 40 Hz here).
"""

import csv
from pathlib import Path

import numpy as np
import pytest
from test_bags import joint_messages, write_bag
from upspru_dynamics import RobotModel
from upspru_dynamics.analysis import excite, identify
from upspru_dynamics.analysis.cli import main
from upspru_dynamics.core import identification
from upspru_dynamics.core.parameters import packaged_robot_yaml
from upspru_dynamics.core.regressor import base_parameters

TRUE_YAML = packaged_robot_yaml().parent / 'robot.example-true.yaml'
RATE = 1000.0


@pytest.fixture(scope='module')
def robots():
    """(nominal model, true model)."""
    return RobotModel.default(), RobotModel.from_yaml(TRUE_YAML)


@pytest.fixture(scope='module')
def rich_log(robots):
    """Return (t, q, tau): the true robot's inverse dynamics along a 4 s excitation motion."""
    nominal, true = robots
    problem, x, _ = excite.design(nominal, 4.0, seed=0, evaluations=40)
    t = np.arange(int(4.0 * RATE) + 1) / RATE
    sol = true.solve_batch(problem.motion(x)(t), parts=False)
    return t, sol.q, sol.tau


def write_log(path, t, q, tau, extra=False):
    """Write a log CSV: t, q0..q3, tau0..tau3 (``extra``: an ignored column first)."""
    header = (['z'] if extra else []) + list(identify.LOG_COLUMNS)
    rows = np.column_stack(([t * 0.0] if extra else []) + [t, q, tau])
    with open(path, 'w', newline='') as out:
        writer = csv.writer(out)
        writer.writerow(header)
        writer.writerows([[repr(v) for v in row] for row in rows.tolist()])
    return Path(path)


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def read_table(path):
    with open(path, newline='') as handle:
        return {row['parameter']: row for row in csv.DictReader(handle)}


def test_noise_free_log_gives_the_true_base_parameters(robots, rich_log):
    nominal, true = robots
    t, q, tau = rich_log
    log = identify.Log(t, q, tau, np.arange(t.shape[0]) + 2, 'line', 'synthetic')
    result = identify.identify(nominal, log, validate=0.2, cutoff=40.0, held=False)
    base = base_parameters(nominal)
    want = base.values(true.parameter_vector())
    got = result.estimate.values
    assert result.estimate.rank == len(base) and result.estimate.identified.all()
    rel = np.abs(got - want) / np.abs(want)
    assert rel.max() <= 1e-4, dict(zip(base.names, rel))
    # the written model reproduces the base parameters, is consistent, and predicts the torque
    np.testing.assert_allclose(base.values(result.identified), want, rtol=1e-4)
    assert identification.constraint_values(result.identified, nominal.parameters).min() >= 0.0
    assert np.all(result.rms_identified < 1e-3 * result.rms_nominal)


def test_outputs_load_and_bag_equals_csv(robots, rich_log, tmp_path, capsys):
    nominal, true = robots
    t, q, tau = rich_log
    t, q, tau = t[:2501], q[:2501], tau[:2501]
    csv_log = write_log(tmp_path / 'log.csv', t, q, tau, extra=True)
    bag = write_bag(tmp_path / 'log_bag', joint_messages(t, q, tau, names=(
        'j_a', 'j_b', 'j_c', 'j_d')))
    outs = []
    for source, extra in ((csv_log, []), (bag, ['--joint-names', 'j_a', 'j_b', 'j_c', 'j_d'])):
        out = tmp_path / f'id_{Path(source).name}'
        code, stdout, err = run(['identify', source, '-o', out] + extra, capsys)
        assert code == 0, err
        assert 'rank 22' in stdout and 'condition number' in stdout
        outs.append((out, stdout))
    (a, out_a), (b, out_b) = outs
    assert (a / 'identification.csv').read_bytes() == (b / 'identification.csv').read_bytes()
    assert (a / 'robot_identified.yaml').read_text().split('\n', 1)[1] == \
        (b / 'robot_identified.yaml').read_text().split('\n', 1)[1]
    assert out_a.split('wrote')[0] == out_b.split('wrote')[0]
    assert (a / 'residuals.png').stat().st_size > 10000
    table = read_table(a / 'identification.csv')
    assert list(next(iter(table.values())).keys()) == list(identify.CSV_COLUMNS)
    assert list(table) == list(nominal.regressor(nominal_state())[1])
    model = RobotModel.from_yaml(a / 'robot_identified.yaml')
    pi = model.parameter_vector()
    for k, name in enumerate(table):
        assert float(table[name]['identified']) == pytest.approx(pi[k], rel=1e-12, abs=1e-18)
        assert float(table[name]['nominal']) == nominal.parameter_vector()[k]
    # the mass the platform joints carry is the true robot's
    base = base_parameters(nominal)
    assert base.values(pi)[0] == pytest.approx(base.values(true.parameter_vector())[0],
                                               rel=1e-3)


def nominal_state():
    """One valid state (the reference example's start) for the names of the regressor."""
    from upspru_dynamics.core.trajectory import reference_example
    return reference_example()(np.array([0.0]))[0]


def test_a_simulate_result_is_a_log(tmp_path, capsys):
    from upspru_dynamics.analysis.csv_io import write_setpoints
    problem, x, _ = excite.design(RobotModel.default(), 1.6, seed=1, evaluations=20)
    t = np.arange(1601) / RATE
    write_setpoints(tmp_path / 'm.csv', t, problem.motion(x)(t))
    assert run(['simulate', tmp_path / 'm.csv', '-o', tmp_path / 'sim.csv', '--plant',
                TRUE_YAML], capsys)[0] == 0
    code, out, err = run(['identify', tmp_path / 'sim.csv', '-o', tmp_path / 'id'], capsys)
    assert code == 0, err
    assert (tmp_path / 'id' / 'robot_identified.yaml').is_file()


def bad_logs(t, q, tau):
    """(name, CSV text, needles of the error message) of refused logs."""
    def text(rows, header=identify.LOG_COLUMNS):
        return ','.join(header) + '\n' + ''.join(','.join(map(repr, r)) + '\n' for r in rows)

    rows = np.column_stack([t, q, tau]).tolist()
    nan = [list(r) for r in rows]
    nan[5][3] = float('nan')                              # line 7, column q2
    inf = [list(r) for r in rows]
    inf[40][7] = -float('inf')                            # line 42, column tau2
    back = [list(r) for r in rows]
    back[9][0] = back[8][0]                               # line 11: t repeats
    short = rows[:150]
    brief = rows[:600]                                    # 600 samples, 0.599 s
    missing = [r[:-1] for r in rows]
    return [('non-finite', text(nan), ('line 7', "column 'q2'", 'non-finite')),
            ('infinite', text(inf), ('line 42', "column 'tau2'", 'non-finite')),
            ('not increasing', text(back), ('line 11', "column 't'", 'increasing')),
            ('missing column', text(missing, identify.LOG_COLUMNS[:-1]),
             ('line 1', "'tau3'", 'missing')),
            ('too few samples', text(short), ('150 samples', 'at least 200')),
            ('too short', text(brief), ('600 samples', '1 s'))]


def test_bad_logs_are_refused_and_nothing_is_written(rich_log, tmp_path, capsys):
    t, q, tau = (a[:1500] for a in rich_log)
    for k, (name, text, needles) in enumerate(bad_logs(t, q, tau)):
        log = tmp_path / f'bad{k}.csv'
        log.write_text(text)
        out = tmp_path / f'out{k}'
        code, _, err = run(['identify', log, '-o', out], capsys)
        assert code == 1, name
        assert 'Traceback' not in err and str(log) in err, (name, err)
        for needle in needles:
            assert needle in err, (name, needle, err)
        assert not out.exists(), name
    existing = tmp_path / 'existing'
    existing.mkdir()
    (existing / 'keep.txt').write_text('x')
    assert run(['identify', tmp_path / 'bad0.csv', '-o', existing], capsys)[0] == 1
    assert sorted(p.name for p in existing.iterdir()) == ['keep.txt']


def test_unexcited_parameters_at_rest_stay_nominal_and_are_flagged(robots, tmp_path, capsys):
    nominal, true = robots
    from upspru_dynamics.core.trajectory import reference_example
    t = np.arange(1500) / 500.0                          # 3 s at rest at one pose
    state = reference_example()(np.zeros(t.shape[0]))
    sol = true.solve_batch(state, parts=False)
    log = write_log(tmp_path / 'rest.csv', t, sol.q, sol.tau)
    code, out, err = run(['identify', log, '-o', tmp_path / 'id'], capsys)
    assert code == 0, err
    assert 'not excited' in out
    table = read_table(tmp_path / 'id' / 'identification.csv')
    dynamic = ['platform.ixx', 'platform.izz', 'rotor_inertia', 'friction.coulomb0',
               'friction.viscous2', 'platform_strut.inertia']
    for name in dynamic:
        row = table[name]
        assert row['identifiable'] == 'false', name
        assert float(row['identified']) == float(row['nominal']), name
        assert name in out
    assert all(table[name]['identifiable'] == 'false' for name in
               ('platform_strut.mass', 'base_strut.mass', 'base_strut.inertia'))
    RobotModel.from_yaml(tmp_path / 'id' / 'robot_identified.yaml')


def test_a_held_torque_is_taken_at_the_middle_of_its_interval(robots, tmp_path, capsys):
    """
    Check identify's default on a drive's log: torque sample k held from t_k to t_k+1.

    The log's torque k is the true robot's at t_k + dt/2 (the mean over the
    interval it is held, to O(dt^2)); the positions are sampled at t_k. Taken
    half a sample later (``held``, the default), the torque sits with the
    positions' derivatives: the held-out error is that of the noise-free
    filter. Read as instantaneous (or shifted the wrong way) it lags by dt/2
    or more and the error is tens of times larger.
    """
    nominal, true = robots
    problem, x, _ = excite.design(nominal, 4.0, seed=0, evaluations=40)
    t = np.arange(int(4.0 * RATE) + 1) / RATE
    motion = problem.motion(x)
    q = true.solve_batch(motion(t), parts=False).q
    tau = true.solve_batch(motion(t + 0.5 / RATE), parts=False).tau
    log = write_log(tmp_path / 'held.csv', t, q, tau)
    identify.run_identify(log, tmp_path / 'id', cutoff=40.0)     # held: the default
    base = base_parameters(nominal)
    identified = RobotModel.from_yaml(tmp_path / 'id' / 'robot_identified.yaml')
    # the torque along the whole motion, at the sample times, against the true robot's
    states = motion(t[500:-500])
    exact = true.solve_batch(states, parts=False).tau
    error = identified.solve_batch(states, parts=False).tau - exact
    nominal_error = nominal.solve_batch(states, parts=False).tau - exact
    ratio = np.sqrt(np.mean(error ** 2, 0)) / np.sqrt(np.mean(nominal_error ** 2, 0))
    assert ratio.max() < 2e-3, ratio
    assert base.values(identified.parameter_vector())[0] == pytest.approx(
        base.values(true.parameter_vector())[0], rel=1e-4)


@pytest.mark.parametrize('name', [f'friction.{kind}{i}' for kind in ('coulomb', 'viscous')
                                  for i in range(4)])
def test_a_negative_friction_coefficient_is_inconsistent(robots, name):
    """Check every friction coefficient is held >= 0 by the consistency margins."""
    nominal, _ = robots
    pi = nominal.parameter_vector()
    assert identification.constraint_values(pi, nominal.parameters).min() >= 0.0
    names = nominal.regressor(nominal_state())[1]
    pi[names.index(name)] = -1e-6
    assert identification.constraint_values(pi, nominal.parameters).min() < 0.0
