"""
``excite``: the excitation motion's setpoint CSV, checked row by row from the file.

The optimiser's budget is cut (``--evaluations``) to keep the tests short;
the checks do not depend on how well it optimised.
"""

import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.analysis import excite
from upspru_dynamics.analysis.cli import main
from upspru_dynamics.analysis.csv_io import read_setpoints
from upspru_dynamics.core.regressor import base_parameters
from upspru_dynamics.core.state import Column
from upspru_dynamics.logic.dynamics_node_parameters import DEFAULTS

RATE = 200.0
DURATION = 4.0


def run_excite_cli(path, seed=3):
    """``excite`` on the command line with a small optimiser budget: its stdout."""
    import contextlib
    import io
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(['excite', '-o', str(path), '--duration', str(DURATION), '--rate',
                     str(RATE), '--seed', str(seed), '--evaluations', '150'])
    assert code == 0
    return out.getvalue()


@pytest.fixture(scope='module')
def motion(tmp_path_factory):
    """Write the motion file with the CLI (small budget), and its stdout beside it."""
    path = tmp_path_factory.mktemp('excite') / 'motion.csv'
    stdout = run_excite_cli(path)
    (path.parent / 'stdout.txt').write_text(stdout)
    return path


def quaternion_rate_to_omega(quat, dquat):
    """Angular velocity in {B} from q and dq/dt (x, y, z, w): the vector part of 2 dq q*."""
    v, w = quat[:, :3], quat[:, 3:]
    dv, dw = dquat[:, :3], dquat[:, 3:]
    return 2.0 * (w * dv - dw * v + np.cross(v, dv))


def test_inside_the_limits_away_from_the_singularity(motion):
    t, states, _ = read_setpoints(motion)
    assert t.shape[0] == int(DURATION * RATE) + 1
    np.testing.assert_allclose(np.diff(t), 1.0 / RATE, rtol=1e-9)
    model = RobotModel.default()
    q, _, icond = model.inverse_kinematics(states.position, states.orientation)
    limits = np.asarray(model.joint_limits)
    margin = DEFAULTS['watchdog.joint_margin']
    assert np.all(q >= limits[:, 0] + margin) and np.all(q <= limits[:, 1] - margin)
    assert icond.min() >= 2.0 * DEFAULTS['watchdog.error_threshold']
    # it moves every coordinate: a few mm and a few degrees at least
    assert np.ptp(q, axis=0).min() > 0.005


def test_at_rest_at_both_ends(motion):
    _, states, _ = read_setpoints(motion)
    data = states.data
    for row in (data[0], data[-1]):
        for block in (Column.TWIST, Column.ACCEL, Column.JERK):
            assert np.abs(row[block]).max() <= 1e-9
    np.testing.assert_allclose(data[0, Column.POSE], data[-1, Column.POSE], atol=1e-9)


def test_twist_and_acceleration_are_the_derivatives_of_the_pose(motion):
    t, states, _ = read_setpoints(motion)
    d = states.data
    h = t[1] - t[0]
    mid = slice(2, -2)

    def central(x):
        """5-point central difference (error of order h^4)."""
        return (x[:-4] - 8.0 * x[1:-3] + 8.0 * x[3:-1] - x[4:]) / (12.0 * h)

    def close(got, want):
        scale = np.abs(want).max()
        assert np.abs(got - want).max() <= 1e-6 * scale, np.abs(got - want).max() / scale

    close(central(d[:, Column.Z]), d[mid, Column.VZ])
    close(central(d[:, Column.VZ]), d[mid, Column.AZ])
    close(central(d[:, Column.AZ]), d[mid, Column.JZ])
    quat = d[:, Column.ORIENTATION]
    close(quaternion_rate_to_omega(quat[mid], central(quat)), d[mid, Column.ANGULAR_VELOCITY])
    close(central(d[:, Column.ANGULAR_VELOCITY]), d[mid, Column.ANGULAR_ACCELERATION])
    close(central(d[:, Column.ANGULAR_ACCELERATION]), d[mid, Column.ANGULAR_JERK])


def test_stdout_condition_number_is_the_stacked_regressors(motion):
    # recomputed from the file with an SVD (excite uses the Gram matrix's eigenvalues)
    model = RobotModel.default()
    _, states, _ = read_setpoints(motion)
    base = base_parameters(model)
    y = base.reduce(model.regressor(states)[0])
    tau = y @ base.values(model.parameter_vector())
    a = (y / np.sqrt(np.mean(tau ** 2, axis=0))[None, :, None]).reshape(-1, len(base))
    sv = np.linalg.svd(a / np.linalg.norm(a, axis=0), compute_uv=False)
    stdout = (motion.parent / 'stdout.txt').read_text()
    printed = float(stdout.split('condition number:')[1].split()[0])
    assert printed == pytest.approx(sv[0] / sv[-1], rel=1e-5)
    assert printed < 1e4
    # the same seed gives the same file
    again = motion.parent / 'again.csv'
    run_excite_cli(again)
    assert again.read_bytes() == motion.read_bytes()


def test_refused_duration(tmp_path, capsys):
    assert main(['excite', '-o', str(tmp_path / 'm.csv'), '--duration', '0.5']) == 1
    assert 'duration' in capsys.readouterr().err
    assert not (tmp_path / 'm.csv').exists()


@pytest.mark.parametrize('value', ['0', '-3', '2.5', 'many'])
def test_refused_evaluations(tmp_path, capsys, value):
    with pytest.raises(SystemExit) as exit_:
        main(['excite', '-o', str(tmp_path / 'm.csv'), '--evaluations', value])
    assert exit_.value.code == 2
    assert '--evaluations' in capsys.readouterr().err
    assert not (tmp_path / 'm.csv').exists()


def test_the_budget_is_spent_as_asked(monkeypatch):
    calls = []
    real = excite.Problem.cost
    monkeypatch.setattr(excite.Problem, 'cost',
                        lambda self, x, *a: calls.append(1) or real(self, x, *a))
    excite.design(RobotModel.default(), 2.0, seed=1, evaluations=40)
    assert len(calls) == 1 + 40             # the start point, then the budget


@pytest.mark.parametrize('end', [0, 1])
def test_the_joint_bounds_hold_the_watchdog_margin_at_both_ends(end):
    """Check a pose inside a joint limit but within the margin of it is a violation."""
    model = RobotModel.default()
    margin = 0.004
    problem = excite.Problem(model, 2.0, 2, margin, 0.01)
    limits = np.asarray(model.joint_limits)
    np.testing.assert_allclose(problem.lo, limits[:, 0] + margin, rtol=0, atol=1e-15)
    np.testing.assert_allclose(problem.hi, limits[:, 1] - margin, rtol=0, atol=1e-15)
    # the central limb at half the margin from its limit: z = q0 (b0 = a0 = 0)
    z = limits[0, end] + (0.5 * margin if end == 0 else -0.5 * margin)
    from upspru_dynamics import PlatformState
    state = PlatformState(position=np.array([[0.0, 0.0, z]]),
                          orientation=np.array([[0.0, 0.0, 0.1564345, 0.9876883]]))
    assert problem.violation(state) > 0.0
